"""Time responses of the nonlinear and the linear model from one initial condition, and the
comparison of Figs 4-5.

The nonlinear model is integrated by :class:`cablestation.propagator.Propagator`; the linear
model (eq 87) by its exact one-step maps.
"""

from dataclasses import dataclass

import numpy as np

from . import checks, coords
from .case import Q_PHI, Q_R, Q_THETA, Orbit
from .defaults import RTOL
from .errors import InputError
from .nonlinear import SLICES, Cables, Model
from .propagator import Propagator, tolerance_scale


def initial_q(equilibrium, scenario):
    """(q0, qdot0) of a scenario: dq, with R moved to ``separation`` along R_e if given.

    With heavy cables (``equilibrium.nodes``, n of them) q0 and qdot0 have 9 + 3n numbers: the
    scenario acts on the 9 body coordinates, and the nodes start where the equilibrium has them,
    at rest in the spin frame (their 3n coordinates 0)."""
    nodes = getattr(equilibrium, "nodes", None)
    extra = 0 if nodes is None else 3 * len(nodes)
    q0 = np.r_[np.array(scenario.dq, dtype=float), np.zeros(extra)]
    if scenario.separation is not None:
        Re = np.asarray(equilibrium.R)
        q0[Q_R] += (scenario.separation - equilibrium.separation) * Re / np.linalg.norm(Re)
    return q0, np.r_[np.array(scenario.rates, dtype=float), np.zeros(extra)]


@dataclass(frozen=True)
class Response:
    """A time response with the CLI's CSV quantities (SI, radians).

    ``q`` (n, 9): rotation vectors of each body relative to its equilibrium attitude (body
    axes) and r = R - R_e, then with heavy cables the nodes' displacements (n, 9 + 3 nodes;
    docs/cables.md); ``qdot`` likewise; ``separation`` the distance between the centres
    (nonlinear: |R|; linear: to first order, :func:`first_order_separation`); ``omega1``, ``omega2``
    absolute angular velocities in body axes; ``tensions`` (n, N) (with heavy cables at body
    1's ends, ``tensions_b`` (n, N) at body 2's and ``deflection`` (n, N) each cable's largest
    distance of a node from its chord [m]; None without heavy cables). Nonlinear responses also
    carry ``states`` (n, 20 + 6 nodes), ``energy`` and ``H`` (inertial angular momentum, (n, 3)), and the
    cables' unstretched lengths ``l0`` (n, N), ``cut`` (n, N) and the winches' power
    ``winch_power`` (n,) [W] (docs/winches.md), the Jacobi integral ``jacobi`` (n,) [J] (the
    energy off orbit) and ``spin_axis`` (n, 3), the inertial direction of H (docs/orbit.md), and
    the ``orbit`` they ran on (None: none). At a time where an input changes, the outputs are
    those of the interval that ends there.

    The rigid turn of the whole system about the spin axis is a free motion (a zero
    eigenvalue of the linear model): a perturbation that carries angular momentum about z sets
    it drifting, in both models. q then drifts with it, r2 = R_e φ and the z angles phi3, theta3
    by φ, while the bodies keep their attitude to the line through the centres; the z angles of
    :func:`paper_quantities` are measured from that line, and the distance does not see the turn.
    """

    model: str
    t: np.ndarray
    q: np.ndarray
    qdot: np.ndarray
    separation: np.ndarray
    omega1: np.ndarray
    omega2: np.ndarray
    tensions: np.ndarray
    states: np.ndarray | None = None
    energy: np.ndarray | None = None
    H: np.ndarray | None = None
    nfev: int = 0
    l0: np.ndarray | None = None
    cut: np.ndarray | None = None
    winch_power: np.ndarray | None = None
    jacobi: np.ndarray | None = None
    spin_axis: np.ndarray | None = None
    orbit: "Orbit | None" = None
    tensions_b: np.ndarray | None = None
    deflection: np.ndarray | None = None


def time_grid(t_end, dt):
    """0, dt, 2 dt, ..., t_end (t_end included) [s]; InputError for a bad t_end or dt."""
    t_end, dt = checks.positive_time(t_end, "t_end"), checks.positive_time(dt, "dt")
    if dt > t_end:
        raise InputError(f"dt: must not exceed t_end = {t_end!r} s, got {dt!r}")
    n = int(np.floor(t_end / dt + 1e-9))
    t = np.round(np.arange(n + 1) * dt, 12)      # 0.3, not 0.30000000000000004
    return t if t[-1] >= t_end * (1 - 1e-12) else np.append(t, t_end)


def nonlinear_outputs(model, equilibrium, t, Y, invariants=True, cab=None):
    """Response quantities of nonlinear states Y (n, 20) at times t; energy, H and the winch
    power only with ``invariants`` (they cost as much again, and a co-simulation step rarely
    reads them). ``cab``: the cable inputs at t (:class:`~cablestation.nonlinear.Cables`),
    default the model's current ones."""
    q, qdot = coords.q_from_states(equilibrium, model.Omega, Y)
    S = SLICES
    cab = model.cables_at(t) if cab is None else cab
    E = H = J = axis = None
    if invariants:
        E, H = model.energy(Y, cab), model.angular_momentum(t, Y)
        J, axis = model.jacobi(t, Y, cab, E=E, H=H), model.spin_axis(t, Y, H=H)
    heavy = model.chains is not None
    return Response(model="nonlinear", t=t, q=q, qdot=qdot, separation=np.linalg.norm(Y[:, S.R], axis=1),
                    omega1=Y[:, S.omega1].copy(), omega2=Y[:, S.omega2].copy(),
                    tensions=model.cable_tensions(Y, cab)[1], states=Y, energy=E, H=H,
                    l0=np.array(cab.l0), cut=~np.asarray(cab.alive),
                    winch_power=model.winch_power(Y, cab) if invariants else None, jacobi=J, spin_axis=axis,
                    orbit=model.orbit, tensions_b=model.end_tensions(Y, cab) if heavy else None,
                    deflection=model.deflections(Y) if heavy else None)


def simulate_nonlinear(case, equilibrium, q0, qdot0, t, rtol=RTOL, torques=None, schedule=None, orbit=None):
    """Nonlinear response at times t (from t[0]) from deviation q0 and rates qdot0.

    ``torques``: external torques on the bodies (body axes) [N m], either constant, shape (2, 3),
    or a history of shape (len(t), 6) = (T1, T2) held from each t[k] to t[k+1], as a
    co-simulation master applies inputs at communication points. With a history the
    integrator lands on every t[k] and restarts wherever the torques change.

    ``schedule``: the winches and cuts (:class:`~cablestation.case.Schedule`); the integrator
    lands exactly on each of its breakpoints and sets the new inputs there.

    ``orbit``: the circular orbit (:class:`~cablestation.case.Orbit`) of the run, default the
    case's (docs/orbit.md); the equilibrium stays the orbit-free one, the state the orbit
    perturbs.
    """
    t = checks.times(t)
    nodes = getattr(equilibrium, "nodes", None)
    dim = 9 + (0 if nodes is None else 3 * len(nodes))
    q0, qdot0 = checks.coordinates(q0, "q0", dim), checks.coordinates(qdot0, "qdot0", dim)
    if orbit is not None and not isinstance(orbit, Orbit):
        raise InputError(f"orbit: expected a cablestation.case.Orbit or None, got {orbit!r}")
    model = Model(case, orbit=orbit)
    history = None
    T = np.zeros((2, 3))
    if torques is not None:
        torques = checks.torques(torques, len(t))
        if torques.shape == (2, 3):
            T = torques
        else:
            history = torques
            T = history[0].reshape(2, 3)
    model.set_torques(*T)
    if schedule:
        model.set_cables(t[0], schedule.l0(t[0]), schedule.rates(t[0]), ~schedule.cut(t[0]))
    y0 = coords.state_from_q(equilibrium, case.Omega, q0, qdot0)
    prop = Propagator(model, t[0], y0, rtol, tolerance_scale(case, equilibrium, y0))
    events = set(schedule.breakpoints.tolist()) if schedule else set()
    if history is not None:
        events |= set(t[1:-1].tolist())
    events = sorted(b for b in events if t[0] < b < t[-1]) + [t[-1]]
    Y = np.empty((len(t), len(y0)))
    parts = []
    i = 0
    for b in events:
        j = int(np.searchsorted(t, b, side="right"))
        if j > i:
            Y[i:j] = prop.run(t[i:j])
            parts.append(model.cables_at(t[i:j]))
        if b < t[-1]:
            prop.advance(b)
            if history is not None:
                T = history[j - 1].reshape(2, 3)      # the row of the last output time <= b
            prop.set_input(T[0], T[1], schedule.rates(b) if schedule else None,
                           schedule.cut(b) if schedule else None)
        i = j
    cab = Cables(*(np.concatenate([getattr(p, f) for p in parts]) for f in Cables._fields))
    r = nonlinear_outputs(model, equilibrium, t, Y, cab=cab)
    return Response(**{**r.__dict__, "nfev": prop.nfev})


def linear_propagator(lm, dt):
    """Exact one-step maps of the linear model over dt: x(t + dt) = Φ x(t) + Γ u (u constant)."""
    A, B = lm.state_space()
    n, m = A.shape[0], B.shape[1]
    big = np.zeros((n + m, n + m))
    big[:n, :n], big[:n, n:] = A * dt, B * dt
    from scipy.linalg import expm

    E = expm(big)
    return E[:n, :n], E[:n, n:]


def simulate_linear(lm, q0, qdot0, t, torques=None):
    """Exact response of M q'' + C q' + K q = B_u u at times t (constant u = torques (2, 3)).

    x = (q, q') follows x(t + h) = Φ(h) x(t) + Γ(h) u (:func:`linear_propagator`), one map per
    step size h (t's steps rounded to 1e-12 s). With heavy cables q0, qdot0 have lm.dim = 9 + 3n
    numbers, or 9 (the nodes then start at equilibrium, at rest).
    """
    t = checks.times(t)
    q0, qdot0 = checks.coordinates(q0, "q0", lm.dim), checks.coordinates(qdot0, "qdot0", lm.dim)
    if torques is not None and checks.torques(torques, len(t)).shape != (2, 3):
        raise InputError("torques: the linear response takes constant torques, shape (2, 3)")
    u = np.zeros(6) if torques is None else np.asarray(torques, float).ravel()
    d = lm.dim
    X = np.empty((len(t), 2 * d))
    X[0] = np.r_[q0, qdot0]
    h = np.round(np.diff(t), 12)
    ends = np.r_[np.flatnonzero(h[1:] != h[:-1]) + 1, len(h)]       # runs of equal steps: h[i:j]
    maps = {}
    i = 0
    for j in ends.tolist():
        if h[i] not in maps:
            maps[h[i]] = linear_propagator(lm, h[i])
        Phi, Gam = maps[h[i]]
        X[i + 1:j + 1] = _uniform_run(Phi, Gam @ u, X[i], j - i)
        i = j
    return linear_outputs(lm, t, X[:, :d], X[:, d:])


def _uniform_run(Phi, g, x0, n):
    """x_1 .. x_n of x_{k+1} = Φ x_k + g from x_0, shape (n, len(x0)).

    In blocks of m ≈ √n steps: the powers Φ^1 .. Φ^m, stacked, and the sums c_j = Σ_{i<j} Φ^i g
    are made once; then each block is x_{b+j} = Φ^j x_b + c_j, one matrix-vector product."""
    d = len(x0)
    m = max(1, min(n, int(np.sqrt(n))))
    P = np.empty((m, d, d))
    c = np.empty((m, d))
    P[0], c[0] = Phi, g
    for j in range(1, m):
        P[j] = Phi @ P[j - 1]
        c[j] = Phi @ c[j - 1] + g
    P = P.reshape(m * d, d)
    out = np.empty((n, d))
    x = x0
    for b in range(0, n, m):
        k = min(m, n - b)
        out[b:b + k] = (P[:k * d] @ x).reshape(k, d) + c[:k]
        x = out[b + k - 1]
    return out


def linear_outputs(lm, t, q, qdot):
    """Response quantities of the linear model (eqs 72-74 for ω, first-order tensions); with heavy
    cables also the first-order tensions at body 2's ends and deflections (LinearModel.end_tensions,
    LinearModel.deflections)."""
    e, Om = lm.equilibrium, lm.case.Omega
    W1, W2 = Om * e.A[:, 2], Om * e.B[:, 2]
    omega1 = W1 + qdot[:, Q_PHI] + np.cross(W1, q[:, Q_PHI])       # eq 74
    omega2 = W2 + qdot[:, Q_THETA] + np.cross(W2, q[:, Q_THETA])
    return Response(model="linear", t=t, q=q, qdot=qdot, separation=first_order_separation(e, q[:, Q_R]),
                    omega1=omega1, omega2=omega2, tensions=lm.tensions(q, qdot),
                    tensions_b=lm.end_tensions(q, qdot) if lm.is_heavy else None,
                    deflection=lm.deflections(q) if lm.is_heavy else None)


def first_order_separation(equilibrium, r):
    """The distance between the centres to first order in r = R - R_e: |R_e| + ê·r, ê = R_e/|R_e|
    [m]; r (..., 3). The exact |R_e + r| of a linear response would turn its rigid drift about z
    (r ⊥ ê, growing without bound) into a spurious stretch |r|²/(2|R_e|)."""
    Re = np.asarray(equilibrium.R)
    return np.linalg.norm(Re) + np.asarray(r) @ (Re / np.linalg.norm(Re))


PAPER_QUANTITIES = ("distance", "phi1", "phi2", "phi3", "theta1", "theta2", "theta3")
"""What Figs 4-5 plot: distance between the centres, body angles about x and y, and z-axis
angles phi3, theta3 measured, as there, from the line through the centres of mass."""


def paper_quantities(response, equilibrium):
    """The quantities of Figs 4-5 of a response, dict name -> (n,) [m, rad].

    In the linear model the distance is taken to first order, |R_e| + ê·r (ê = R_e/|R_e|):
    the rigid drift about z adds ê⊥·r terms that a naive |R_e + r| would turn into spurious
    stretch. The z-axis angles are each body's rotation about the spin axis minus the
    azimuth of R (exact atan2 in the nonlinear model, first order in the linear one).
    """
    Re = np.asarray(equilibrium.R)
    e_hat = Re / np.linalg.norm(Re)
    perp = np.cross([0.0, 0.0, 1.0], e_hat)
    q = response.q
    if response.model == "linear":
        distance = first_order_separation(equilibrium, q[:, Q_R])
        azimuth = q[:, Q_R] @ perp / np.hypot(Re[0], Re[1])
    else:
        distance = response.separation
        R = Re + q[:, Q_R]
        azimuth = np.arctan2(R @ perp, R @ np.r_[e_hat[:2], 0.0] / np.hypot(*e_hat[:2]))
    spin1, spin2 = equilibrium.A[:, 2], equilibrium.B[:, 2]
    return {"distance": distance, "phi1": q[:, 0], "phi2": q[:, 1], "phi3": q[:, Q_PHI] @ spin1 - azimuth,
            "theta1": q[:, 6], "theta2": q[:, 7], "theta3": q[:, Q_THETA] @ spin2 - azimuth}


def compare(nonlinear, linear_response, equilibrium):
    """Max and RMS differences, linear minus nonlinear, per paper quantity: dict name -> (max, rms)."""
    a = paper_quantities(nonlinear, equilibrium)
    b = paper_quantities(linear_response, equilibrium)
    return {k: (float(np.abs(b[k] - a[k]).max()), float(np.sqrt(np.mean((b[k] - a[k]) ** 2)))) for k in a}
