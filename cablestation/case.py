"""The system description: two rigid bodies, N cables, the spin rate, named scenarios.

Everything here is SI and radians and imports only numpy. Reading TOML files and converting
units lives in :mod:`cablestation.caseio`, so the FMU (which carries this module) needs no pint.
"""

from dataclasses import dataclass, field

import numpy as np

from .defaults import T_END
from .errors import CaseError

MAX_SEGMENTS = 1000
"""The most segments a cable may have (docs/cables.md)."""
Q_NAMES = ("phi1", "phi2", "phi3", "r1", "r2", "r3", "theta1", "theta2", "theta3")
"""Names of the linear model's coordinates q = (φ', r, θ') (eq 80)."""
Q_PHI, Q_R, Q_THETA = slice(0, 3), slice(3, 6), slice(6, 9)
"""The blocks of q (and of the equilibrium's p = (φ, R, θ), eq 28): body 1's rotation, the
translation, body 2's rotation."""


def _read_only(value):
    """A read-only float copy of value, or value itself if it is not numeric (validation reports it)."""
    try:
        arr = np.array(value, dtype=float)
    except (TypeError, ValueError):
        return value
    arr.setflags(write=False)
    return arr


@dataclass(frozen=True)
class Body:
    """A rigid body: mass [kg] and inertia tensor (dyadic) about its centre of mass in body axes
    [kg m²], shape (3, 3). The inertia is held as a read-only copy; :class:`Case` validates it."""

    mass: float
    inertia: np.ndarray

    def __post_init__(self):
        object.__setattr__(self, "inertia", _read_only(self.inertia))


@dataclass(frozen=True)
class Winch:
    """A winch schedule: the unstretched length of ``cable`` (a number from 1, or ``"all"``)
    is piecewise linear through the points (t [s], l0 [m]), held at l0[0] before t[0] and at
    l0[-1] after t[-1]. Checked against the case by :func:`input_problems`."""

    cable: "int | str"
    t: np.ndarray
    l0: np.ndarray

    def __post_init__(self):
        object.__setattr__(self, "t", _read_only(np.atleast_1d(self.t)))
        object.__setattr__(self, "l0", _read_only(np.atleast_1d(self.l0)))


@dataclass(frozen=True)
class Cut:
    """Cable ``cable`` (a number from 1) breaks at time t [s] and carries nothing from then on."""

    cable: int
    t: float


@dataclass(frozen=True)
class Orbit:
    """A circular orbit of the system's centre of mass (docs/orbit.md): its rate n [rad/s] (>= 0;
    0 is no orbit), the tilt β of the orbit normal from the spin axis, about x [rad], and the
    anomaly u0 of the local vertical at t = 0, from the line of nodes x [rad]. Raises CaseError
    naming each invalid field."""

    rate: float
    tilt: float = 0.0
    anomaly: float = 0.0

    def __post_init__(self):
        problems = []
        for name in ("rate", "tilt", "anomaly"):
            value = _finite_array(problems, f"orbit.{name}", getattr(self, name), ())
            if value is not None:
                object.__setattr__(self, name, float(value))
        if isinstance(self.rate, float) and not self.rate >= 0:
            problems.append(f"orbit.rate: must be an angular rate >= 0 (0: no orbit), got {self.rate}")
        if problems:
            raise CaseError(problems, source="Orbit")


@dataclass(frozen=True)
class Scenario:
    """Initial condition for a time response.

    Parameters
    ----------
    dq : ndarray, shape (9,)
        Initial deviation of q = (φ', r, θ') from equilibrium [rad, m].
    rates : ndarray, shape (9,)
        dq/dt at t = 0: angular parts are each body's angular velocity relative to the spin
        frame in its own axes (ω − AΩẑ) [rad/s]; the translational part is Ṙ in the spin frame
        [m/s].
    separation : float or None
        If given, the initial distance between the centres [m], measured along the
        equilibrium direction of R; dq's translational part is added on top.
    t_end : float
        Default end time [s]; 300 s (``defaults.T_END``) if not given.
    description : str
        A line saying what the scenario shows.
    winch : tuple of Winch
        Winch schedules (docs/winches.md); cables without one keep the case's l0.
    cut : tuple of Cut
        Cable cuts.
    orbit : Orbit or None
        The scenario's own orbit, instead of the case's (None: the case's).

    Raises CaseError naming each invalid field; ``dq`` and ``rates`` are held as read-only copies.
    """

    dq: np.ndarray
    rates: np.ndarray
    separation: float | None = None
    t_end: float = T_END
    description: str = ""
    winch: tuple = ()
    cut: tuple = ()
    orbit: Orbit | None = None

    def __post_init__(self):
        problems = []
        if self.orbit is not None and not isinstance(self.orbit, Orbit):
            problems.append(f"orbit: expected an Orbit or None, got {self.orbit!r}")
        object.__setattr__(self, "winch", tuple(self.winch))
        object.__setattr__(self, "cut", tuple(self.cut))
        if not all(isinstance(w, Winch) for w in self.winch):
            problems.append("winch: expected Winch schedules")
        if not all(isinstance(c, Cut) for c in self.cut):
            problems.append("cut: expected Cut entries")
        for name in ("dq", "rates"):
            arr = _finite_array(problems, name, getattr(self, name), (9,))
            if arr is not None:
                object.__setattr__(self, name, _read_only(arr))
        if self.separation is not None:
            sep = _finite_array(problems, "separation", self.separation, ())
            if sep is not None and not sep > 0:
                problems.append(f"separation: must be a length > 0 m, got {float(sep)}")
        t_end = _finite_array(problems, "t_end", self.t_end, ())
        if t_end is not None and not t_end > 0:
            problems.append(f"t_end: must be a time > 0 s, got {float(t_end)}")
        if not isinstance(self.description, str):
            problems.append(f"description: expected a string, got {self.description!r}")
        if problems:
            raise CaseError(problems, source="Scenario")


@dataclass(frozen=True)
class Declared:
    """A heavy-cable case's bodies and attachments as declared, before the cables' end halves
    were lumped into the bodies (docs/cables.md); ``c1``, ``c2`` are where the new centres of
    mass are in each body's axes relative to the declared ones [m]."""

    body1: Body
    body2: Body
    a: np.ndarray
    b: np.ndarray
    c1: np.ndarray
    c2: np.ndarray


@dataclass(frozen=True)
class Case:
    """Two bodies joined by N cables, spinning at Omega about z (Fig. 2).

    Attachment points ``a`` (body 1 axes) and ``b`` (body 2 axes) have shape (N, 3) [m];
    ``AE`` [N], ``l0`` [m] and axial ``damping`` [N s/m] (default zeros) have shape (N,);
    ``Omega`` is the spin rate [rad/s]. Validated on construction (CaseError lists every
    problem); the arrays, the bodies' inertias included, are read-only afterwards. ``units``
    maps the unit keys the case file declared (e.g. ``"length"``) to (unit name, SI value of
    one unit), for display only (:mod:`cablestation.report`). ``orbit`` (an :class:`Orbit`, or
    None off orbit) puts the system on a circular orbit (docs/orbit.md).
    """

    name: str
    body1: Body
    body2: Body
    a: np.ndarray
    b: np.ndarray
    AE: np.ndarray
    l0: np.ndarray
    Omega: float
    damping: np.ndarray | None = None
    tension_only: bool = True
    scenarios: dict[str, Scenario] = field(default_factory=dict)
    description: str = ""
    units: dict = field(default_factory=dict, compare=False)
    orbit: Orbit | None = None
    cable_mass: np.ndarray | None = None
    segments: np.ndarray | None = None
    declared: "Declared | None" = None

    def __post_init__(self):
        n = len(np.atleast_1d(self.l0))
        for name, default in (("damping", 0.0), ("cable_mass", 0.0), ("segments", 1)):
            value = getattr(self, name)
            # a massless case's defaults follow a change of N (dataclasses.replace with new cables)
            if value is None or (name != "damping" and _all_equal(value, default) and np.shape(value) != (n,)):
                object.__setattr__(self, name, np.full(n, default))
        problems = validate(self)
        if problems:
            raise CaseError(problems, source=self.name)
        for name in ("a", "b", "AE", "l0", "damping", "cable_mass"):
            arr = np.array(getattr(self, name), dtype=float)
            arr.setflags(write=False)
            object.__setattr__(self, name, arr)
        seg = np.array(self.segments, dtype=int)
        seg.setflags(write=False)
        object.__setattr__(self, "segments", seg)
        if self.declared is None and np.any(self.cable_mass > 0):
            self._lump()

    def _lump(self):
        """Put the cables' end halves into the bodies (lump) and keep what was declared."""
        m1, I1, c1, m2, I2, c2 = lump(self.body1.mass, self.body1.inertia, self.body2.mass, self.body2.inertia,
                                      self.a, self.b, self.cable_mass, self.segments)
        object.__setattr__(self, "declared", Declared(self.body1, self.body2, self.a, self.b, c1, c2))
        for name, value in (("body1", Body(m1, I1)), ("body2", Body(m2, I2)), ("a", self.a - c1),
                            ("b", self.b - c2)):
            if isinstance(value, np.ndarray):
                value = np.array(value)
                value.setflags(write=False)
            object.__setattr__(self, name, value)

    @property
    def heavy(self) -> bool:
        """Whether any cable has interior nodes (chains.py); False: the paper's massless model."""
        return bool(np.any((self.cable_mass > 0) & (self.segments > 1)))

    @property
    def N(self) -> int:
        """Number of cables."""
        return len(self.l0)

    @property
    def k(self) -> np.ndarray:
        """Axial stiffnesses k_i = A_i E_i / l0_i [N/m] (eq 13), shape (N,)."""
        return self.AE / self.l0

    @property
    def m(self) -> float:
        """Reduced mass m = m1 m2 / (m1 + m2) [kg] (eq 8)."""
        m1, m2 = self.body1.mass, self.body2.mass
        return m1 * m2 / (m1 + m2)

    def orbit_for(self, scenario: "Scenario | None" = None) -> "Orbit | None":
        """The orbit a run of ``scenario`` is on: the scenario's own, else the case's (None: none)."""
        if scenario is not None and scenario.orbit is not None:
            return scenario.orbit
        return self.orbit

    def scenario(self, name: str) -> Scenario:
        """The named scenario; raises CaseError naming the known ones."""
        try:
            return self.scenarios[name]
        except KeyError:
            known = ", ".join(sorted(self.scenarios)) or "none"
            raise CaseError([f"scenario: unknown scenario {name!r} (known: {known})"], self.name) from None


def lump(mass1, I1, mass2, I2, a, b, cable_mass, segments):
    """The bodies with the cables' end halves (mass μ_i / 2 = m_i / (2 M_i) at each attachment)
    added as point masses: (m1, I1, c1, m2, I2, c2), with c the new centre of mass in the body's
    axes relative to the old one and I about the new centre (parallel-axis theorem). The
    attachments about the new centres are a - c1, b - c2. A massless cable adds nothing."""
    end = np.where(np.asarray(cable_mass) > 0, np.asarray(cable_mass) / (2.0 * np.asarray(segments)), 0.0)

    def one(mass, I, pts):
        total = mass + end.sum()
        c = (end @ pts) / total
        d = pts - c

        def point(m, r):               # inertia of point masses m at r about the origin
            return np.einsum("n,nij->ij", m, np.einsum("ni,ni->n", r, r)[:, None, None] * np.eye(3)
                             - r[:, :, None] * r[:, None, :])

        return total, np.asarray(I, float) + point(np.array([mass]), -c[None]) + point(end, d), c

    m1, J1, c1 = one(mass1, I1, np.asarray(a, float))
    m2, J2, c2 = one(mass2, I2, np.asarray(b, float))
    return m1, J1, c1, m2, J2, c2


def _all_equal(value, default):
    try:
        return bool(np.all(np.asarray(value, float) == default))
    except (TypeError, ValueError):
        return False


def _finite_array(problems, field_name, value, shape):
    try:
        arr = np.array(value, dtype=float)
    except (TypeError, ValueError):
        problems.append(f"{field_name}: expected numbers of shape {shape}, got {value!r}")
        return None
    if arr.shape != shape:
        problems.append(f"{field_name}: wrong shape; expected {shape} instead of {arr.shape}")
        return None
    if not np.all(np.isfinite(arr)):
        problems.append(f"{field_name}: all entries must be finite, got {arr.tolist()}")
        return None
    return arr


def validate_body(problems, prefix, body):
    """Append to ``problems`` every reason why ``body`` is not a valid rigid body."""
    mass = _finite_array(problems, f"{prefix}.mass", body.mass, ())
    if mass is not None and not mass > 0:
        problems.append(f"{prefix}.mass: must be > 0, got {float(mass)}")
    inertia = _finite_array(problems, f"{prefix}.inertia", body.inertia, (3, 3))
    if inertia is None:
        return
    if not np.allclose(inertia, inertia.T, rtol=1e-12, atol=1e-12 * np.abs(inertia).max()):
        problems.append(f"{prefix}.inertia: must be symmetric, got {inertia.tolist()}")
        return
    J = np.linalg.eigvalsh(inertia)
    if not J[0] > 0:
        problems.append(f"{prefix}.inertia: must be positive definite; principal moments {J.tolist()}")
    elif J[0] + J[1] < J[2] * (1 - 1e-12):
        problems.append(f"{prefix}.inertia: principal moments {J.tolist()} violate the triangle "
                        f"inequality J1 + J2 >= J3 (no rigid body has them)")


def validate(case):
    """Every reason why ``case`` is invalid, as a list of messages naming the field."""
    problems = []
    if not isinstance(case.body1, Body) or not isinstance(case.body2, Body):
        return ["body1, body2: must be Body instances"]
    validate_body(problems, "body1", case.body1)
    validate_body(problems, "body2", case.body2)
    Omega = _finite_array(problems, "spin_rate", case.Omega, ())
    if Omega is not None and Omega == 0:
        problems.append("spin_rate: must be non-zero (the model is about a spinning equilibrium)")
    N = len(np.atleast_1d(case.l0))
    if N == 0:
        problems.append("cable: at least one cable is needed")
        return problems
    a = _finite_array(problems, "cable.a", case.a, (N, 3))
    b = _finite_array(problems, "cable.b", case.b, (N, 3))
    for name, value in (("AE", case.AE), ("l0", case.l0)):
        arr = _finite_array(problems, f"cable.{name}", value, (N,))
        if arr is not None:
            for i in np.flatnonzero(~(arr > 0)):
                problems.append(f"cable[{i + 1}].{name}: must be > 0, got {arr[i]}")
    damping = _finite_array(problems, "cable.damping", case.damping, (N,))
    if damping is not None:
        for i in np.flatnonzero(damping < 0):
            problems.append(f"cable[{i + 1}].damping: must be >= 0, got {damping[i]}")
    mass = getattr(case, "cable_mass", None)
    mass = None if mass is None else _finite_array(problems, "cable.mass", mass, (N,))
    if mass is not None:
        for i in np.flatnonzero(mass < 0):
            problems.append(f"cable[{i + 1}].mass: must be >= 0, got {mass[i]}")
    segments = getattr(case, "segments", None)
    segments = None if segments is None else _finite_array(problems, "cable.segments", segments, (N,))
    if segments is not None:
        for i in np.flatnonzero(~((segments >= 1) & (segments == np.round(segments)) & (segments <= MAX_SEGMENTS))):
            problems.append(f"cable[{i + 1}].segments: must be a whole number from 1 to {MAX_SEGMENTS}, "
                            f"got {segments[i]:g}")
    orbit = getattr(case, "orbit", None)
    if orbit is not None and not isinstance(orbit, Orbit):
        problems.append(f"orbit: expected an Orbit or None, got {orbit!r}")
    if not isinstance(getattr(case, "scenarios", {}), dict) or not all(
            isinstance(s, Scenario) for s in getattr(case, "scenarios", {}).values()):
        problems.append("scenarios: expected a dict of name -> Scenario")
    else:
        for name, sc in getattr(case, "scenarios", {}).items():
            problems += input_problems(f"scenario.{name}.", sc.winch, sc.cut, N)
    if a is not None and b is not None and not problems:
        x0 = unstretched_x(a, b, np.asarray(case.l0, float))
        if not x0 > 0:
            problems.append(f"cable: the unstretched separation along body x is {x0} m; cables must "
                            "run generally from body 1 along +x to body 2 (R = (x, 0, 0), x > 0)")
        else:
            L = np.linalg.norm(np.array([x0, 0.0, 0.0]) + b - a, axis=1)
            for i in np.flatnonzero(L <= 1e-9 * x0):
                problems.append(f"cable[{i + 1}]: zero length at the unstretched configuration")
    return problems


def unstretched_x(a, b, l0):
    """x of the unstretched coordinates (φ = θ = 0, R = (x, 0, 0)) for cables a -> b.

    Each cable i alone would be unstretched at x_i = sqrt(l0_i² - d_y² - d_z²) - d_x with
    d = b_i - a_i; the mean of the x_i is the Newton start (and exact for parallel cables).
    """
    d = b - a
    lateral = np.maximum(l0**2 - d[:, 1] ** 2 - d[:, 2] ** 2, 0.0)
    return float(np.mean(np.sqrt(lateral) - d[:, 0]))


def _cable_problem(where, cable, N, allow_all):
    if allow_all and cable == "all":
        return None
    if isinstance(cable, bool) or not isinstance(cable, (int, np.integer)) or not 1 <= cable <= N:
        expected = f'a cable number 1 to {N}' + (' or "all"' if allow_all else '')
        return f"{where}cable: unknown cable {cable!r} (expected {expected})"
    return None


def _claim(problems, at, cable, N, allow_all, owner, j, clash):
    """Check an entry's ``cable`` field and give each of its cables to entry j in ``owner``
    (cable number -> entry), or name the entry that has it already."""
    bad = _cable_problem(at, cable, N, allow_all)
    if bad:
        problems.append(bad)
        return
    for i in range(1, N + 1) if cable == "all" else [cable]:
        if i in owner:
            problems.append(f"{at}cable: cable {i} {clash}[{owner[i]}]")
        else:
            owner[i] = j


def input_problems(where, winch, cut, N):
    """Every reason why the winch schedules and cuts of a scenario are invalid for N cables,
    as messages naming the field (prefix ``where``, e.g. ``"scenario.deploy."``)."""
    problems = []
    scheduled = {}
    for j, w in enumerate(winch, start=1):
        at = f"{where}winch[{j}]."
        _claim(problems, at, w.cable, N, True, scheduled, j, "already has the schedule winch")
        t = _finite_array(problems, at + "t", w.t, np.shape(w.t)) if np.ndim(w.t) == 1 else None
        l0 = _finite_array(problems, at + "l0", w.l0, np.shape(w.l0)) if np.ndim(w.l0) == 1 else None
        if np.ndim(w.t) != 1 or np.ndim(w.l0) != 1:
            problems.append(f"{at}t, l0: expected two lists of numbers")
            continue
        if t is None or l0 is None:
            continue
        if len(t) != len(l0) or len(t) == 0:
            problems.append(f"{at}t, l0: expected lists of the same length >= 1, got {len(t)} and {len(l0)}")
            continue
        steps = np.flatnonzero(np.diff(t) <= 0)
        if len(steps):
            k = int(steps[0])
            problems.append(f"{at}t: times must be strictly increasing; t[{k + 2}] = {t[k + 1]} follows "
                            f"t[{k + 1}] = {t[k]}")
        for k in np.flatnonzero(~(l0 > 0)):
            problems.append(f"{at}l0: unstretched lengths must be > 0, got l0[{k + 1}] = {l0[k]}")
    cut_by = {}
    for j, c in enumerate(cut, start=1):
        at = f"{where}cut[{j}]."
        _claim(problems, at, c.cable, N, False, cut_by, j, "is already cut by cut")
        tc = _finite_array(problems, at + "t", c.t, ())
        if tc is not None and not tc >= 0:
            problems.append(f"{at}t: a cut must be at t >= 0, got {float(tc)}")
    return problems


class Schedule:
    """The winch and cut inputs of a scenario over time, for a case's N cables.

    Parameters
    ----------
    scenario : Scenario
    l0 : ndarray, shape (N,)
        The case's unstretched lengths [m], kept by cables without a winch.

    Attributes
    ----------
    breakpoints : ndarray
        The times [s] at which a payout rate changes or a cable is cut, ascending: a run lands
        exactly on each and sets the new inputs there.
    """

    def __init__(self, scenario, l0):
        self.N = N = len(l0)
        self._l0 = np.asarray(l0, float)
        self._per = [None] * N
        for w in scenario.winch:
            for i in range(N) if w.cable == "all" else [w.cable - 1]:
                self._per[i] = (np.asarray(w.t, float), np.asarray(w.l0, float))
        self.cut_times = np.full(N, np.inf)
        for c in scenario.cut:
            self.cut_times[c.cable - 1] = float(c.t)
        times = {float(x) for w in scenario.winch for x in w.t} | {float(c.t) for c in scenario.cut}
        self.breakpoints = np.array(sorted(times))

    def __bool__(self):
        return bool(len(self.breakpoints))

    def l0(self, t):
        """The unstretched lengths at time t [m], shape (N,)."""
        return np.array([self._l0[i] if p is None else np.interp(t, *p) for i, p in enumerate(self._per)])

    def rates(self, t):
        """The payout rates dl0/dt in force from time t until the next breakpoint [m/s], (N,)."""
        out = np.zeros(self.N)
        for i, p in enumerate(self._per):
            if p is not None:
                ts, ls = p
                j = int(np.searchsorted(ts, t, side="right")) - 1
                if 0 <= j < len(ts) - 1:
                    out[i] = (ls[j + 1] - ls[j]) / (ts[j + 1] - ts[j])
        return out

    def cut(self, t):
        """Which cables are cut at time t (a cut at t counts), shape (N,) bool."""
        return self.cut_times <= t
