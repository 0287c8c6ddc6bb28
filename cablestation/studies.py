"""Parameter studies on the models: modal descriptions, spin-rate sweeps (Campbell diagram) and
the validity map of the linear model against the nonlinear one."""

import dataclasses
from dataclasses import dataclass

import numpy as np

from . import equilibrium as eqm
from . import linear, responses
from .case import Q_NAMES

MOTION = {"phi1": "station roll", "phi2": "station pitch", "phi3": "station yaw",
          "r1": "axial stretch", "r2": "sway (y)", "r3": "heave (z)",
          "theta1": "counterweight roll", "theta2": "counterweight pitch", "theta3": "counterweight yaw"}


def describe_mode(shape, M):
    """Short text naming the coordinates that carry most of a mode's kinetic energy.

    ``shape`` (9,) complex q-part of the eigenvector; each coordinate's share is
    M_ii |v_i|² / Σ M_jj |v_j|² (the modal kinetic energy for this mass-diagonal M). Two
    coordinates with comparable shares are reported with their relative phase.
    """
    share = np.abs(shape) ** 2 * np.diag(M)
    share = share / share.sum()
    order = np.argsort(share)[::-1]
    first = order[0]
    text = f"{MOTION[Q_NAMES[first]]} ({Q_NAMES[first]}, {share[first]:.0%})"
    second = order[1]
    if share[second] > 0.25:
        phase = np.angle(shape[second] / shape[first])
        rel = "in phase" if abs(phase) < np.pi / 2 else "anti-phase"
        text += f" + {MOTION[Q_NAMES[second]]} ({Q_NAMES[second]}, {share[second]:.0%}, {rel})"
    return text


def mode_table(lm):
    """Rows (frequency [rad/s], period [s], description) of the oscillatory modes, ascending."""
    modes = lm.modes()
    return modes, [(w, 2 * np.pi / w, describe_mode(modes.shapes[:, k], lm.M))
                   for k, w in enumerate(modes.frequencies)]


@dataclass(frozen=True)
class Campbell:
    """Modal frequencies against spin rate.

    ``spin_rates`` (n,) [rad/s]; ``frequencies`` (n, 8) [rad/s] (NaN where fewer oscillatory
    modes); ``growth`` (n,) the largest real part of the eigenvalues [1/s], rigid drift
    excluded; ``unstable`` (n,) bool; ``separation`` (n,) equilibrium |R| [m]; ``failed``
    the spin rates with no equilibrium (e.g. beyond the cables' centrifugal limit).
    """

    spin_rates: np.ndarray
    frequencies: np.ndarray
    growth: np.ndarray
    unstable: np.ndarray
    separation: np.ndarray
    failed: tuple


def campbell(case, spin_rates):
    """Solve the equilibrium and the modes at each spin rate (continuing from the previous one)."""
    spin_rates = np.asarray(spin_rates, float)
    n = len(spin_rates)
    freqs = np.full((n, 8), np.nan)
    growth, sep = np.full(n, np.nan), np.full(n, np.nan)
    unstable = np.zeros(n, bool)
    failed = []
    p = None
    for i, Om in enumerate(spin_rates):
        c = dataclasses.replace(case, Omega=float(Om))
        try:
            e = eqm.solve(c, p0=p)
        except eqm.ConvergenceError:
            try:
                e = eqm.solve(c)
            except eqm.ConvergenceError:
                failed.append(float(Om))
                p = None
                continue
        p = np.array(e.p)
        modes = linear.linearize(c, e).modes()
        w = modes.frequencies[:8]
        freqs[i, :len(w)] = w
        growth[i] = modes.growth
        unstable[i] = modes.unstable
        sep[i] = e.separation
    return Campbell(spin_rates, freqs, growth, unstable, sep, tuple(failed))


@dataclass(frozen=True)
class ValidityMap:
    """The linear model's error against the nonlinear model as the initial perturbation grows.

    ``angular``: scale factors s of the scenario's rates (separation at R_e), the largest body
    angle reached [rad] and the relative error of the angles; ``radial``: offsets f of the
    initial separation from R_e as a fraction of the equilibrium stretch (scenario's rates
    kept), and the relative errors of the distance and of the angles. A relative error is the
    largest |linear − nonlinear| over the run divided by the largest nonlinear excursion.
    ``marks`` maps scenario names to their (f, distance error, angle error) on the radial sweep.
    """

    angular_scale: np.ndarray
    angular_amplitude: np.ndarray
    angular_error: np.ndarray
    radial_fraction: np.ndarray
    radial_distance_error: np.ndarray
    radial_angle_error: np.ndarray
    stretch: float
    marks: dict


def relative_errors(nonlinear, linear_response, equilibrium):
    """(distance error, angle error): each the largest |linear - nonlinear| over the run divided
    by the largest nonlinear excursion of that kind (paper quantities, Figs 4-5)."""
    a = responses.paper_quantities(nonlinear, equilibrium)
    b = responses.paper_quantities(linear_response, equilibrium)
    Re = equilibrium.separation
    dist = np.abs(b["distance"] - a["distance"]).max() / max(np.abs(a["distance"] - Re).max(), 1e-300)
    names = ("phi1", "phi2", "theta1", "theta2")
    ang_amp = max(np.abs(a[k]).max() for k in names)
    ang = max(np.abs(b[k] - a[k]).max() for k in names) / max(ang_amp, 1e-300)
    return float(dist), float(ang), float(ang_amp)


def validity_map(case, scenario="case1", t_end=300.0, dt=0.5, rtol=1e-9,
                 scales=(0.1, 0.3, 1, 3, 10, 30), fractions=(-1.2, -1.0, -0.6, -0.3, -0.1, 0.1, 0.3, 0.6, 1.0),
                 marks=("case1", "case2")):
    """Sweep the initial perturbation of ``scenario`` and measure the linear model's error."""
    e = eqm.solve(case)
    lm = linear.linearize(case, e)
    sc = case.scenario(scenario)
    t = responses.time_grid(t_end, dt)
    stretch = e.separation - float(eqm.start_point(case)[3])      # R_e minus the unstretched separation
    e_hat = np.asarray(e.R) / e.separation

    def run(q0, qdot0):
        nl = responses.simulate_nonlinear(case, e, q0, qdot0, t, rtol=rtol)
        li = responses.simulate_linear(lm, q0, qdot0, t)
        return relative_errors(nl, li, e)

    ang_amp, ang_err = [], []
    for s in scales:
        d, a, amp = run(np.zeros(9), s * np.asarray(sc.rates))
        ang_amp.append(amp)
        ang_err.append(a)
    rad_d, rad_a = [], []
    for f in fractions:
        q0 = np.zeros(9)
        q0[3:6] = f * stretch * e_hat
        d, a, _ = run(q0, np.asarray(sc.rates))
        rad_d.append(d)
        rad_a.append(a)
    marked = {}
    for name in marks:
        if name in case.scenarios:
            q0, qdot0 = responses.initial_q(e, case.scenario(name))
            f = float(q0[3:6] @ e_hat / stretch)
            d, a, _ = run(q0, qdot0)
            marked[name] = (f, d, a)
    return ValidityMap(np.array(scales, float), np.array(ang_amp), np.array(ang_err), np.array(fractions, float),
                       np.array(rad_d), np.array(rad_a), float(stretch), marked)
