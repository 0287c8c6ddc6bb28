"""Parameter studies on the models: modal descriptions, spin-rate sweeps (shown as the Campbell
diagram) and the validity map of the linear model against the nonlinear one."""

import dataclasses
from dataclasses import dataclass

import numpy as np

from . import equilibrium as eqm
from . import linear, responses
from .case import Q_NAMES, Q_R
from .errors import CaseError, ConvergenceError, NoEquilibriumError

MOTION = {"phi1": "station roll", "phi2": "station pitch", "phi3": "station yaw",
          "r1": "axial stretch", "r2": "sway (y)", "r3": "heave (z)",
          "theta1": "counterweight roll", "theta2": "counterweight pitch", "theta3": "counterweight yaw"}


def describe_mode(shape, M, lm=None):
    """Short text naming the coordinates that carry most of a mode's kinetic energy.

    ``shape`` (9,) complex q-part of the eigenvector; each coordinate's share is
    M_ii |v_i|² / Σ M_jj |v_j|² (the modal kinetic energy for this mass-diagonal M). Two
    coordinates with comparable shares are reported with their relative phase. With heavy
    cables (``shape`` (9 + 3n,), ``lm`` the linear model) a mode whose energy is mostly in the
    nodes is named as a string mode (:func:`cablestation.linear.string_mode`), e.g.
    "string mode 1 out of plane (cable 2, 25%)"; the others by the bodies' coordinates.
    """
    share = np.abs(shape) ** 2 * np.diag(M)
    if len(shape) > 9:
        sm = linear.string_mode(lm, shape)
        if sm is not None:
            name = "axial wave" if sm.direction == "axial" else f"string mode {sm.j} {sm.direction}"
            return f"{name} (cable {sm.cable}, {sm.share:.0%})"
        share = share[:9]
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


def mode_name(shape, M, lm=None):
    """:func:`describe_mode` without the energy shares: a legend label such as
    "station yaw + counterweight yaw, anti-phase"."""
    parts = describe_mode(shape, M, lm).split(" + ")
    name = parts[0].split(" (")[0]
    if len(parts) > 1:
        name += " + " + parts[1].split(" (")[0] + ", " + parts[1].rsplit(", ", 1)[1].rstrip(")")
    return name


def mode_table(lm):
    """Rows (frequency [rad/s], period [s], description) of the oscillatory modes, ascending."""
    modes = lm.modes()
    return modes, [(w, 2 * np.pi / w, describe_mode(modes.shapes[:, k], lm.M, lm))
                   for k, w in enumerate(modes.frequencies)]


ROUNDING = 1e-10
"""Damping ratios below this are the eigensolver's rounding (an undamped model's are 0) and shown as 0."""


def eigenvalue_lines(lm, modes=None):
    """Text lines naming every one of the linear model's 18 eigenvalues, in three groups:
    the oscillatory modes (frequency, period, damping ratio, decay rate, motion), the real
    eigenvalues (overdamped motions, or divergences, with their time constants) and the zero
    eigenvalues with the rigid motions they belong to (:class:`~cablestation.linear.Modes`)."""
    modes = lm.modes() if modes is None else modes
    out = ["  mode  frequency [rad/s]  period [s]  damping ratio  decay rate [1/s]  dominant motion "
           "(share of modal kinetic energy)"]
    for i, (w, zeta, rate) in enumerate(zip(modes.frequencies, modes.damping_ratios, modes.damping_rates,
                                            strict=True), 1):
        if abs(zeta) < ROUNDING:        # an undamped model's modes: rounding of the eigensolver
            zeta = rate = 0.0
        out.append(f"  {i:4d}  {w:17.6g}  {2 * np.pi / w:10.4g}  {zeta:13.3g}  {rate:16.3g}  "
                   f"{describe_mode(modes.shapes[:, i - 1], lm.M, lm)}")
    n = len(modes.frequencies)
    if len(modes.real_eigenvalues):
        out.append(f"  + {len(modes.real_eigenvalues)} real eigenvalues (overdamped motions: no oscillation)")
        out.append("  mode  eigenvalue [1/s]  time constant [s]  dominant motion (share of modal kinetic energy)")
        for i, (lam, tau) in enumerate(zip(modes.real_eigenvalues, modes.time_constants, strict=True), n + 1):
            kind = "" if lam < 0 else "  DIVERGES"
            out.append(f"  {i:4d}  {lam:16.6g}  {tau:17.6g}  {describe_mode(modes.real_shapes[:, i - n - 1], lm.M, lm)}"
                       + kind)
    out.append(f"  + {modes.rigid_count} zero eigenvalues, two for each rigid motion: "
               + ("; ".join(describe_null_vectors(lm, modes)) or "none"))
    return out


def _same_motion(a, b):
    """Whether two :func:`mode_name` texts name the same motion ("A + B, in phase" is
    "B + A, in phase": two coordinates of equal share may come in either order)."""
    def key(name):
        motions, _, relation = name.partition(", ")
        return frozenset(motions.split(" + ")), relation
    return key(a) == key(b)


def describe_null_vectors(lm, modes=None):
    """One text per null vector of K: which rigid motion it is (each gives two zero eigenvalues).

    The known ones are the turn of the whole system about z, (A_e ẑ, ẑ × R_e, B_e ẑ), and the
    common roll of both bodies about the tether line R_e, (A_e R̂, 0, B_e R̂) (free when neither
    body's dynamic torque resists it, e.g. Iyy = Izz); what is left is described by its
    largest components.
    """
    e = lm.equilibrium
    modes = lm.modes() if modes is None else modes
    N = modes.null_vectors
    nodes = np.zeros((0, 3)) if e.nodes is None else np.asarray(e.nodes)   # heavy cables: the nodes turn too
    col = np.r_[np.ones(3), np.full(3, 1 / e.separation), np.ones(3), np.full(nodes.size, 1 / e.separation)]
    Rh = np.asarray(e.R) / e.separation
    known = {"the rigid turn of the whole system about z": np.r_[e.A[:, 2], np.cross([0, 0, 1.0], e.R), e.B[:, 2],
                                                                 np.cross([0, 0, 1.0], nodes).ravel()],
             "the common roll of both bodies about the tether line": np.r_[e.A @ Rh, np.zeros(3), e.B @ Rh,
                                                                           np.zeros(nodes.size)]}
    out, basis = [], np.zeros((len(col), 0))
    for text, v in known.items():
        v = v * col / np.linalg.norm(v * col)
        if N.shape[1] and np.linalg.norm(v - N @ (N.T @ v)) < 1e-6:
            out.append(text)
            basis = np.column_stack([basis, v])
    rest = N - basis @ np.linalg.lstsq(basis, N, rcond=None)[0] if basis.shape[1] else N
    u, sv, _ = np.linalg.svd(rest, full_matrices=False) if rest.size else (None, np.zeros(0), None)
    for j in np.flatnonzero(sv > 1e-6):
        w = u[:, j]
        big = np.argsort(np.abs(w))[::-1][:3]
        out.append("a rigid motion " + " ".join(f"{w[i]:+.2f} {lm.q_names[i]}" for i in big))
    return out


@dataclass(frozen=True)
class Crossing:
    """Two lines of a :class:`SpinSweep` meeting near spin rate ``Omega`` [rad/s]: columns ``j``
    and ``k``; ``gap`` the smallest |frequency difference| seen there [rad/s] (0 at a true
    crossing, where the lines pass through each other keeping their shapes; > 0 at an avoided
    crossing, where the lines repel and exchange their shapes)."""

    Omega: float
    j: int
    k: int
    gap: float


@dataclass(frozen=True)
class SpinSweep:
    """Modal frequencies against spin rate (what the Campbell diagram shows).

    ``spin_rates`` (n,) [rad/s] as asked for; ``frequencies`` and ``damping_rates`` (n, width)
    [rad/s, 1/s]: column j is one line, a mode followed by its mass-normalised shape (modal
    assurance criterion between neighbouring spin rates, with the step halved where the MAC
    does not decide, see :func:`spin_sweep`), NaN where that line is absent (the mode is
    overdamped there, or no equilibrium). The zero eigenvalues of the rigid motions are never
    in a line. ``names`` (width,) the mode each line is at its lowest spin rate, as
    :func:`mode_name` names it, "A → B" if it ends as another; ``crossings`` the true
    crossings and ``avoided`` the avoided crossings (:class:`Crossing`); ``refined`` how many
    spin rates were added to decide the tracking. ``growth`` (n,) the largest real part of
    the non-zero eigenvalues [1/s]; ``unstable`` (n,) bool; ``separation`` (n,) equilibrium
    |R| [m]; ``no_equilibrium`` the spin rates beyond the centrifugal limit;
    ``solver_failed`` the spin rates where the solver gave up.
    """

    spin_rates: np.ndarray
    frequencies: np.ndarray
    names: tuple
    growth: np.ndarray
    unstable: np.ndarray
    separation: np.ndarray
    no_equilibrium: tuple
    solver_failed: tuple
    damping_rates: np.ndarray = None
    crossings: tuple = ()
    avoided: tuple = ()
    refined: int = 0


def mac(U, V, M):
    """Modal assurance criterion |u_iᴴ M v_j|² / (u_iᴴ M u_i v_jᴴ M v_j), shape (nu, nv); M (dim, dim)."""
    G = U.conj().T @ M @ V
    nu = np.einsum("ij,ik,kj->j", U.conj(), M, U).real
    nv = np.einsum("ij,ik,kj->j", V.conj(), M, V).real
    return np.abs(G) ** 2 / np.outer(nu, nv)


MAC_CLEAR = 0.8
"""A step's assignment of modes is taken when each mode's MAC with its match is at least this
and exceeds its runner-up (in its row and in its column) by MARGIN; else the step is halved."""
MARGIN = 0.3
MAX_HALVINGS = 10
"""At most this many halvings of one step of the sweep (a 1/1024 of it)."""
CROSSING_HALVINGS = 30
CROSSING_GAP = 1e-6
"""Two lines that change order are narrowed down to their meeting by up to CROSSING_HALVINGS
halvings; a least gap below CROSSING_GAP of their frequency makes it a true crossing."""
DEGENERATE = 1e-7
"""Eigenvalues closer than this, relative, are one degenerate cluster (followed as a subspace)."""


@dataclass
class _Point:
    Omega: float
    p: np.ndarray
    lam: np.ndarray           # (n,) oscillatory eigenvalues, Im > 0, ascending
    shapes: np.ndarray        # (dim, n) mass-normalised: vᴴ M v = 1
    names: list
    growth: float
    unstable: bool
    separation: float
    cols: np.ndarray = None   # (n,) the line each mode belongs to


def _solve_point(case, Om, p0, tol, max_iter):
    """The equilibrium and oscillatory modes at spin rate Om: a _Point, or "none" (beyond the
    centrifugal limit) or "failed" (the solver gave up from p0 and from the design)."""
    c = dataclasses.replace(case, Omega=float(Om))
    try:
        e = eqm.solve(c, p0=p0, tol=tol, max_iter=max_iter)
    except NoEquilibriumError:
        return "none"
    except ConvergenceError:
        try:
            e = eqm.solve(c, tol=tol, max_iter=max_iter)
        except ConvergenceError:
            return "failed"
    lm = linear.linearize(c, e)
    modes = lm.modes()
    V = modes.shapes
    V = V / np.sqrt(np.einsum("ij,ik,kj->j", V.conj(), lm.M, V).real)
    lam = -modes.damping_rates + 1j * modes.frequencies
    return _Point(float(Om), np.array(e.p), lam, V, [mode_name(V[:, k], lm.M, lm) for k in range(V.shape[1])],
                  modes.growth, modes.unstable, float(e.separation))


def _clusters(lam):
    """Groups of indices of (nearly) equal eigenvalues, each a list."""
    groups, k = [], 0
    while k < len(lam):
        g = [k]
        while g[-1] + 1 < len(lam) and abs(lam[g[-1] + 1] - lam[g[0]]) <= DEGENERATE * abs(lam[g[0]]):
            g.append(g[-1] + 1)
        groups.append(g)
        k = g[-1] + 1
    return groups


def _scores(P, Q, M):
    """MAC of P's tracked shapes against Q's, a degenerate cluster of Q scored as its subspace
    (the share of a P shape that lies in it), so that any basis the eigensolver picks serves."""
    S = mac(P.shapes, Q.shapes, M)
    for g in _clusters(Q.lam):
        if len(g) > 1:
            V = Q.shapes[:, g]
            proj = V @ np.linalg.solve(V.conj().T @ M @ V, V.conj().T @ M @ P.shapes)
            share = np.einsum("ij,ik,kj->j", proj.conj(), M, proj).real
            S[:, g] = share[:, None]
    return S


def _clear(S, r, c, same_row, same_col):
    """Whether the assignment (r, c) of the MAC matrix S is decided by the shapes; a runner-up in
    the same degenerate cluster (same_row[i], same_col[j]: index arrays) does not compete."""
    for i, j in zip(r, c, strict=True):
        s = S[i, j]
        rest = max(np.max(np.delete(S[i], same_col[j]), initial=0.0),
                   np.max(np.delete(S[:, j], same_row[i]), initial=0.0))
        if s < MAC_CLEAR or s - rest < MARGIN:
            return False
    return True


def _cluster_of(lam):
    """For each index, the indices of its degenerate cluster (:func:`_clusters`)."""
    out = [None] * len(lam)
    for g in _clusters(lam):
        for k in g:
            out[k] = np.array(g)
    return out


def _link(P, Q, M, new_column):
    """Give Q's modes P's lines by the best one-to-one MAC; in a degenerate cluster of Q the
    shapes become the projections of P's (its basis follows P's); modes left over start new
    lines (new_column() gives a free one)."""
    from scipy.optimize import linear_sum_assignment

    S = _scores(P, Q, M)
    r, c = linear_sum_assignment(-S) if S.size else (np.zeros(0, int), np.zeros(0, int))
    Q.cols = np.full(len(Q.lam), -1)
    Q.cols[c] = P.cols[r]
    for g in _clusters(Q.lam):
        if len(g) > 1:
            V = Q.shapes[:, g]
            for i, j in zip(r, c, strict=True):
                if j in g:
                    u = V @ np.linalg.solve(V.conj().T @ M @ V, V.conj().T @ M @ P.shapes[:, i])
                    Q.shapes[:, j] = u / np.sqrt((u.conj() @ M @ u).real)
    for k in np.flatnonzero(Q.cols < 0):
        Q.cols[k] = new_column()
    return _clear(S, r, c, _cluster_of(P.lam), _cluster_of(Q.lam))


def spin_sweep(case, spin_rates, tol=eqm.DEFAULT_TOL, max_iter=eqm.DEFAULT_MAX_ITER):
    """Equilibrium and modes at each spin rate, and the lines of the Campbell diagram.

    The rates are solved in ascending order, each equilibrium started from the previous rate's
    (a start accepted on the same terms as one from the design orientation), so the order in
    which they are given does not matter: the result is the same, row for row. Only the
    oscillatory modes form lines; the zero eigenvalues of the rigid motions are left out by
    K's null vectors (:meth:`LinearModel.modes`).

    A line follows a mode by its shape: between neighbouring rates each mode is matched to
    the one whose mass-normalised shape it resembles most (modal assurance criterion,
    one-to-one). Where the MAC does not decide (a match below MAC_CLEAR, or within MARGIN of
    the runner-up) the step is halved, up to MAX_HALVINGS times, and the lines are followed
    through the added rates. So two lines pass through each other where the modes truly cross
    (their shapes stay apart), and stay on their own frequency branch where they repel
    (an avoided crossing: their shapes change smoothly into each other's), which is marked.
    """
    spin_rates = np.asarray(spin_rates, float)
    n = len(spin_rates)
    order = np.argsort(spin_rates, kind="stable")
    none, failed = [], []
    points = {}                       # index in spin_rates -> _Point
    p = None
    for i in order:
        got = _solve_point(case, spin_rates[i], p, tol, max_iter)
        if got == "none":
            none.append(float(spin_rates[i]))
        elif got == "failed":
            failed.append(float(spin_rates[i]))
        else:
            points[i] = got
            p = got.p
    M = linear.mass_matrix(case)                # eq 81 (with the nodes' masses), the same at every Ω
    width = [0]

    def new_column():
        width[0] += 1
        return width[0] - 1

    chain, refined = [], [0]

    def extend(P, Q, depth):
        trial = dataclasses.replace(Q, shapes=Q.shapes.copy())
        if _link(P, trial, M, lambda: -1) or depth >= MAX_HALVINGS:
            Q.shapes = trial.shapes
            _link(P, Q, M, new_column)
            chain.append(Q)
            return
        mid = _solve_point(case, 0.5 * (P.Omega + Q.Omega), P.p, tol, max_iter)
        if isinstance(mid, str):          # no equilibrium between: take the coarse step
            _link(P, Q, M, new_column)
            chain.append(Q)
            return
        refined[0] += 1
        extend(P, mid, depth + 1)
        extend(mid, Q, depth + 1)

    for i in order:
        if i not in points:
            continue
        Q = points[i]
        if not chain:
            Q.cols = np.array([new_column() for _ in Q.lam], int)
            chain.append(Q)
        else:
            extend(chain[-1], Q, 0)
    width = width[0]
    freqs, rates = np.full((n, width), np.nan), np.full((n, width), np.nan)
    growth, sep = np.full(n, np.nan), np.full(n, np.nan)
    unstable = np.zeros(n, bool)
    for i, P in points.items():
        freqs[i, P.cols], rates[i, P.cols] = P.lam.imag, -P.lam.real
        growth[i], unstable[i], sep[i] = P.growth, P.unstable, P.separation
    first, last = [""] * width, [""] * width
    for P in chain:
        for k, j in enumerate(P.cols):
            first[j] = first[j] or P.names[k]
            last[j] = P.names[k]
    names = tuple(f if _same_motion(f, la) else f"{f} → {la}" for f, la in zip(first, last, strict=True))

    def resolve(P, Q, j, k):
        """(least gap [rad/s], spin rate there) of lines j, k between P and Q, by bisection."""
        def diff(X):
            at = {c: w for c, w in zip(X.cols.tolist(), X.lam.imag, strict=True)}
            return at[j] - at[k] if j in at and k in at else np.nan

        P0, Q0 = P, Q
        dP, dQ = diff(P), diff(Q)
        best = min((abs(dP), P.Omega), (abs(dQ), Q.Omega))
        for _ in range(CROSSING_HALVINGS):
            mid = _solve_point(case, 0.5 * (P.Omega + Q.Omega), P.p, tol, max_iter)
            if isinstance(mid, str):
                break
            _link(P, mid, M, lambda: -1)
            dm = diff(mid)
            if not np.isfinite(dm):
                break
            best = min(best, (abs(dm), mid.Omega))
            if np.sign(dm) != np.sign(dP):
                Q, dQ = mid, dm
            elif np.sign(dm) != np.sign(dQ):
                P, dP = mid, dm
            else:
                break
        scale = max(abs(P0.lam.imag).max(), abs(Q0.lam.imag).max())
        if best[0] <= CROSSING_GAP * scale:
            return best
        return _least_gap(case, P0, Q0, j, k, M, tol, max_iter)

    crossings, avoided = _meetings(chain, width, M, resolve,
                                   lambda P, Q, j, k: _least_gap(case, P, Q, j, k, M, tol, max_iter))
    return SpinSweep(spin_rates, freqs, names, growth, unstable, sep, tuple(none), tuple(failed), rates,
                     crossings, avoided, refined[0])


def _least_gap(case, P, Q, j, k, M, tol, max_iter):
    """(least gap [rad/s], spin rate there) of lines j and k between P and Q (which avoid each
    other there): at each trial rate the modes are given P's lines by their shapes."""
    from scipy.optimize import minimize_scalar

    def gap(Om):
        X = _solve_point(case, Om, P.p, tol, max_iter)
        if isinstance(X, str):
            return np.inf
        _link(P, X, M, lambda: -1)
        w = dict(zip(X.cols.tolist(), X.lam.imag, strict=True))
        return abs(w[j] - w[k]) if j in w and k in w else np.inf

    lo, hi = sorted((P.Omega, Q.Omega))
    best = minimize_scalar(gap, bounds=(lo, hi), method="bounded", options={"xatol": 1e-9 * max(abs(lo), abs(hi))})
    return float(best.fun), float(best.x)


def _meetings(chain, width, M, resolve, least):
    """The true and the avoided crossings of the lines along the (refined) chain of points.

    Where two lines change order between neighbouring points, ``resolve(P, Q, j, k)`` narrows
    the interval down to the meeting and returns the least gap seen: a true crossing's closes
    to rounding, a narrow avoided crossing's (the lines exchanging their shapes within the
    step) stays open. Where the gap of two lines has a minimum and their shapes have changed
    places across it, the lines avoid each other there; ``least(P, Q, j, k)`` finds the least
    gap between P and Q and where it is.
    """
    W = np.array([P.Omega for P in chain])
    F = np.full((len(chain), width), np.nan)
    shapes = [dict(zip(P.cols.tolist(), P.shapes.T, strict=True)) for P in chain]
    for i, P in enumerate(chain):
        F[i, P.cols] = P.lam.imag
    crossings, avoided = [], []
    for j in range(width):
        for k in range(j + 1, width):
            d = F[:, j] - F[:, k]
            ok = np.isfinite(d)
            for i in np.flatnonzero(ok[:-1] & ok[1:] & (np.sign(d[:-1]) * np.sign(d[1:]) < 0)):
                Om = W[i] - d[i] * (W[i + 1] - W[i]) / (d[i + 1] - d[i])
                gap, at = resolve(chain[i], chain[i + 1], j, k)
                scale = max(abs(F[i, j]), abs(F[i + 1, j]))
                if gap <= CROSSING_GAP * scale:
                    crossings.append(Crossing(float(at if np.isfinite(at) else Om), j, k, float(gap)))
                else:
                    avoided.append(Crossing(float(at), j, k, float(gap)))
            g = np.abs(d)
            for i in range(1, len(chain) - 1):
                if not (ok[i - 1] and ok[i] and ok[i + 1]) or not (g[i] < g[i - 1] and g[i] <= g[i + 1]):
                    continue
                lo, hi = i, i            # out to where the gap has opened to 3 times its least
                while lo > 0 and ok[lo - 1] and g[lo] < 3 * g[i]:
                    lo -= 1
                while hi < len(chain) - 1 and ok[hi + 1] and g[hi] < 3 * g[i]:
                    hi += 1
                if g[lo] < 3 * g[i] or g[hi] < 3 * g[i]:
                    continue
                u = np.column_stack([shapes[lo][j], shapes[lo][k]])
                v = np.column_stack([shapes[hi][j], shapes[hi][k]])
                S = mac(u, v, M)
                if S[0, 1] > S[0, 0] and S[1, 0] > S[1, 1]:
                    gap, at = least(chain[i - 1], chain[i + 1], j, k)
                    avoided.append(Crossing(at, j, k, gap))
    return tuple(sorted(crossings, key=lambda c: c.Omega)), tuple(sorted(avoided, key=lambda c: c.Omega))


@dataclass(frozen=True)
class ValidityMap:
    """The linear model's error against the nonlinear model as the initial perturbation grows.

    ``angular``: scale factors s of the scenario's rates (separation at R_e), the largest body
    angle reached [rad] and the relative error of the angles; ``radial``: offsets f of the
    initial separation from R_e as a fraction of the equilibrium stretch (scenario's rates
    kept), and the relative errors of the distance and of the angles. A relative error is the
    largest |linear − nonlinear| over the run divided by the largest nonlinear excursion.
    ``marks`` maps scenario names to their (f, distance error, angle error) on the radial sweep,
    ``marks_errors`` to their :func:`errors` (absolute errors and excursions); ``scenario`` is
    the swept scenario, ``t_end`` the length of each run [s] and ``rtol`` the nonlinear runs'
    relative tolerance: an excursion below ``rtol`` |R_e| (``distance_floor`` [m]) is within
    the integration's own error, and its relative error tells nothing.
    """

    angular_scale: np.ndarray
    angular_amplitude: np.ndarray
    angular_error: np.ndarray
    radial_fraction: np.ndarray
    radial_distance_error: np.ndarray
    radial_angle_error: np.ndarray
    stretch: float
    marks: dict
    scenario: str = ""
    t_end: float = 0.0
    marks_errors: dict = dataclasses.field(default_factory=dict)
    rtol: float = 0.0
    distance_floor: float = 0.0


def errors(nonlinear, linear_response, equilibrium):
    """The linear model's error against the nonlinear model over a run (paper quantities,
    Figs 4-5): dict of ``distance`` and ``angle`` (largest |linear − nonlinear| [m, rad],
    the angle over phi1, phi2, theta1, theta2), ``distance_excursion`` and
    ``angle_excursion`` (the largest nonlinear |R − R_e| [m] and body angle [rad]), and the
    relative errors ``distance_rel``, ``angle_rel`` (error / excursion)."""
    a = responses.paper_quantities(nonlinear, equilibrium)
    b = responses.paper_quantities(linear_response, equilibrium)
    names = ("phi1", "phi2", "theta1", "theta2")
    out = {"distance": float(np.abs(b["distance"] - a["distance"]).max()),
           "distance_excursion": float(np.abs(a["distance"] - equilibrium.separation).max()),
           "angle": float(max(np.abs(b[k] - a[k]).max() for k in names)),
           "angle_excursion": float(max(np.abs(a[k]).max() for k in names))}
    out["distance_rel"] = out["distance"] / max(out["distance_excursion"], 1e-300)
    out["angle_rel"] = out["angle"] / max(out["angle_excursion"], 1e-300)
    return out


def relative_errors(nonlinear, linear_response, equilibrium):
    """(distance error, angle error, angle excursion): the relative errors of :func:`errors`."""
    x = errors(nonlinear, linear_response, equilibrium)
    return x["distance_rel"], x["angle_rel"], x["angle_excursion"]


def _validity_run(job):
    """One run of the validity map: both models from one initial condition, and their errors."""
    case, e, lm, t, rtol, q0, qdot0, full = job
    if len(q0) > 9 and not (np.any(q0[9:]) or np.any(qdot0[9:])):
        q0, qdot0 = q0[:9], qdot0[:9]     # heavy cables' nodes at equilibrium, at rest: coords.state_from_q's default
    nl = responses.simulate_nonlinear(case, e, q0, qdot0, t, rtol=rtol)
    li = responses.simulate_linear(lm, q0, qdot0, t)
    return errors(nl, li, e) if full else relative_errors(nl, li, e)


def validity_map(case, scenario=None, t_end=None, dt=0.5, rtol=1e-9,
                 scales=(0.1, 0.3, 1, 3, 10, 30), fractions=(-1.2, -1.0, -0.6, -0.3, -0.1, 0.1, 0.3, 0.6, 1.0),
                 marks=None, map=map):
    """Sweep the initial perturbation of ``scenario`` and measure the linear model's error.

    ``scenario`` defaults to the case's "case1" or else its first scenario; ``t_end`` to that
    scenario's; ``marks`` to all the case's scenarios. The angular sweep scales the scenario's
    angular dq and its rates, so a scenario with neither is refused (CaseError). The runs are
    independent: ``map(function, jobs)`` runs them (the built-in map, or a pool's, e.g.
    :func:`cablestation.sweep.driver.pool`), with the same results either way.
    """
    if not case.scenarios:
        raise CaseError(["scenario: the case has no scenarios; add a [scenario.NAME] table with rates"], case.name)
    if scenario is None:
        scenario = "case1" if "case1" in case.scenarios else next(iter(case.scenarios))
    sc = case.scenario(scenario)
    if sc.winch or sc.cut:
        raise CaseError([f"scenario.{scenario}: has winches or cuts, which the linear model does not take"], case.name)
    ang = np.r_[0:3, 6:9]
    if not (np.any(np.asarray(sc.rates) != 0) or np.any(np.asarray(sc.dq)[ang] != 0)):
        raise CaseError([f"scenario.{scenario}: no motion to sweep (rates and angular dq are all zero)"], case.name)
    t_end = sc.t_end if t_end is None else t_end
    if marks is None:      # the scenarios both models can run: without winches and cuts
        marks = tuple(n for n, s in case.scenarios.items() if not (s.winch or s.cut))
    e = eqm.solve(case)
    lm = linear.linearize(case, e)
    t = responses.time_grid(t_end, dt)
    stretch = e.separation - float(eqm.start_point(case)[3])      # R_e minus the unstretched separation
    e_hat = np.asarray(e.R) / e.separation
    dq_ang = np.where(np.isin(np.arange(9), ang), np.asarray(sc.dq, float), 0.0)

    jobs = [(s * dq_ang, s * np.asarray(sc.rates), False) for s in scales]
    for f in fractions:
        q0 = np.zeros(9)
        q0[Q_R] = f * stretch * e_hat
        jobs.append((q0, np.asarray(sc.rates), False))
    names = [name for name in marks if name in case.scenarios]
    for name in names:
        jobs.append((*responses.initial_q(e, case.scenario(name)), True))
    results = list(map(_validity_run, [(case, e, lm, t, rtol, q0, qdot0, full) for q0, qdot0, full in jobs]))
    ang_amp = [r[2] for r in results[:len(scales)]]
    ang_err = [r[1] for r in results[:len(scales)]]
    rad = results[len(scales):len(scales) + len(fractions)]
    rad_d, rad_a = [r[0] for r in rad], [r[1] for r in rad]
    marked, full = {}, {}
    for name, (q0, _, _), r in zip(names, jobs[len(scales) + len(fractions):], results[len(scales) + len(fractions):],
                                   strict=True):
        full[name] = r
        marked[name] = (float(q0[Q_R] @ e_hat / stretch), r["distance_rel"], r["angle_rel"])
    return ValidityMap(np.array(scales, float), np.array(ang_amp), np.array(ang_err), np.array(fractions, float),
                       np.array(rad_d), np.array(rad_a), float(stretch), marked, scenario, float(t[-1]), full,
                       float(rtol), float(rtol * e.separation))


@dataclass(frozen=True)
class AfterCut:
    """The steady spin a system settles to after cables are cut, if damping lets it settle.

    ``case``: the case without the cut cables, spinning at ``Omega`` [rad/s], the spin rate at
    which its steady spin has the angular momentum ``H`` [kg m²/s] (about z) that the cut,
    being internal, left unchanged; ``equilibrium``: its equilibrium (eqs 26-29).
    """

    case: object
    equilibrium: eqm.Equilibrium
    Omega: float
    H: float


def after_cut(case, cut, H, rtol=1e-13, max_iter=30):
    """The equilibrium after the cables ``cut`` (numbers from 1) are cut, at the angular
    momentum H [kg m²/s] about the spin axis (the run's inertial H_z, conserved by the cut).

    The spin rate changes with the cut (the bodies take a new attitude and separation, so the
    system's moment of inertia about z changes while H does not): it is found by the secant
    method on H_z(Ω) = H, each H_z(Ω) that of the equilibrium solved at Ω.

    With heavy cables (docs/cables.md) the bodies of the reduced case are the declared ones
    with the end halves of the remaining cables lumped in. A cut cable with mass is refused
    (CaseError): its chain stays on body 2, hanging free from its attachment, and the steady
    spin of a free chain is not modelled (the nonlinear model runs the cut itself).

    Returns
    -------
    AfterCut

    Raises
    ------
    ConvergenceError
        If the spin rate is not found to rtol |H| in max_iter secant steps.
    """
    from .coords import state_from_q
    from .nonlinear import Model

    keep = np.setdiff1d(np.arange(case.N), np.asarray(cut, int) - 1)
    if len(keep) == 0:
        raise CaseError(["cut: no cable is left"], case.name)
    heavy = [int(c) for c in cut if case.cable_mass[int(c) - 1] > 0]
    if heavy:
        raise CaseError([f"cut: cable {c} has mass ({case.cable_mass[c - 1]:.6g} kg); after the cut its chain stays "
                         "on body 2, hanging free from its attachment, and a free chain's steady spin is not modelled "
                         "(docs/cables.md): the nonlinear model runs the cut" for c in heavy], case.name)
    d = case.declared
    bodies = {} if d is None else {"body1": d.body1, "body2": d.body2}    # lumped again with the cables kept
    a, b = (case.a, case.b) if d is None else (d.a, d.b)
    reduced = dataclasses.replace(case, name=f"{case.name} without cable {', '.join(str(c) for c in cut)}",
                                  a=a[keep], b=b[keep], AE=case.AE[keep], l0=case.l0[keep],
                                  damping=case.damping[keep], cable_mass=case.cable_mass[keep],
                                  segments=case.segments[keep], declared=None, scenarios={}, **bodies)

    def excess(Omega):
        c = dataclasses.replace(reduced, Omega=float(Omega))
        e = eqm.solve(c)
        y = state_from_q(e, c.Omega, np.zeros(9), np.zeros(9))
        return Model(c).angular_momentum(0.0, y)[2] - H, c, e

    O0, O1 = case.Omega, case.Omega * (1 + 1e-3)
    f0, f1 = excess(O0)[0], excess(O1)[0]
    history = []
    for it in range(max_iter):
        O0, O1, f0 = O1, O1 - f1 * (O1 - O0) / (f1 - f0), f1
        f1, c, e = excess(O1)
        history.append((f"secant {it + 1}", abs(f1) / abs(H)))
        if abs(f1) <= rtol * abs(H):
            return AfterCut(case=c, equilibrium=e, Omega=float(O1), H=float(H))
    raise ConvergenceError(f"{reduced.name}: no spin rate with H = {H:.10g} kg m²/s found in {max_iter} secant "
                           f"steps (last Omega {O1:.10g} rad/s, H off by {f1:.3g})", history, O1)
