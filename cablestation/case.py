"""The system description: two rigid bodies, N cables, the spin rate, named scenarios.

Everything here is SI and radians and imports only numpy. Reading TOML files and converting
units lives in :mod:`cablestation.caseio`, so the FMU (which carries this module) needs no pint.
"""

from dataclasses import dataclass, field

import numpy as np

from .defaults import T_END
from .errors import CaseError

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

    Raises CaseError naming each invalid field; ``dq`` and ``rates`` are held as read-only copies.
    """

    dq: np.ndarray
    rates: np.ndarray
    separation: float | None = None
    t_end: float = T_END
    description: str = ""

    def __post_init__(self):
        problems = []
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
class Case:
    """Two bodies joined by N cables, spinning at Omega about z (Fig. 2).

    Attachment points ``a`` (body 1 axes) and ``b`` (body 2 axes) have shape (N, 3) [m];
    ``AE`` [N], ``l0`` [m] and axial ``damping`` [N s/m] (default zeros) have shape (N,);
    ``Omega`` is the spin rate [rad/s]. Validated on construction (CaseError lists every
    problem); the arrays, the bodies' inertias included, are read-only afterwards. ``units``
    maps the unit keys the case file declared (e.g. ``"length"``) to (unit name, SI value of
    one unit), for display only (:mod:`cablestation.report`).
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

    def __post_init__(self):
        if self.damping is None:
            object.__setattr__(self, "damping", np.zeros(len(np.atleast_1d(self.l0))))
        problems = validate(self)
        if problems:
            raise CaseError(problems, source=self.name)
        for name in ("a", "b", "AE", "l0", "damping"):
            arr = np.array(getattr(self, name), dtype=float)
            arr.setflags(write=False)
            object.__setattr__(self, name, arr)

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

    def scenario(self, name: str) -> Scenario:
        """The named scenario; raises CaseError naming the known ones."""
        try:
            return self.scenarios[name]
        except KeyError:
            known = ", ".join(sorted(self.scenarios)) or "none"
            raise CaseError([f"scenario: unknown scenario {name!r} (known: {known})"], self.name) from None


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
    if not isinstance(getattr(case, "scenarios", {}), dict) or not all(
            isinstance(s, Scenario) for s in getattr(case, "scenarios", {}).values()):
        problems.append("scenarios: expected a dict of name -> Scenario")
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
