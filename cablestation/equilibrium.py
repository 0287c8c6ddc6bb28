"""Steady spin: the residual f(p) of eq 26, its Jacobian ∇ = ∇c + ∇d (eqs 30-67), and a solver
that finds the equilibrium on the design branch for any design that has one.

p = (φ1, φ2, φ3, x, y, z, θ1, θ2, θ3): the Euler angles of each body (1-2-3 sequence) and R
in the spin frame (eq 28).

The solver (:func:`solve`) is Newton-Raphson (eq 29) with the analytic ∇, made global:

- a scale- and floor-aware convergence test (:func:`tolerances`): each force or torque is
  compared with the forces present (m Ω² |R|, the tensions, Ω² I) plus the floating-point floor
  of the cable forces, eps Σ k_i (|R| + |a_i| + |b_i|), below which no arithmetic can go;
- rows of ∇ scaled by those references, columns by the lengths, steps bounded (at most
  ``MAX_ANGLE_STEP`` rad of angle and a quarter of |R| per step) and cut back until the
  scaled residual falls (Armijo line search);
- continuation where Newton alone stalls or lands far from the design orientation: a
  homotopy from the design's symmetric relative (diagonal inertia, parallel equal cables on
  body 1's pattern, where the answer is exact) to the design itself.

The answer is the design branch, the equilibrium continuously connected with the design
orientation; where Newton from the design orientation reached another one (flipped bodies,
compressed cables), :attr:`Equilibrium.notes` says so.
"""

import dataclasses
from dataclasses import dataclass
from types import SimpleNamespace

import numpy as np

from . import cables
from . import chains as lumped
from .case import Q_PHI, Q_R, Q_THETA, unstretched_x
from .defaults import EQ_MAX_ITER, EQ_TOL
from .errors import ConvergenceError, InputError, NoEquilibriumError
from .rotations import S_matrix, euler123, euler123_partials

Y_INDEX = 4
"""Index of y in p. A rigid turn of the whole system about z changes (φ3, y, θ3) together
with no physical effect; we remove it by holding y = 0, so R_e lies in the x-z plane."""
FREE = np.array([i for i in range(9) if i != Y_INDEX])
ANGLES = np.r_[0:3, 6:9]

DEFAULT_TOL = EQ_TOL
"""Default relative tolerance of the force and torque balances (see :func:`tolerances`)."""
DEFAULT_MAX_ITER = EQ_MAX_ITER
"""Default cap on Newton iterations per Newton run (each continuation step has its own)."""
FLOOR_FACTOR = 16.0
"""Rounding errors of the cable forces allowed for, in units of eps k_i (|R| + |a_i| + |b_i|):
a cable vector has a few roundings per component, and N of them add up."""
MAX_ANGLE_STEP = 0.3
"""Largest change of any Euler angle in one Newton step [rad]."""
DESIGN_ANGLE = 0.5
"""A solution reached by Newton from the design orientation with every angle below this [rad]
and no compressed cable is taken as the design branch; otherwise continuation decides."""


def _dynamic_torque(Omega, I, A):
    """T_d = Ω_b × I Ω_b with Ω_b = A (0, 0, Ω) (eqs 18, 33, 37)."""
    W = Omega * A[:, 2]
    return _cross(W, I @ W)


def _cross(u, v):
    """u × v along the last axis (np.cross costs more than the arithmetic for 3-vectors)."""
    return np.stack([u[..., 1] * v[..., 2] - u[..., 2] * v[..., 1], u[..., 2] * v[..., 0] - u[..., 0] * v[..., 2],
                     u[..., 0] * v[..., 1] - u[..., 1] * v[..., 0]], axis=-1)


def _state(case, p, active):
    """A, B, cable vectors l (N, 3), lengths L (N,) and tensions t (N,) at p (eqs 13, 15)."""
    A, B = euler123(p[0:3]), euler123(p[6:9])
    l, L = cables.geometry(case.a, case.b, A, B, p[3:6])
    AE = case.AE if active is None else np.where(active, case.AE, 0.0)
    return A, B, l, L, cables.tensions(AE, case.l0, L, tension_only=False)


def residual(case, p, active=None):
    """f(p) of eq 26, shape (9,); works for complex p (complex-step derivatives).

    Cables are the two-sided springs of eq 13; ``active`` (N,) bool, default all, leaves out
    the cables found slack (see :func:`solve`).
    """
    R = p[3:6]
    A, B, l, L, t = _state(case, p, active)
    F = l * (t / L)[:, None]
    Fs, T1, T2 = (np.array(v) for v in cables.resultants(cables.stack(case.a, case.b), np.vstack([A, B]), F))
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
    l, L = cables.geometry(case.a, case.b, A, B, R)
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


def tolerances(case, p, active=None):
    """Reference size ``ref`` and rounding floor ``floor`` of each component of f at p, (9,) each.

    Forces [N]: ref = m Ω² |R| + Σ |t_i|, floor = FLOOR_FACTOR eps Σ k_i (|R| + |a_i| + |b_i|)
    (the rounding of k_i (L_i - l0_i), which for stiff cables exceeds tol times the forces).
    Torques [N m] of body 1: ref = Ω² |I1| (Frobenius norm) + Σ |t_i| |a_i|, floor the force floor with lever
    arms |a_i|; body 2 likewise with b. f is converged when |f_j| <= tol ref_j + floor_j.
    """
    _, _, _, L, t = _state(case, p, active)
    na, nb = np.linalg.norm(case.a, axis=1), np.linalg.norm(case.b, axis=1)
    Rn = float(np.linalg.norm(p[3:6]))
    at = np.abs(t)
    rounding = FLOOR_FACTOR * np.finfo(float).eps * case.k * (Rn + na + nb + L)
    W2 = case.Omega**2
    ref = np.r_[np.full(3, W2 * _size(case.body1.inertia) + at @ na),
                np.full(3, case.m * W2 * Rn + at.sum()),
                np.full(3, W2 * _size(case.body2.inertia) + at @ nb)]
    floor = np.r_[np.full(3, rounding @ na), np.full(3, rounding.sum()), np.full(3, rounding @ nb)]
    return ref, floor


def _size(I):
    return float(np.sqrt(np.sum(I * I)))


@dataclass(frozen=True)
class EquilibriumPoint:
    """Where a steady spin is (eq 27), whoever found it: this solver or an FMU's parameters.

    Attributes
    ----------
    p : ndarray, shape (9,)
        (φ, R, θ) (eq 28) [rad, m, rad]; y = 0 fixes the turn about z.
    A, B : ndarray, shape (3, 3)
        Attitude matrices of the bodies (eqs 9-10).
    tensions : ndarray, shape (N,)
        Cable tensions [N].
    """

    p: np.ndarray
    A: np.ndarray
    B: np.ndarray
    tensions: np.ndarray

    @property
    def phi(self):
        return self.p[Q_PHI]

    @property
    def R(self):
        return self.p[Q_R]

    @property
    def theta(self):
        return self.p[Q_THETA]

    @property
    def separation(self):
        return float(np.linalg.norm(self.p[Q_R]))


@dataclass(frozen=True)
class Equilibrium(EquilibriumPoint):
    """A steady-spin equilibrium (eq 27) as :func:`solve` found it.

    Attributes
    ----------
    p, A, B, tensions
        As in :class:`EquilibriumPoint`.
    lengths : ndarray, shape (N,)
        Cable lengths [m].
    active : ndarray of bool, shape (N,)
        The cables that carry load (a tension-only cable shorter than l0 is slack, not active).
    iterations : int
        Newton iterations of the 9x9 system, over all stages.
    stretch_iterations : int
        Steps of the scalar axial pre-stretch (x alone, bodies untilted).
    continuation_steps : int
        Accepted steps of the homotopy from the symmetric relative (0 if not needed).
    residual_norm : float
        max_j |f_j| / ref_j, the balances relative to the forces present (see :func:`tolerances`).
    tol : float
        The tolerance the solve met.
    history : tuple of (str, float)
        (stage and iteration, residual_norm) of every iterate, for diagnostics.
    notes : tuple of str
        What the caller should know: another equilibrium reached first, compressed two-sided
        cables, bodies turned past 90°.
    nodes : ndarray, shape (n, 3), or None
        With heavy cables (docs/cables.md): the interior nodes' positions, spin frame about the
        system's centre of mass [m]; ``tensions`` are then at body 1's ends, ``tensions_b`` at
        body 2's, ``segment_tensions`` (S,) every segment's, ``lengths`` along each chain.
    """

    lengths: np.ndarray
    active: np.ndarray
    iterations: int
    stretch_iterations: int
    continuation_steps: int
    residual_norm: float
    tol: float
    history: tuple
    notes: tuple = ()
    nodes: np.ndarray = None
    segment_tensions: np.ndarray = None
    tensions_b: np.ndarray = None

    @property
    def slack(self):
        """Indices of the slack cables (tension-only cables shorter than l0)."""
        return tuple(int(i) for i in np.flatnonzero(~self.active))


def start_point(case):
    """The unstretched coordinates: φ = θ = 0, R = (x0, 0, 0) with cables at l0 (see unstretched_x)."""
    p = np.zeros(9)
    p[3] = unstretched_x(case.a, case.b, case.l0)
    return p


def centrifugal_limit(case):
    """The spin rate beyond which no equilibrium with the cables in tension exists [rad/s].

    Each tension t_i = k_i (L_i - l0_i) grows at most as fast as k_i |R|, while the centripetal
    force the cables must supply is m Ω² |R|: once m Ω² >= Σ k_i no stretch can balance it. For
    parallel cables this is exactly where the axial stiffness vanishes; for converging ones the
    cables straighten as they stretch and approach the same bound.
    """
    return float(np.sqrt(np.sum(case.k) / case.m))


def solve(case, p0=None, tol=DEFAULT_TOL, max_iter=DEFAULT_MAX_ITER):
    """Solve f(p) = 0 (eq 27) on the design branch; see the module docstring for the method.

    Parameters
    ----------
    case : Case
    p0 : array_like, shape (9,), optional
        A start, e.g. the equilibrium at a neighbouring spin rate (sweeps). A solution from p0
        is accepted on the same terms as one from the design orientation.
    tol : float
        Relative tolerance of the balances (see :func:`tolerances`), in (0, 1e-3].
    max_iter : int
        Newton iterations allowed in each Newton run (>= 1); a run that crawls (see CRAWL)
        hands over to continuation earlier.

    Returns
    -------
    Equilibrium

    Raises
    ------
    InputError
        A bad ``tol``, ``max_iter`` or ``p0``.
    NoEquilibriumError
        Beyond the centrifugal limit (:func:`centrifugal_limit`).
    ConvergenceError
        The solver gave up; the message says what it tried, ``history`` has every iterate.
    """
    if not (isinstance(tol, (int, float)) and 0 < tol <= 1e-3):
        raise InputError(f"tol: must be a number in (0, 1e-3], got {tol!r}")
    if not (isinstance(max_iter, (int, np.integer)) and max_iter >= 1):
        raise InputError(f"max_iter: must be an integer >= 1, got {max_iter!r}")
    limit = centrifugal_limit(case)
    if abs(case.Omega) >= limit:
        raise NoEquilibriumError(
            f"{case.name}: no equilibrium: spin_rate {abs(case.Omega):.6g} rad/s is at or beyond the "
            f"centrifugal limit {limit:.6g} rad/s = sqrt(sum k_i / m): the centripetal force m Omega^2 |R| "
            "grows faster with the stretch than the cable tensions can", limit=limit, Omega=abs(case.Omega))
    log = _Log()
    stretch = 0
    if p0 is None:
        p = start_point(case)
        p[3], stretch = _stretch_x(case, p, log, tol)
    else:
        p = np.array(p0, dtype=float)
        if p.shape != (9,) or not np.all(np.isfinite(p)):
            raise InputError(f"p0: expected 9 finite numbers, got {np.asarray(p0).tolist()!r}")
    if case.heavy:
        return _solve_heavy(case, solve(_massless(case), p0, tol, max_iter), tol, max_iter)
    direct = _solve_active(case, p, np.ones(case.N, bool), tol, max_iter, log, "newton")
    notes = []
    if direct is not None and _on_design_branch(case, *direct):
        return _result(case, *direct, tol, log, stretch, 0, notes)
    found = _continuation(case, tol, max_iter, log)
    if found is None:
        if direct is not None:
            notes.append("continuation from the symmetric relative failed, so this equilibrium (reached by Newton "
                         "from the design orientation) may not be the design branch")
            return _result(case, *direct, tol, log, stretch, 0, notes)
        raise ConvergenceError(
            f"{case.name}: equilibrium not found: globalised Newton from the "
            f"{'design orientation' if p0 is None else 'given start'} and continuation from the symmetric "
            f"relative of the design (and along the spin rate) stalled (best scaled residual "
            f"{log.best_at(case):.2g} at the design's spin rate, continuation stopped at spin rate "
            f"{log.stopped_at:.6g} rad/s, tol {tol:g}); try a larger max_iter, a looser tol or a start p0 near "
            f"the answer{_why_stalled(case, log)}", log.entries, log.best_p)
    (p, active), steps = found
    if direct is not None and not _same(direct[0], p):
        notes.append("Newton from the design orientation reached another equilibrium "
                     f"({_describe(case, *direct)}); returned the design branch, found by continuation")
    return _result(case, p, active, tol, log, stretch, steps, notes)


class _Log:
    """Every iterate's (label, scaled residual), and the best iterate seen."""

    def __init__(self):
        self.entries, self.best, self.best_p = [], np.inf, None
        self.stopped_at = None           # the spin rate [rad/s] where continuation stopped, if it did

    def best_at(self, case):
        """The best scaled residual of Newton's iterates on the design itself: the direct Newton
        runs, the homotopy's last step if it runs at the design's spin rate, the last step along
        the spin rate (not the pre-stretch, whose norm is f_x alone)."""
        own = ["newton ", f"spin {case.Omega:.4g}: newton "]
        if case.m * case.Omega**2 / float(np.sum(case.k)) >= CONTINUATION_STRAIN:
            own.append("continuation 1: newton ")
        return min((r for label, r in self.entries if label.startswith(tuple(own))), default=np.inf)

    def add(self, label, norm, p):
        self.entries.append((label, float(norm)))
        if norm < self.best:
            self.best, self.best_p = float(norm), p.copy()

    @property
    def newton(self):
        return sum(1 for label, _ in self.entries if "newton" in label and not label.endswith(" 0"))


PRESTRESSED = 100.0
"""How many times the strain m Ω² / Σk the relative spread of two-sided cables' l0 must exceed
for their prestress, not the spin, to set the equilibrium (the message of a failed solve)."""


def _why_stalled(case, log):
    """Why continuation may not reach the design branch, for the message of a failed solve: two-sided
    cables at a strain far below the misfit of their lengths hold each other in compression and
    tension, so the spin barely matters and the branch carried down from faster spin need not
    lead to the equilibrium that this prestress sets. Empty where that is not the case (a misfit
    not PRESTRESSED times the strain, or a continuation that did not stop above the design's spin)."""
    strain = case.m * case.Omega**2 / float(np.sum(case.k))
    spread = float(np.ptp(case.l0) / np.mean(case.l0))
    if (case.tension_only or log.stopped_at is None or abs(log.stopped_at) <= abs(case.Omega)
            or spread <= PRESTRESSED * strain):
        return ""
    return (f". The cables are two-sided and their unstretched lengths differ by {100 * spread:.2g} %, far more "
            f"than the strain m Omega^2 / sum k = {strain:.2g} the spin puts on them: they push and pull against "
            "each other, so at this spin rate their prestress, not the spin, sets the equilibrium, and the branch "
            "followed down from a faster spin (where the spin dominates) ends at a fold before reaching it; if the "
            "cables cannot push, declare them tension_only")


def _stretch_x(case, p, log, tol, iterations=50):
    """x at which the cables' resultant balances m Ω² x with the bodies untilted (scalar Newton
    on f_x, ∂f_x/∂x from eq 54); returns (x, iterations)."""
    p = p.copy()
    x0 = p[3]
    A = np.eye(3)
    mW2 = case.m * case.Omega**2
    for n in range(1, iterations + 1):
        f = residual(case, p)
        ref, floor = tolerances(case, p)
        log.add(f"stretch {n - 1}", abs(f[3]) / ref[3], p)
        if abs(f[3]) <= tol * ref[3] + floor[3]:
            return p[3], n - 1
        l, L = cables.geometry(case.a, case.b, A, A, p[3:6])
        dfdx = float(np.sum(case.k * ((1 - case.l0 / L) + case.l0 * l[:, 0] ** 2 / L**3))) - mW2
        dx = -f[3] / dfdx if dfdx != 0 else np.nan
        if not np.isfinite(dx):
            return x0, n
        p[3] = max(p[3] + dx, 0.5 * p[3])       # never through the origin
    return p[3], iterations


def _newton(case, p, active, tol, max_iter, log, label):
    """Globalised Newton; (p, True) when f(p) passes the test of :func:`tolerances`, else (p, False).

    Newton runs on the mixed form: the tensions t of the active cables are unknowns beside p,
    with the balances f(p, t) = 0 (forces t_i l_i / L_i) and the cable laws L_i(p) - l0_i -
    t_i / k_i = 0. For stiff cables (small strain m Ω² / Σk) this matters: eliminating t, as
    f(p) does, makes a tilt δ stretch a cable by ~ δ² and multiplies that by k, so Newton's
    basin shrinks with the strain; in the mixed form the cable law is a length equation with
    no large factor. Rows are scaled by the tolerance (1 means converged: forces and torques
    by tol ref + floor, lengths by tol L), columns by |R| and the force scale; each step is
    bounded (MAX_ANGLE_STEP, a quarter of |R|) and cut back until the scaled residual falls.
    """
    p = p.copy()
    p[Y_INDEX] = 0.0
    idx = np.flatnonzero(active)
    t = _state(case, p, active)[4][idx]
    for it in range(max_iter + 1):
        f = residual(case, p, active)
        ref, floor = tolerances(case, p, active)
        log.add(f"{label} {it}", np.max(np.abs(f) / ref), p)
        if not np.all(np.isfinite(f)):
            return p, False
        if np.all(np.abs(f) <= tol * ref + floor):
            return p, True
        if it == max_iter or _crawling(log, it):
            return p, False
        Lc = max(float(np.linalg.norm(p[3:6])), 1e-300)
        L = _state(case, p, active)[3][idx]
        row = np.r_[1.0 / (tol * ref + floor), 1.0 / (tol * L + FLOOR_FACTOR * np.finfo(float).eps * (Lc + L))]
        col = np.r_[np.ones(3), np.full(3, Lc), np.ones(3), np.full(len(idx), ref[3])]
        g, J = _mixed(case, p, t, active, idx, jacobian=True)
        keep = np.r_[FREE, 9 + np.arange(len(idx))]
        Js = (J * row[:, None] * col[None, :])[:, keep]
        gs = g * row
        step = np.zeros(9 + len(idx))
        step[keep] = -np.linalg.lstsq(Js, gs, rcond=None)[0] * col[keep]
        big = max(np.abs(step[ANGLES]).max() / MAX_ANGLE_STEP, np.linalg.norm(step[3:6]) / (0.25 * Lc), 1.0)
        step /= big
        merit, alpha = gs @ gs, 1.0
        for _ in range(30):                       # Armijo backtracking on the scaled |g|²
            pt, tt = p + alpha * step[:9], t + alpha * step[9:]
            gt = _mixed(case, pt, tt, active, idx)[0] * row
            if np.isfinite(gt @ gt) and gt @ gt <= (1 - 1e-4 * alpha) * merit:
                break
            alpha *= 0.5
        else:
            return p, False                       # no descent: Newton has stalled here
        p, t = pt, tt
    return p, False


CRAWL = (12, 6, 0.5)
"""Newton is given up as crawling when, after 12 iterations, the last 6 have not halved the
residual: continuation is then cheaper (the caller's max_iter still caps every run)."""


def _crawling(log, it):
    first, span, factor = CRAWL
    if it < first:
        return False
    recent = [r for _, r in log.entries[-span - 1:]]
    return recent[-1] > factor * recent[0]


def _mixed(case, p, t, active, idx, jacobian=False):
    """Residual (f(p, t), L - l0 - t / k) of the mixed form, shape (9 + n,), and its Jacobian
    (9 + n, 9 + n) with respect to (p, t) if asked; t holds the n active cables' tensions."""
    A, B = euler123(p[0:3]), euler123(p[6:9])
    l, L = cables.geometry(case.a, case.b, A, B, p[3:6])
    tall = np.zeros(case.N, dtype=np.result_type(t, float))
    tall[idx] = t
    F = l * (tall / L)[:, None]
    Fs, T1, T2 = (np.array(v) for v in cables.resultants(cables.stack(case.a, case.b), np.vstack([A, B]), F))
    R = p[3:6]
    g = np.concatenate([
        _dynamic_torque(case.Omega, case.body1.inertia, A) - T1,
        Fs - case.m * case.Omega**2 * np.array([R[0], R[1], 0.0]),
        _dynamic_torque(case.Omega, case.body2.inertia, B) - T2,
        L[idx] - case.l0[idx] - t / case.k[idx],
    ])
    if not jacobian:
        return g, None
    P, Q = euler123_partials(p[0:3]), euler123_partials(p[6:9])
    d = cables.force_partials(case.a, case.b, case.k, case.l0, A, B, P, Q, l, L, t=tall)
    n = len(idx)
    J = np.zeros((9 + n, 9 + n))
    J[:9, :9] = np.block([[-d["T1_phi"], -d["T1_R"], -d["T1_theta"]],
                          [d["F_phi"], d["F_R"], d["F_theta"]],
                          [-d["T2_phi"], -d["T2_R"], -d["T2_theta"]]]) + grad_d(case, p)
    u = (l / L[:, None])[idx]
    J[0:3, 9:] = -_cross(case.a[idx], u @ A.T).T        # a unit tension's torque on body 1 (eq 11)
    J[3:6, 9:] = u.T
    J[6:9, 9:] = _cross(case.b[idx], u @ B.T).T         # and on body 2 (eq 12)
    J[9:, :9] = cables.length_partials(case.a, case.b, P, Q, l, L)[idx]
    J[9:, 9:] = -np.diag(1.0 / case.k[idx])
    return g, J


def _solve_active(case, p, active, tol, max_iter, log, label):
    """Newton, then for tension-only cables the slack set made consistent (a cable is active
    exactly when L >= l0); (p, active) or None."""
    for _ in range(case.N + 2):
        p, ok = _newton(case, p, active, tol, max_iter, log, label)
        if not ok:
            return None
        if not case.tension_only:
            return p, active
        taut = _state(case, p, None)[3] >= case.l0
        if np.array_equal(taut, active):
            return p, active
        if not taut.any():
            return None
        active = taut
    return None


def _on_design_branch(case, p, active):
    """Near the design orientation with no compressed cable: Newton's answer stands."""
    t = _state(case, p, active)[4]
    return np.abs(p[ANGLES]).max() <= DESIGN_ANGLE and not np.any(t[active] < 0)


def _same(p, q):
    return np.abs(p[ANGLES] - q[ANGLES]).max() < 1e-6 and abs(p[3] - q[3]) < 1e-6 * abs(q[3]) + 1e-9


def _describe(case, p, active):
    t = _state(case, p, active)[4]
    text = f"largest angle {np.abs(p[ANGLES]).max():.3g} rad, |R| = {np.linalg.norm(p[3:6]):.6g} m"
    compressed = np.flatnonzero(active & (t < 0))
    if compressed.size:
        text += f", cables {[int(i) + 1 for i in compressed]} compressed"
    return text


def symmetric_relative(case):
    """The design's symmetric relative: each inertia's diagonal, N parallel cables on body 1's
    pattern (centred, so the tensions' torques cancel), the mean AE and l0. Its equilibrium is
    exact: φ = θ = 0 and R = (x, 0, 0) with N k (x + d - l0) = m Ω² x, d = b_x - a_x."""
    a = np.column_stack([np.full(case.N, case.a[:, 0].mean()), case.a[:, 1:] - case.a[:, 1:].mean(axis=0)])
    b = a.copy()
    b[:, 0] = case.b[:, 0].mean()
    AE, l0 = np.full(case.N, case.AE.mean()), np.full(case.N, case.l0.mean())
    I1, I2 = np.diag(np.diag(case.body1.inertia)), np.diag(np.diag(case.body2.inertia))
    design = _design(case, I1, I2, a, b, AE, l0)
    Nk, mW2, d = float(np.sum(design.k)), case.m * case.Omega**2, b[0, 0] - a[0, 0]
    p = np.zeros(9)
    p[3] = Nk * (l0[0] - d) / (Nk - mW2)
    return design, p


def _design(case, I1, I2, a, b, AE, l0, Omega=None):
    return SimpleNamespace(name=case.name, N=case.N, m=case.m, Omega=case.Omega if Omega is None else Omega,
                           tension_only=case.tension_only,
                           body1=SimpleNamespace(inertia=I1), body2=SimpleNamespace(inertia=I2),
                           a=a, b=b, AE=AE, l0=l0, k=AE / l0)


CONTINUATION_STRAIN = 0.03
"""m Ω² / Σk at which the homotopy runs for slower designs, before continuing along Ω."""


def _continuation(case, tol, max_iter, log):
    """The design branch by continuation; ((p, active), steps) or None.

    At slow spin the cables' strain m Ω² / Σk is tiny and Newton's basin shrinks with it (a
    tilt of δ stretches a cable by ~ δ², which a stiffness k/t = 1/strain times larger than the
    tilt's own stiffness amplifies), while the equilibrium angles tend to a limit independent
    of Ω. So the homotopy runs at strain CONTINUATION_STRAIN and the solution is then carried
    along Ω down to the design's rate in geometric steps.
    """
    strain = case.m * case.Omega**2 / float(np.sum(case.k))
    if strain >= CONTINUATION_STRAIN:
        found = _homotopy(case, tol, max_iter, log)
        if found is None:
            log.stopped_at = case.Omega
        return found
    Omega_hi = np.sign(case.Omega) * np.sqrt(CONTINUATION_STRAIN * float(np.sum(case.k)) / case.m)
    fast = _homotopy(_with_spin(case, Omega_hi), tol, max_iter, log)
    if fast is None:
        log.stopped_at = Omega_hi
        return None
    (p, active), steps = fast
    along = _along_spin(case, p, active, Omega_hi, tol, max_iter, log)
    if along is None:
        return None
    (p, active), more = along
    return (p, active), steps + more


def _with_spin(case, Omega):
    return _design(case, case.body1.inertia, case.body2.inertia, case.a, case.b, case.AE, case.l0, Omega)


def _along_spin(case, p, active, Omega_from, tol, max_iter, log, min_ratio=1.01):
    """Continuation in log Ω² from Omega_from to case.Omega; ((p, active), steps) or None."""
    u, u_end = np.log(Omega_from**2), np.log(case.Omega**2)
    du, steps = (u_end - u) / 4, 0
    while u > u_end:
        if abs(du) < np.log(min_ratio):
            log.stopped_at = np.sign(case.Omega) * np.exp(u / 2)
            return None
        new = max(u_end, u + du)
        Om = np.sign(case.Omega) * np.exp(new / 2)
        got = _solve_active(_with_spin(case, Om), p, active.copy(), tol, min(max_iter, 12), log,
                            f"spin {Om:.4g}: newton")
        if got is None or np.abs(got[0][ANGLES] - p[ANGLES]).max() > 2 * MAX_ANGLE_STEP:
            du *= 0.5
            continue
        (p, active), u, steps = got, new, steps + 1
        du *= 1.5
    return (p, active), steps


def _homotopy(case, tol, max_iter, log, min_step=1e-4):
    """Continuation in λ from the symmetric relative (λ = 0) to the design (λ = 1): every
    property blended linearly, each step predicted from the last two and corrected by Newton,
    the step halved where the corrector fails or jumps. ((p, active), steps) or None."""
    sym, p = symmetric_relative(case)
    if not p[3] > 0:
        return None

    def at(lam):
        def mix(u, v):
            return (1 - lam) * u + lam * v

        return _design(case, mix(sym.body1.inertia, case.body1.inertia), mix(sym.body2.inertia, case.body2.inertia),
                       mix(sym.a, case.a), mix(sym.b, case.b), mix(sym.AE, case.AE), mix(sym.l0, case.l0),
                       case.Omega)

    lam, dlam, steps = 0.0, 0.25, 0
    active = np.ones(case.N, bool)
    prev = None
    cap = min(max_iter, 12)
    while lam < 1.0:
        if dlam < min_step:
            return None
        new = min(1.0, lam + dlam)
        guess = p if prev is None else p + (p - prev[0]) * (new - lam) / (lam - prev[1])
        log_len = len(log.entries)
        got = _solve_active(at(new), guess, active.copy(), tol, cap, log, f"continuation {new:.4g}: newton")
        jump = got is not None and np.abs(got[0][ANGLES] - guess[ANGLES]).max() > 2 * MAX_ANGLE_STEP
        if got is None or jump:
            dlam *= 0.5
            continue
        prev = (p, lam)
        p, active = got
        lam, steps = new, steps + 1
        if len(log.entries) - log_len <= 4:
            dlam *= 2.0
    return (p, active), steps


def _result(case, p, active, tol, log, stretch, steps, notes):
    A, B, _, L, t = _state(case, p, active)
    ref, _ = tolerances(case, p, active)
    norm = float(np.max(np.abs(residual(case, p, active)) / ref))
    t = np.where(active, t, 0.0)
    compressed = np.flatnonzero(active & (t < 0))
    if compressed.size:
        notes.append(f"two-sided cables {[int(i) + 1 for i in compressed]} are in compression at equilibrium")
    turned = [name for name, ang in (("body 1", p[0:3]), ("body 2", p[6:9])) if np.abs(ang).max() > np.pi / 2]
    if turned:
        notes.append(f"{' and '.join(turned)} turned by more than 90 degrees from the design orientation")
    active = active.copy()
    for arr in (p, A, B, t, L, active):
        arr.setflags(write=False)
    return Equilibrium(p=p, A=A, B=B, tensions=t, lengths=L, active=active, iterations=log.newton,
                       stretch_iterations=stretch, continuation_steps=steps, residual_norm=norm, tol=tol,
                       history=tuple(log.entries), notes=tuple(notes))


# ---------------------------------------------------------------- heavy cables (docs/cables.md)
def _massless(case):
    """The case with its bodies as lumped (end halves in) and massless cables: the start of
    :func:`_solve_heavy`."""
    return dataclasses.replace(case, cable_mass=np.zeros(case.N))


def heavy_residual(case, ch, z, t=None):
    """f(z) of the steady spin with heavy cables, z = (p, x_1 .. x_n) (9 + 3n,): eq 26's rows
    for the bodies with the end segments' forces (the R rows μ (F1/m1 - F2/m2) - μ Ω² (x, y, 0),
    which are eq 26's when F2 = -F1), then per node -f_j - μ_j Ω² (x_j, y_j, 0). Two-sided
    segments, or the segment tensions ``t`` (S,) given (the mixed form of :func:`_heavy_newton`);
    complex-safe (complex-step derivatives)."""
    p, X = z[:9], z[9:].reshape(ch.n, 3)
    A, B = euler123(p[0:3]), euler123(p[6:9])
    f, _, _, _ = _heavy_forces(case, ch, A, B, p[3:6], X, t)
    N, W2 = case.N, case.Omega**2
    mu = ch.m1 * ch.m2 / (ch.m1 + ch.m2)
    F1, F2 = f[:N].sum(axis=0), f[N:2 * N].sum(axis=0)
    perp = np.array([1.0, 1.0, 0.0])
    return np.concatenate([
        _dynamic_torque(case.Omega, case.body1.inertia, A) - _cross(case.a, f[:N] @ A.T).sum(axis=0),
        mu * (F1 / ch.m1 - F2 / ch.m2) - mu * W2 * p[3:6] * perp,
        _dynamic_torque(case.Omega, case.body2.inertia, B) - _cross(case.b, f[N:2 * N] @ B.T).sum(axis=0),
        (-f[2 * N:] - W2 * ch.mu[:, None] * X * perp).ravel()])


def heavy_laws(case, ch, z, t):
    """The segments' laws of the mixed form, L_s(z) - l0_s - t_s / k_s (S,) [m] (eq 13)."""
    p, X = z[:9], z[9:].reshape(ch.n, 3)
    _, _, l, _ = _heavy_forces(case, ch, euler123(p[0:3]), euler123(p[6:9]), p[3:6], X)
    l0 = case.l0[ch.cable] / ch.M[ch.cable]
    return np.sqrt(np.sum(l * l, axis=1)) - l0 - t * l0 / case.AE[ch.cable]


def _heavy_forces(case, ch, A, B, R, X, t=None):
    """Forces on the points, the points, the segment vectors and tensions (two-sided, or ``t``
    given) at a configuration (chains.py)."""
    P = lumped.points(ch, case.a, case.b, A, B, R, X)
    l = P[ch.to] - P[ch.frm]
    L = np.sqrt(np.sum(l * l, axis=1))
    if t is None:
        AE, l0 = case.AE[ch.cable], case.l0[ch.cable] / ch.M[ch.cable]
        t = AE / l0 * (L - l0)
    return lumped.point_forces(ch, P, l * (t / L)[:, None]), P, l, t


def heavy_jacobian(case, ch, z, t=None):
    """∂f/∂z of :func:`heavy_residual`, analytic: the segments' part from chains.stiffness_partials
    (in q, its rotation columns turned to Euler angles by S(φ), S(θ), eqs 69, 85-86), the
    bodies' dynamic part ∇d (eq 32) and the nodes' centrifugal -μ_j Ω² (1, 1, 0). With the
    tensions ``t`` given, at fixed tension (∂F/∂l = t (E - u uᵀ) / L)."""
    p, X = z[:9], z[9:].reshape(ch.n, 3)
    A, B = euler123(p[0:3]), euler123(p[6:9])
    fixed = t is not None
    f, P, l, t = _heavy_forces(case, ch, A, B, p[3:6], X, t)
    L = np.linalg.norm(l, axis=1)
    u = l / L[:, None]
    Kseg = ((t / L)[:, None, None] * (np.eye(3) - u[:, :, None] * u[:, None, :]) if fixed
            else lumped.axial_stiffness(case.AE[ch.cable], case.l0[ch.cable] / ch.M[ch.cable], l, L,
                                        np.ones(ch.S, bool)))
    J, _ = lumped.stiffness_partials(ch, case.a, case.b, A, B, P, l * (t / L)[:, None], Kseg)
    J[:, 0:3] = J[:, 0:3] @ S_matrix(p[0:3])
    J[:, 6:9] = J[:, 6:9] @ S_matrix(p[6:9])
    J[:9, :9] += grad_d(case, p)
    W2 = case.Omega**2
    for j in range(ch.n):
        J[9 + 3 * j, 9 + 3 * j] -= ch.mu[j] * W2
        J[10 + 3 * j, 10 + 3 * j] -= ch.mu[j] * W2
    return J


def heavy_mixed_jacobian(case, ch, z, t):
    """∂(f, laws)/∂(z, t) of the mixed form (:func:`heavy_residual` with t, :func:`heavy_laws`),
    analytic: [[∂f/∂z at fixed t, -(W_frm - W_to) u_s], [u_sᵀ (G_to - G_frm), -l0_s / AE]]
    (chains.point_maps; rotation columns in Euler angles as in :func:`heavy_jacobian`)."""
    p, X = z[:9], z[9:].reshape(ch.n, 3)
    A, B = euler123(p[0:3]), euler123(p[6:9])
    _, _, l, _ = _heavy_forces(case, ch, A, B, p[3:6], X)
    u = l / np.linalg.norm(l, axis=1)[:, None]
    G, W = lumped.point_maps(ch, case.a, case.b, A, B)
    Jtz = np.einsum("sa,saj->sj", u, G[ch.to] - G[ch.frm])
    Jtz[:, 0:3] = Jtz[:, 0:3] @ S_matrix(p[0:3])
    Jtz[:, 6:9] = Jtz[:, 6:9] @ S_matrix(p[6:9])
    Jzt = -np.einsum("sia,sa->is", W[ch.frm] - W[ch.to], u)
    return np.block([[heavy_jacobian(case, ch, z, t), Jzt],
                     [Jtz, np.diag(-case.l0[ch.cable] / ch.M[ch.cable] / case.AE[ch.cable])]])


def heavy_start(case, ch, e):
    """z0: the massless equilibrium e with each cable's nodes evenly on its chord; the bodies'
    centres follow from the system's centre at the origin (r1 = -(m2 R + Σ μ x)/(m1 + m2))."""
    N = case.N
    c1 = case.a @ e.A
    chord = e.R + case.b @ e.B - c1
    frac = np.concatenate([np.arange(1, ch.M[i]) / ch.M[i] for i in range(N)])
    rel = c1[ch.node_cable] + frac[:, None] * chord[ch.node_cable]      # x_j - r1
    r1 = -(ch.m2 * e.R + ch.mu @ rel) / (ch.m1 + ch.m2 + ch.mu.sum())
    return np.concatenate([np.asarray(e.p, float), (r1 + rel).ravel()])


def heavy_tolerances(case, ch, z):
    """Reference size and rounding floor of each row of :func:`heavy_residual` (as
    :func:`tolerances`): forces and torques present, and eps k L per segment."""
    p, X = z[:9], z[9:].reshape(ch.n, 3)
    A, B = euler123(p[0:3]), euler123(p[6:9])
    _, P, l, t = _heavy_forces(case, ch, A, B, p[3:6], X)
    L = np.linalg.norm(l, axis=1)
    k = case.AE[ch.cable] / (case.l0[ch.cable] / ch.M[ch.cable])
    rounding = FLOOR_FACTOR * np.finfo(float).eps * k * (L + np.linalg.norm(P[ch.frm], axis=1))
    N, W2 = case.N, case.Omega**2
    at = np.abs(t)
    first = np.flatnonzero(ch.first)
    last = np.r_[first[1:], ch.S] - 1
    na, nb = np.linalg.norm(case.a, axis=1), np.linalg.norm(case.b, axis=1)
    Rn = float(np.linalg.norm(p[3:6]))
    node_t, node_r = np.zeros(ch.n), np.zeros(ch.n)
    inner = ch.to >= 2 * N
    np.add.at(node_t, ch.to[inner] - 2 * N, at[inner])
    np.add.at(node_r, ch.to[inner] - 2 * N, rounding[inner])
    outer = ch.frm >= 2 * N
    np.add.at(node_t, ch.frm[outer] - 2 * N, at[outer])
    np.add.at(node_r, ch.frm[outer] - 2 * N, rounding[outer])
    ref = np.r_[np.full(3, W2 * _size(case.body1.inertia) + at[first] @ na),
                np.full(3, case.m * W2 * Rn + at[first].sum() + at[last].sum()),
                np.full(3, W2 * _size(case.body2.inertia) + at[last] @ nb),
                np.repeat(ch.mu * W2 * np.linalg.norm(X, axis=1) + node_t, 3)]
    floor = np.r_[np.full(3, rounding[first] @ na), np.full(3, rounding[first].sum() + rounding[last].sum()),
                  np.full(3, rounding[last] @ nb), np.repeat(node_r, 3)]
    return ref, floor


def _heavy_newton(case, ch, z, tol, max_iter, log, label, mixed=True):
    """Globalised Newton on the heavy steady spin (as :func:`_newton`), in the mixed form: the
    segment tensions t are unknowns beside z, with the balances :func:`heavy_residual` (z, t)
    and the segment laws :func:`heavy_laws`. Stiff, barely stretched chains need it: eliminating
    t leaves a node's axial stiffness k_s beside its lateral t/L, and the Jacobian's condition
    (1e12 seen) spoils the steps. Rows scaled by the tolerance (the balances by tol ref + floor,
    the laws by tol L), columns by |R| and the tensions' size; y held at 0; bounded steps;
    Armijo backtracking. Converged when the eliminated f(z) passes :func:`heavy_tolerances`;
    returns (z, converged). ``mixed=False``: Newton on f(z) alone (t eliminated), which a
    compressed two-sided chain needs (its lateral stiffness t/L < 0 leads the mixed form astray)."""
    z = z.copy()
    z[Y_INDEX] = 0.0
    nz = len(z)
    t = _heavy_forces(case, ch, euler123(z[0:3]), euler123(z[6:9]), z[3:6], z[9:].reshape(ch.n, 3))[3]
    S = ch.S if mixed else 0
    keep = np.r_[FREE, np.arange(9, nz + S)]
    for it in range(max_iter + 1):
        f = heavy_residual(case, ch, z)
        ref, floor = heavy_tolerances(case, ch, z)
        log.add(f"{label} {it}", np.max(np.abs(f) / ref), z[:9])
        if not np.all(np.isfinite(f)):
            return z, False
        if np.all(np.abs(f) <= tol * ref + floor):
            return z, True
        if it == max_iter:
            return z, False
        Lc = max(float(np.linalg.norm(z[3:6])), 1e-300)
        _, P, l, _ = _heavy_forces(case, ch, euler123(z[0:3]), euler123(z[6:9]), z[3:6], z[9:].reshape(ch.n, 3))
        L = np.linalg.norm(l, axis=1)
        row = np.r_[1.0 / (tol * ref + floor),
                    1.0 / (tol * L + FLOOR_FACTOR * EPS * (L + np.linalg.norm(P[ch.frm], axis=1)))][:nz + S]
        col = np.r_[np.ones(3), np.full(3, Lc), np.ones(3), np.full(3 * ch.n, Lc),
                    np.full(S, max(float(np.abs(t).max()), 1e-300))]

        def scaled(zz, tt, row=row):
            if not mixed:
                return heavy_residual(case, ch, zz) * row
            return np.r_[heavy_residual(case, ch, zz, tt), heavy_laws(case, ch, zz, tt)] * row

        gs = scaled(z, t)
        J = heavy_mixed_jacobian(case, ch, z, t) if mixed else heavy_jacobian(case, ch, z)
        Js = (J * row[:, None] * col[None, :])[:, keep]
        step = np.zeros(nz + S)
        step[keep] = -np.linalg.lstsq(Js, gs, rcond=None)[0] * col[keep]
        lengths = np.r_[3:6, 9:nz]
        big = max(np.abs(step[ANGLES]).max() / MAX_ANGLE_STEP, np.abs(step[lengths]).max() / (0.25 * Lc), 1.0)
        step /= big
        merit, alpha = gs @ gs, 1.0
        for _ in range(30):
            zt, tt = z + alpha * step[:nz], (t + alpha * step[nz:]) if mixed else t
            gt = scaled(zt, tt)
            if np.isfinite(gt @ gt) and gt @ gt <= (1 - 1e-4 * alpha) * merit:
                break
            alpha *= 0.5
        else:
            return z, False
        z, t = zt, tt
    return z, False


EPS = np.finfo(float).eps


def _solve_heavy(case, e, tol, max_iter):
    """The heavy-cable equilibrium from the massless one ``e`` of the lumped bodies: Newton on
    (p, nodes) from the nodes on the chords, with continuation in the nodes' mass (0 -> 1) if
    Newton alone stalls."""
    if e.slack:
        raise NoEquilibriumError(
            f"{case.name}: cables {[i + 1 for i in e.slack]} are slack at the massless equilibrium; a slack heavy "
            "cable's hanging shape is not modelled (docs/cables.md)")
    ch = lumped.chains(case)
    log = _Log()
    z0 = heavy_start(case, ch, e)
    def newton(chains, z, label):          # the mixed form, else the eliminated one (_heavy_newton)
        zt, ok = _heavy_newton(case, chains, z, tol, max_iter, log, label + " newton")
        return (zt, ok) if ok else _heavy_newton(case, chains, z, tol, max_iter, log, label + " eliminated newton",
                                                 mixed=False)

    z, ok = newton(ch, z0, "nodes")
    steps = 0
    if not ok:
        z, lam, step = z0, 0.0, 0.25
        while lam < 1.0:
            trial = min(1.0, lam + step)
            zt, ok = newton(ch._replace(mu=ch.mu * trial), z, f"mass x{trial:.3g}")
            if ok:
                z, lam, steps = zt, trial, steps + 1
                step = min(2 * step, 0.5)
            elif step < 1e-3:
                raise ConvergenceError(f"{case.name}: the heavy cables' equilibrium was not found (continuation in "
                                       f"the cable mass stopped at {lam:.3g} of it); try more segments or a "
                                       "looser tol", log.entries, z[:9])
            else:
                step /= 4
    p, X = z[:9], z[9:].reshape(ch.n, 3)
    A, B = euler123(p[0:3]), euler123(p[6:9])
    _, P, l, t = _heavy_forces(case, ch, A, B, p[3:6], X)
    Ls = np.linalg.norm(l, axis=1)
    first = np.flatnonzero(ch.first)
    last = np.r_[first[1:], ch.S] - 1
    ref, _ = heavy_tolerances(case, ch, z)
    notes = list(e.notes)
    if np.any(t < 0):
        notes.append(f"segments of cables {sorted({int(i) + 1 for i in ch.cable[t < 0]})} are in compression")
    lengths = np.zeros(case.N)
    np.add.at(lengths, ch.cable, Ls)
    arrays = [np.array(v) for v in (p, A, B, t[first], lengths, np.ones(case.N, bool), X, t, t[last])]
    for arr in arrays:
        arr.setflags(write=False)
    p, A, B, t1, lengths, active, X, ts, t2 = arrays
    return Equilibrium(p=p, A=A, B=B, tensions=t1, lengths=lengths, active=active,
                       iterations=e.iterations + log.newton, stretch_iterations=e.stretch_iterations,
                       continuation_steps=e.continuation_steps + steps,
                       residual_norm=float(np.max(np.abs(heavy_residual(case, ch, z)) / ref)), tol=tol,
                       history=e.history + tuple(log.entries), notes=tuple(notes), nodes=X, segment_tensions=ts,
                       tensions_b=t2)


def deflections(case, e):
    """Each cable's largest distance of a node from its chord at the equilibrium e [m], (N,)
    (chains.deflection; zeros without heavy cables): how far the centrifugal load bows the chain."""
    ch = lumped.chains(case)
    if ch is None or e.nodes is None:
        return np.zeros(case.N)
    return lumped.deflection(ch, lumped.points(ch, case.a, case.b, e.A, e.B, e.R, np.asarray(e.nodes)))
