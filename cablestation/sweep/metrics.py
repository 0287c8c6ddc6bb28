"""The columns of a sweep's results: what each point reports about its equilibrium, its modes
and its time responses, with the SI unit of each."""

import math

import numpy as np

from .. import responses

EQUILIBRIUM_COLUMNS = ("separation", "tension_min", "tension_max", "freq_min", "freq_max", "growth_max",
                       "spin_limit")
RESPONSE_COLUMNS = ("max_angle", "max_tension", "slack_fraction", "linear_error", "energy_drift")
LINEAR_COLUMNS = ("linear_error",)
"""The response columns that need the linear response, which a scenario with winches or cuts
has not (they are inputs of the nonlinear model only)."""
COLUMN_UNITS = {"point": "", "error": "", "separation": "m", "tension_min": "N", "tension_max": "N",
                "freq_min": "rad/s", "freq_max": "rad/s", "growth_max": "1/s", "spin_limit": "rad/s",
                "max_angle": "rad", "max_tension": "N", "slack_fraction": "1", "linear_error": "m",
                "energy_drift": "1", "seconds": "s"}


def columns(sweep):
    """The results table's columns in order: point, the parameters, error, the metrics, seconds."""
    metrics = EQUILIBRIUM_COLUMNS
    if sweep.scenario:
        metrics += tuple(c for c in RESPONSE_COLUMNS if sweep.runs_linear or c not in LINEAR_COLUMNS)
    return ("point", *sweep.names, "error", *metrics, "seconds")


def equilibrium_metrics(equilibrium, modes):
    """Columns of a point from its equilibrium and the linear model's modes (SI)."""
    t = np.asarray(equilibrium.tensions)
    w = modes.frequencies
    return {"separation": equilibrium.separation, "tension_min": float(t.min()), "tension_max": float(t.max()),
            "freq_min": float(w.min()) if w.size else math.nan, "freq_max": float(w.max()) if w.size else math.nan,
            "growth_max": modes.growth}


def response_metrics(nonlinear, linear_response, equilibrium):
    """Columns of a point from its nonlinear response and its linear one (None: no linear run).

    ``max_angle`` the largest of the paper's body angles (about body x, y, and z from the line
    of centres, unwrapped) in the nonlinear run [rad]; ``max_tension`` [N]; ``slack_fraction`` the share
    of output times at which some cable that is not cut pulls with no force; ``linear_error`` the largest
    |linear − nonlinear| distance between the centres [m]; ``energy_drift`` the largest
    |E(t) − E(0)| / |E(0)| of the nonlinear run (zero but for integration error when the cables
    are undamped and no winch or cut acts: a winch's work and a cut cable's strain energy are in it);
    on an orbit E is the Jacobi integral, which the orbit conserves (docs/orbit.md).
    """
    q = responses.paper_quantities(nonlinear, equilibrium)
    # The z angles are differences of angles each in (-pi, pi]: unwrap the jumps of 2 pi that a
    # large drift of the line of centres about z brings (the output interval is short).
    angle = max(float(np.abs(np.unwrap(q[k]) if k in ("phi3", "theta3") else q[k]).max())
                for k in responses.PAPER_QUANTITIES if k != "distance")
    T = np.asarray(nonlinear.tensions)
    orbit = getattr(nonlinear, "orbit", None)
    E = np.asarray(nonlinear.jacobi if orbit is not None and orbit.rate > 0 else nonlinear.energy)
    slack = (T <= 0) if nonlinear.cut is None else (T <= 0) & ~np.asarray(nonlinear.cut, bool)
    out = {"max_angle": angle, "max_tension": float(T.max()), "slack_fraction": float(np.mean(slack.any(axis=1))),
           "energy_drift": float(np.abs(E - E[0]).max() / abs(E[0]))}
    if linear_response is not None:
        out["linear_error"] = responses.compare(nonlinear, linear_response, equilibrium)["distance"][0]
    return out
