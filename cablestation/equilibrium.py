"""Steady spin: the residual f(p) of eq 26, its Jacobian ∇ = ∇c + ∇d (eqs 30-67) and
Newton-Raphson (eq 29) with the gauge of a rigid turn about z fixed explicitly.

p = (φ1, φ2, φ3, x, y, z, θ1, θ2, θ3): the Euler angles of each body (1-2-3 sequence) and R
in the spin frame (eq 28).
"""

from dataclasses import dataclass

import numpy as np

from . import cables
from .case import unstretched_x
from .errors import ConvergenceError
from .rotations import euler123, euler123_partials

Y_INDEX = 4
"""Index of y in p. A rigid turn of the whole system about z changes (φ3, y, θ3) together
with no physical effect; we remove it by holding y = 0, so R_e lies in the x-z plane."""


def _dynamic_torque(Omega, I, A):
    """T_d = Ω_b × I Ω_b with Ω_b = A (0, 0, Ω) (eqs 18, 33, 37)."""
    W = Omega * A[:, 2]
    return np.cross(W, I @ W)


def residual(case, p, active=None):
    """f(p) of eq 26, shape (9,); works for complex p (complex-step derivatives).

    Cables are the two-sided springs of eq 13; ``active`` (N,) bool, default all, leaves out
    the cables found slack (see :func:`solve`).
    """
    phi, R, theta = p[0:3], p[3:6], p[6:9]
    A, B = euler123(phi), euler123(theta)
    ab, AB = cables.stack(case.a, case.b), np.vstack([A, B])
    l = cables.vectors(ab, AB, R)
    L = np.sqrt(np.sum(l * l, axis=1))
    k = case.k if active is None else np.where(active, case.k, 0.0)
    F = l * (k * (L - case.l0) / L)[:, None]
    Fs, T1, T2 = (np.array(v) for v in cables.resultants(ab, AB, F))
    mW2 = case.m * case.Omega**2
    return np.concatenate([
        _dynamic_torque(case.Omega, case.body1.inertia, A) - T1,
        Fs - mW2 * np.array([R[0], R[1], 0.0]),
        _dynamic_torque(case.Omega, case.body2.inertia, B) - T2,
    ])


def dynamic_torque_partial(Omega, I, A, P):
    """∂T_d/∂φ_m = Ω² ε_ijk I_kl (P_j3m A_l3 + A_j3 P_l3m) (eqs 41, 43); shape (3, 3)."""
    eps = _LEVI_CIVITA
    return Omega**2 * (np.einsum("ijk,kl,jm,l->im", eps, I, P[:, 2, :], A[:, 2])
                       + np.einsum("ijk,kl,j,lm->im", eps, I, A[:, 2], P[:, 2, :]))


_LEVI_CIVITA = np.zeros((3, 3, 3))
for _i, _j, _k in ((0, 1, 2), (1, 2, 0), (2, 0, 1)):
    _LEVI_CIVITA[_i, _j, _k], _LEVI_CIVITA[_i, _k, _j] = 1.0, -1.0


def grad_c(case, p, active=None):
    """Cable contribution ∇c to the Jacobian of f (eq 31), shape (9, 9); ``active`` as in
    :func:`residual`."""
    phi, R, theta = p[0:3], p[3:6], p[6:9]
    A, B = euler123(phi), euler123(theta)
    P, Q = euler123_partials(phi), euler123_partials(theta)
    l = cables.vectors(cables.stack(case.a, case.b), np.vstack([A, B]), R)
    L = np.sqrt(np.sum(l * l, axis=1))
    k = case.k if active is None else np.where(active, case.k, 0.0)
    d = cables.force_partials(case.a, case.b, k, case.l0, A, B, P, Q, l, L)
    return np.block([
        [-d["T1_phi"], -d["T1_R"], -d["T1_theta"]],
        [d["F_phi"], d["F_R"], d["F_theta"]],
        [-d["T2_phi"], -d["T2_R"], -d["T2_theta"]],
    ])


def grad_d(case, p):
    """Dynamic contribution ∇d to the Jacobian of f (eq 32), shape (9, 9)."""
    phi, theta = p[0:3], p[6:9]
    G = np.zeros((9, 9))
    G[0:3, 0:3] = dynamic_torque_partial(case.Omega, case.body1.inertia, euler123(phi), euler123_partials(phi))
    G[3, 3] = G[4, 4] = -case.m * case.Omega**2
    G[6:9, 6:9] = dynamic_torque_partial(case.Omega, case.body2.inertia, euler123(theta),
                                         euler123_partials(theta))
    return G


def jacobian(case, p, active=None):
    """∇ = ∇c + ∇d (eq 30), shape (9, 9)."""
    return grad_c(case, p, active) + grad_d(case, p)


@dataclass(frozen=True)
class Equilibrium:
    """A steady-spin equilibrium.

    ``p`` = (φ, R, θ) (eq 28); ``A``, ``B`` the attitude matrices; ``tensions`` (N,) [N];
    ``slack`` the indices of slack cables (tension-only cables shorter than l0);
    ``history`` the residual norm at each Newton iteration.
    """

    p: np.ndarray
    A: np.ndarray
    B: np.ndarray
    tensions: np.ndarray
    lengths: np.ndarray
    slack: tuple
    iterations: int
    residual_norm: float
    history: tuple

    @property
    def phi(self):
        return self.p[0:3]

    @property
    def R(self):
        return self.p[3:6]

    @property
    def theta(self):
        return self.p[6:9]

    @property
    def separation(self):
        return float(np.linalg.norm(self.p[3:6]))


def start_point(case):
    """The unstretched coordinates: φ = θ = 0, R = (x0, 0, 0) with cables at l0 (see unstretched_x)."""
    p = np.zeros(9)
    p[3] = unstretched_x(case.a, case.b, case.l0)
    return p


def solve(case, p0=None, tol=1e-12, max_iter=30):
    """Solve f(p) = 0 (eq 27) by Newton-Raphson (eq 29) with the analytic Jacobian.

    The gauge is fixed by holding y = 0: each step solves the 9 equations for the other 8
    unknowns in the least-squares sense (they are consistent at a solution, since one equation
    is the dependent z-moment balance), which keeps quadratic convergence. Rows and columns are
    scaled so that torques and forces, angles and lengths weigh alike.

    From the unstretched coordinates (the paper's start) the cables carry no tension, so
    rotations that only tension resists are free and ∇ is near-singular there. Two guards,
    neither of which changes the converged answer: the separation alone is first stretched to
    balance the centripetal force (φ = θ = 0), and each Newton step is halved while it does not
    reduce the residual (near the solution full steps are taken).

    With ``case.tension_only``, cables found compressed are set slack and the solve repeated
    until the set of taut cables is consistent; the slack ones are reported in
    ``Equilibrium.slack``.

    Converged when the scaled residual ``|f| / (m Ω² |R|) <= tol``; else ConvergenceError.
    """
    history = []
    _check_centrifugal_limit(case)
    if p0 is None:
        p = start_point(case)
        p[3] = _stretch_x(case, p, history)
    else:
        p = np.array(p0, dtype=float)
    active = np.ones(case.N, bool)
    for _ in range(case.N + 2):
        p, history = _newton(case, p, active, tol, max_iter, history)
        if not case.tension_only:
            break
        l = cables.vectors(cables.stack(case.a, case.b), np.vstack([euler123(p[0:3]), euler123(p[6:9])]), p[3:6])
        taut = np.sqrt(np.sum(l * l, axis=1)) >= case.l0
        if np.array_equal(taut, active):
            break
        if not taut.any():
            raise ConvergenceError(f"{case.name}: every cable is slack at the equilibrium estimate", history, p)
        active = taut
    else:
        raise ConvergenceError(f"{case.name}: the set of slack cables does not settle", history, p)
    return _result(case, p, active, history)


def _check_centrifugal_limit(case):
    """No steady spin exists once m Ω² reaches the cables' axial stiffness: the stretch needed
    to hold the centripetal force grows without bound. Raise a plain ConvergenceError then."""
    p = start_point(case)
    l = cables.vectors(cables.stack(case.a, case.b), np.vstack([np.eye(3), np.eye(3)]), p[3:6])
    u = l[:, 0] / np.linalg.norm(l, axis=1)
    k_axial = float(np.sum(case.k * u**2))          # dF_x/dx at the unstretched start (eq 54)
    mW2 = case.m * case.Omega**2
    if mW2 >= k_axial:
        raise ConvergenceError(
            f"{case.name}: no equilibrium: m Omega^2 = {mW2:.6g} N/m reaches the cables' axial stiffness "
            f"{k_axial:.6g} N/m (centrifugal limit |Omega| < {np.sqrt(k_axial / case.m):.6g} rad/s, "
            f"spin_rate is {abs(case.Omega):.6g} rad/s)", [], p)


def _stretch_x(case, p, history, iterations=50):
    """x at which the cables' resultant balances m Ω² x with the bodies untilted (scalar Newton
    on f_x); appends the full scaled residual of each iterate to ``history``."""
    p = p.copy()
    scale = _row_scale(case, p[3])
    for _ in range(iterations):
        f = residual(case, p)
        history.append((len(history), float(np.linalg.norm(f * scale))))
        dfdx = jacobian(case, p)[3, 3]
        dx = -f[3] / dfdx if dfdx != 0 else 0.0
        if not np.isfinite(dx) or abs(dx) <= 1e-15 * abs(p[3]):
            break
        p[3] += dx
    history.pop()              # the last iterate is where the full Newton iteration starts
    return p[3] if np.isfinite(p[3]) and p[3] > 0 else start_point(case)[3]


def _row_scale(case, x):
    """Row scaling of f: torques by 1/(m Ω² x²), forces by 1/(m Ω² x)."""
    Lref = max(abs(x), 1e-30)
    Fref = case.m * case.Omega**2 * Lref
    return np.r_[np.full(3, 1.0 / Lref), np.ones(3), np.full(3, 1.0 / Lref)] / Fref


def _newton(case, p, active, tol, max_iter, history):
    p = p.copy()
    p[Y_INDEX] = 0.0
    Lref = max(abs(p[3]), 1e-30)
    row_scale = _row_scale(case, Lref)
    col_scale = np.r_[np.ones(3), np.full(3, Lref), np.ones(3)]
    free = [i for i in range(9) if i != Y_INDEX]
    f = residual(case, p, active) * row_scale
    norm = float(np.linalg.norm(f))
    for _ in range(max_iter + 1):
        history.append((len(history), norm))
        if not np.isfinite(norm):
            break
        if norm <= tol:
            return p, history
        J = (jacobian(case, p, active) * row_scale[:, None] * col_scale[None, :])[:, free]
        step = np.zeros(9)
        step[free] = np.linalg.lstsq(J, -f, rcond=None)[0] * col_scale[free]
        for _ in range(12):                       # halve until the residual drops
            trial = p + step
            f_trial = residual(case, trial, active) * row_scale
            n_trial = float(np.linalg.norm(f_trial))
            if n_trial < norm:
                break
            step *= 0.5
        p, f, norm = trial, f_trial, n_trial
    raise ConvergenceError(f"{case.name}: equilibrium did not converge in {max_iter} Newton iterations",
                           history, p)


def _result(case, p, active, history):
    A, B = euler123(p[0:3]), euler123(p[6:9])
    l = cables.vectors(cables.stack(case.a, case.b), np.vstack([A, B]), p[3:6])
    L = np.sqrt(np.sum(l * l, axis=1))
    t = np.where(active, case.k * (L - case.l0), 0.0)
    norm = history[-1][1]
    for arr in (p, A, B, t, L):
        arr.setflags(write=False)
    return Equilibrium(p=p, A=A, B=B, tensions=t, lengths=L, slack=tuple(int(i) for i in np.flatnonzero(~active)),
                       iterations=len(history) - 1, residual_norm=norm, history=tuple(history))
