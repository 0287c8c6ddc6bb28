"""The library's face: a :class:`Station` made from a case holds its equilibrium and linear
model and runs, compares and tabulates the time responses of both models.

>>> import cablestation as cs
>>> station = cs.Station("fig3")                # a bundled case name, a TOML path or a Case
>>> round(float(station.equilibrium.separation), 4)    # R_e [m]
58.1205
>>> run = station.simulate("case1", t_end=10.0)
>>> run.to_csv("case1.csv")                     # doctest: +SKIP

Every entry checks its arguments once (:mod:`cablestation.checks`) and raises
:class:`~cablestation.errors.InputError` naming the argument; case data raise
:class:`~cablestation.errors.CaseError`. Results are frozen objects with named fields in SI
units and radians.
"""

import csv
import io
import os
from dataclasses import dataclass, fields
from functools import cached_property
from pathlib import Path
from typing import Literal

import numpy as np

from . import checks, responses
from . import equilibrium as eqm
from . import linear as lin
from .case import Q_NAMES, Case, Orbit, Scenario, Schedule, input_problems
from .caseio import load_case
from .defaults import DT as DEFAULT_DT
from .defaults import RTOL as DEFAULT_RTOL
from .defaults import T_END as DEFAULT_T_END
from .errors import CaseError, InputError

MODELS = ("nonlinear", "linear")


class Tabular:
    """Turns a result's table (:meth:`_table`) into columns, units, a pandas DataFrame or a CSV file."""

    def _table(self) -> list[tuple[str, str, np.ndarray]]:
        """(name, SI unit, values (n,)) of each column, in the order of the CSV."""
        raise NotImplementedError

    def columns(self) -> dict[str, np.ndarray]:
        """Column name -> values, shape (n,), SI units (see :meth:`units`)."""
        return {name: values for name, _, values in self._table()}

    def units(self) -> dict[str, str]:
        """Column name -> its SI unit."""
        return {name: unit for name, unit, _ in self._table()}

    def to_dataframe(self):
        """The columns as a ``pandas.DataFrame`` (needs pandas; ``df.attrs["units"]`` holds the units).

        Returns
        -------
        pandas.DataFrame

        Raises
        ------
        InputError
            If pandas is not installed.
        """
        try:
            import pandas as pd
        except ImportError:
            raise InputError("to_dataframe: needs pandas (pip install pandas); to_csv() needs nothing") from None
        df = pd.DataFrame(self.columns())
        df.attrs["units"] = self.units()
        return df

    def to_csv(self, path: "str | os.PathLike | io.TextIOBase | None" = None) -> "Path | str | None":
        """Write the columns as CSV: a header row of names, then full-precision numbers (SI).

        Parameters
        ----------
        path : str, path-like, text file or None
            Where to write; None returns the CSV as a string.

        Returns
        -------
        pathlib.Path, str or None
            The path written, the CSV text (``path=None``) or None (a file object was given).
        """
        cols = self.columns()
        # one (n, columns) array made Python floats at once, not float() per value
        rows = np.column_stack([np.asarray(v, float) for v in cols.values()]).tolist()
        if path is None:
            buf = io.StringIO()
            _write_csv(buf, cols, rows)
            return buf.getvalue()
        if hasattr(path, "write"):
            _write_csv(path, cols, rows)
            return None
        with open(path, "w", newline="") as f:
            _write_csv(f, cols, rows)
        return Path(path)


def _write_csv(f, cols, rows):
    writer = csv.writer(f)
    writer.writerow(cols)
    if rows:
        # The rows' repr, made in one C call, is the CSV body: repr(float) round-trips, and no
        # number's repr holds ", " or "]".
        f.write(repr(rows)[2:-2].replace("], [", "\r\n").replace(", ", ",") + "\r\n")


@dataclass(frozen=True)
class TimeResponse(responses.Response, Tabular):
    """A time response of one model, SI units and radians.

    Attributes
    ----------
    model : str
        ``"nonlinear"`` or ``"linear"``.
    t : ndarray, shape (n,)
        Times [s].
    q, qdot : ndarray, shape (n, 9), or (n, 9 + 3 n_nodes) with heavy cables
        q = (φ', r, θ') [rad, m] (rotation vectors of each body from its equilibrium attitude,
        body axes; r = R − R_e) and its rates [rad/s, m/s]; columns named by ``Q_NAMES``; with
        heavy cables then each node's displacement from equilibrium (spin frame) [m] and rate
        [m/s] (``LinearModel.q_names``; not in the CSV).
    separation : ndarray, shape (n,)
        Distance between the centres |R| [m].
    omega1, omega2 : ndarray, shape (n, 3)
        Absolute angular velocities of the station and the counterweight, body axes [rad/s].
    tensions : ndarray, shape (n, N)
        Cable tensions [N] (0 while a tension-only cable is slack); with heavy cables at body
        1's end of each cable.
    tensions_b, deflection : ndarray, shape (n, N), or None
        Heavy cables only (docs/cables.md): the tension at body 2's end [N] and the largest
        distance of a node from the cable's chord [m] (the linear model's to first order); in
        the CSV as ``tension_b_k`` and ``deflection_k``.
    states, energy, H : ndarray or None
        Nonlinear responses only: the states (n, 20), the total energy [J] and the inertial
        angular momentum (n, 3) [kg m²/s].
    l0, cut, winch_power : ndarray or None
        Nonlinear responses only: the cables' unstretched lengths (n, N) [m], which are cut
        (n, N), and the power the winches put in (n,) [W] (docs/winches.md); in the CSV when
        a winch or a cut acted.
    jacobi, spin_axis : ndarray or None
        Nonlinear responses only: the Jacobi integral J = E + V - n ĥ·H (n,) [J] (the energy
        off orbit) and the inertial direction of the angular momentum (n, 3) (docs/orbit.md);
        in the CSV on an orbit.
    orbit : Orbit or None
        The circular orbit of the run (None: none).
    nfev : int
        Right-hand-side evaluations (nonlinear).
    """

    def _table(self):
        """time, separation, phi1 .. theta3, omega1_1 .. omega2_3, tension_1 .. tension_N (the CLI's CSV),
        with heavy cables tension_b_1 .. tension_b_N and deflection_1 .. deflection_N, then l0_1 ..
        l0_N, cut_1 .. cut_N and winch_power if a winch or a cut acted, then jacobi and spin_axis_1 ..
        spin_axis_3 on an orbit."""
        q_units = ["rad"] * 3 + ["m"] * 3 + ["rad"] * 3
        return ([("time", "s", self.t), ("separation", "m", self.separation)]
                + [(name, q_units[j], self.q[:, j]) for j, name in enumerate(Q_NAMES)]
                + [(f"omega{b}_{i + 1}", "rad/s", w[:, i]) for b, w in ((1, self.omega1), (2, self.omega2))
                   for i in range(3)]
                + [(f"tension_{k + 1}", "N", self.tensions[:, k]) for k in range(self.tensions.shape[1])]
                + self._cable_table() + self._winch_table() + self._orbit_table())

    def _cable_table(self):
        """tension_b_k [N] (at body 2's end) and deflection_k [m], for a case with heavy cables."""
        if self.tensions_b is None:
            return []
        n = self.tensions_b.shape[1]
        return ([(f"tension_b_{k + 1}", "N", self.tensions_b[:, k]) for k in range(n)]
                + [(f"deflection_{k + 1}", "m", self.deflection[:, k]) for k in range(n)])

    def _orbit_table(self):
        """jacobi [J] and spin_axis_1 .. spin_axis_3 (inertial axes), for a run on an orbit."""
        if self.orbit is None or self.orbit.rate == 0.0 or self.jacobi is None:
            return []
        return [("jacobi", "J", self.jacobi)] + [(f"spin_axis_{i + 1}", "1", self.spin_axis[:, i]) for i in range(3)]

    def _winch_table(self):
        """l0_k [m], cut_k (1 once cut) and winch_power [W], for a run whose winches or cuts acted."""
        if self.l0 is None or not (np.ptp(self.l0, axis=0).any() or self.cut.any()):
            return []
        n = self.l0.shape[1]
        return ([(f"l0_{k + 1}", "m", self.l0[:, k]) for k in range(n)]
                + [(f"cut_{k + 1}", "1", self.cut[:, k].astype(float)) for k in range(n)]
                + [("winch_power", "W", self.winch_power)])


@dataclass(frozen=True)
class Comparison(Tabular):
    """The linear model against the nonlinear one from the same initial condition (Figs 4-5).

    Attributes
    ----------
    nonlinear, linear : TimeResponse
        The two responses, on the same times.
    equilibrium : Equilibrium
        The equilibrium both start about.
    metrics : dict
        Paper quantity -> (max, RMS) of linear − nonlinear over the run: ``distance`` [m]
        between the centres, the body angles about x and y ``phi1``, ``phi2``, ``theta1``,
        ``theta2`` [rad] and the z angles from the line through the centres ``phi3``, ``theta3``
        [rad] (see :func:`cablestation.responses.paper_quantities`).
    """

    nonlinear: TimeResponse
    linear: TimeResponse
    equilibrium: eqm.Equilibrium
    metrics: dict

    def quantities(self) -> dict[str, dict[str, np.ndarray]]:
        """``{"nonlinear": {...}, "linear": {...}}``: each paper quantity against time [m, rad]."""
        return {r.model: responses.paper_quantities(r, self.equilibrium) for r in (self.nonlinear, self.linear)}

    def _table(self):
        """time, then each paper quantity of the nonlinear and of the linear model."""
        qs = self.quantities()
        table = [("time", "s", self.nonlinear.t)]
        for name in responses.PAPER_QUANTITIES:
            unit = "m" if name == "distance" else "rad"
            table += [(f"{name}_{model}", unit, qs[model][name]) for model in MODELS]
        return table


class Station:
    """A case with its equilibrium and linear model, each computed once when first asked for.

    Parameters
    ----------
    case : Case, str or path-like
        A :class:`~cablestation.case.Case`, a bundled case name (``"fig3"``) or the path of a
        TOML case file (see :func:`cablestation.caseio.load_case`).

    Examples
    --------
    >>> st = Station("fig3")
    >>> float(st.modes().frequencies[-1])   # the axial mode [rad/s]  # doctest: +ELLIPSIS
    0.9013...
    """

    def __init__(self, case: "Case | str | os.PathLike"):
        self.case = case if isinstance(case, Case) else load_case(case)

    def __repr__(self) -> str:
        return f"Station({self.case.name!r}: N = {self.case.N} cables, Omega = {self.case.Omega:.6g} rad/s)"

    @cached_property
    def equilibrium(self) -> eqm.Equilibrium:
        """The steady-spin equilibrium (eqs 26-29); raises ConvergenceError if there is none."""
        return eqm.solve(self.case)

    @cached_property
    def linear(self) -> lin.LinearModel:
        """The linear model M q'' + C q' + K q = B_u u about the equilibrium (eqs 68-87)."""
        return lin.linearize(self.case, self.equilibrium)

    def modes(self) -> lin.Modes:
        """Modal analysis of the linear model: frequencies [rad/s], shapes, stability.

        Returns
        -------
        Modes
            See :class:`cablestation.linear.Modes`; computed once, then cached.
        """
        return self._modes

    @cached_property
    def _modes(self) -> lin.Modes:
        return self.linear.modes()

    @property
    def _dim(self):
        """The linear model's number of coordinates, 9 + 3 per heavy-cable node, without solving anything."""
        from .chains import node_counts
        return 9 + 3 * int(node_counts(self.case.cable_mass, self.case.segments).sum())

    def scenario(self, scenario: "str | Scenario") -> Scenario:
        """The scenario of that name in the case, or ``scenario`` itself if it is a Scenario.

        Parameters
        ----------
        scenario : str or Scenario

        Returns
        -------
        Scenario

        Raises
        ------
        CaseError
            An unknown name (the message lists the case's scenarios), or a Scenario whose
            winches or cuts name a cable the case does not have.
        """
        if isinstance(scenario, Scenario):
            problems = input_problems("scenario.", scenario.winch, scenario.cut, self.case.N)
            if problems:
                raise CaseError(problems, self.case.name)
            return scenario
        if not isinstance(scenario, str):
            raise InputError(f"scenario: expected a scenario name or a Scenario, got {scenario!r}")
        return self.case.scenario(scenario)

    def orbit(self, scenario: "str | Scenario | None" = None) -> "Orbit | None":
        """The circular orbit a run of ``scenario`` is on: the scenario's own ``[orbit]``, else the
        case's (None: none; docs/orbit.md)."""
        return self.case.orbit_for(None if scenario is None else self.scenario(scenario))

    def _off_orbit(self, orbit, what):
        """InputError if ``orbit`` puts the system on an orbit (n > 0): ``what`` has no orbit terms."""
        if orbit is not None and orbit.rate > 0:
            raise InputError(f"orbit: {what} is the orbit-free system's (M, C, K about the steady spin), and this "
                             f"run is on an orbit of rate {orbit.rate:.6g} rad/s; use the nonlinear model, which "
                             "carries the gravity gradient (docs/orbit.md)")

    def initial_conditions(self, scenario: "str | Scenario") -> tuple[np.ndarray, np.ndarray]:
        """The initial deviation from equilibrium of a scenario and its rates.

        Parameters
        ----------
        scenario : str or Scenario

        Returns
        -------
        q0, qdot0 : ndarray, shape (9,), or (9 + 3n,) with n heavy-cable nodes
            q = (φ', r, θ') [rad, m] and dq/dt [rad/s, m/s] at t = 0; the nodes' parts 0 (at
            their equilibrium, at rest).
        """
        return responses.initial_q(self.equilibrium, self.scenario(scenario))

    def _inputs(self, scenario, q0, qdot0, t_end, dt, t):
        """The initial condition and the output times, checked once."""
        if scenario is not None and (q0 is not None or qdot0 is not None):
            raise InputError("scenario, q0: give a scenario or an initial condition q0, qdot0, not both")
        if scenario is not None:
            sc = self.scenario(scenario)
            q0, qdot0 = responses.initial_q(self.equilibrium, sc)
            default_end = sc.t_end
        else:
            if q0 is None and qdot0 is None:
                raise InputError("scenario: give a scenario (one of: "
                                 f"{', '.join(self.case.scenarios) or 'none in this case'}) or q0, qdot0")
            d = self._dim
            q0 = np.zeros(d) if q0 is None else checks.coordinates(q0, "q0", d)
            qdot0 = np.zeros(d) if qdot0 is None else checks.coordinates(qdot0, "qdot0", d)
            default_end = DEFAULT_T_END
        if t is not None:
            if t_end is not None or dt is not None:
                raise InputError("t: give the output times t, or t_end and dt, not both")
            return q0, qdot0, checks.times(t)
        t_end = checks.positive_time(default_end if t_end is None else t_end, "t_end")
        dt = checks.positive_time(DEFAULT_DT if dt is None else dt, "dt")
        if dt > t_end:
            raise InputError(f"dt: must not exceed t_end = {t_end!r} s, got {dt!r}")
        return q0, qdot0, responses.time_grid(t_end, dt)

    def simulate(self, scenario: "str | Scenario | None" = None, model: Literal["nonlinear", "linear"] = "nonlinear",
                 *, t_end: float | None = None, dt: float | None = None, t: "np.ndarray | None" = None,
                 rtol: float = DEFAULT_RTOL, q0: "np.ndarray | None" = None, qdot0: "np.ndarray | None" = None,
                 torques: "np.ndarray | None" = None) -> TimeResponse:
        """The time response of one model from a scenario or from a given initial condition.

        Parameters
        ----------
        scenario : str or Scenario, optional
            A scenario of the case (by name) or a :class:`Scenario`; or give ``q0``/``qdot0``.
        model : {"nonlinear", "linear"}
            The nonlinear equations (eqs 1-15, DOP853) or the linear model (eq 87, exact).
        t_end : float, optional
            End time [s]; default the scenario's (300 s without one).
        dt : float, optional
            Output interval [s], default 0.1.
        t : array_like, optional
            Output times [s], strictly increasing, instead of ``t_end`` and ``dt``.
        rtol : float
            Relative tolerance of the nonlinear integration, in [1e-14, 1e-2].
        q0, qdot0 : array_like, shape (9,), optional
            Initial deviation from equilibrium q = (φ', r, θ') [rad, m] and its rates [rad/s, m/s];
            with heavy cables (9 + 3n,) with the nodes' displacements and rates, or (9,) with the
            nodes at their equilibrium, at rest.
        torques : array_like, optional
            External torques on the bodies, each in its own axes [N m]: constant, shape (2, 3);
            or (nonlinear model only) a history of shape (len(t), 6), held over each interval.

        Returns
        -------
        TimeResponse

        Raises
        ------
        InputError
            An argument is invalid (the message names it).
        SimulationError
            The integration failed.
        """
        if model not in MODELS:
            raise InputError(f"model: expected 'nonlinear' or 'linear', got {model!r}")
        rtol = checks.rtol(rtol)
        q0, qdot0, times = self._inputs(scenario, q0, qdot0, t_end, dt, t)
        u = None if torques is None else checks.torques(torques, len(times))
        schedule = None if scenario is None else Schedule(self.scenario(scenario), self.case.l0)
        orbit = self.orbit(scenario)
        if model == "linear":
            self._off_orbit(orbit, "the linear model")
            if u is not None and u.shape != (2, 3):
                raise InputError(f"torques: the linear model takes constant torques of shape (2, 3), got {u.shape}")
            if schedule:
                raise InputError("scenario: its winches and cuts are inputs of the nonlinear model only "
                                 "(the linear model's B_l maps small changes of l0: see linearize)")
            r = responses.simulate_linear(self.linear, q0, qdot0, times, torques=u)
        else:
            if len(q0) > 9 and not (q0[9:].any() or qdot0[9:].any()):
                q0, qdot0 = q0[:9], qdot0[:9]     # nodes at equilibrium, at rest: coords.state_from_q's default
            r = responses.simulate_nonlinear(self.case, self.equilibrium, q0, qdot0, times, rtol=rtol, torques=u,
                                             schedule=schedule, orbit=orbit)
        return TimeResponse(**{f.name: getattr(r, f.name) for f in fields(r)})

    def compare(self, scenario: "str | Scenario | None" = None, *, t_end: float | None = None,
                dt: float | None = None, t: "np.ndarray | None" = None, rtol: float = DEFAULT_RTOL,
                q0: "np.ndarray | None" = None, qdot0: "np.ndarray | None" = None) -> Comparison:
        """Both models from the same initial condition, and their differences (Figs 4-5).

        Parameters
        ----------
        scenario, t_end, dt, t, rtol, q0, qdot0
            As for :meth:`simulate`.

        Returns
        -------
        Comparison
        """
        rtol = checks.rtol(rtol)
        self._off_orbit(self.orbit(scenario), "compare (it runs the linear model)")
        q0, qdot0, times = self._inputs(scenario, q0, qdot0, t_end, dt, t)
        if scenario is not None and Schedule(self.scenario(scenario), self.case.l0):
            raise InputError("scenario: its winches and cuts are inputs of the nonlinear model only; "
                             "compare takes a scenario without them")
        nl = self.simulate(model="nonlinear", t=times, rtol=rtol, q0=q0, qdot0=qdot0)
        li = self.simulate(model="linear", t=times, q0=q0, qdot0=qdot0)
        return Comparison(nonlinear=nl, linear=li, equilibrium=self.equilibrium,
                          metrics=responses.compare(nl, li, self.equilibrium))
