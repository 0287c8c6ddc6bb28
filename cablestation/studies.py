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


def mode_name(shape, M):
    """:func:`describe_mode` without the energy shares: a legend label such as
    "station yaw + counterweight yaw, anti-phase"."""
    parts = describe_mode(shape, M).split(" + ")
    name = parts[0].split(" (")[0]
    if len(parts) > 1:
        name += " + " + parts[1].split(" (")[0] + ", " + parts[1].rsplit(", ", 1)[1].rstrip(")")
    return name


def mode_table(lm):
    """Rows (frequency [rad/s], period [s], description) of the oscillatory modes, ascending."""
    modes = lm.modes()
    return modes, [(w, 2 * np.pi / w, describe_mode(modes.shapes[:, k], lm.M))
                   for k, w in enumerate(modes.frequencies)]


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
    col = np.r_[np.ones(3), np.full(3, 1 / e.separation), np.ones(3)]
    Rh = np.asarray(e.R) / e.separation
    known = {"the rigid turn of the whole system about z": np.r_[e.A[:, 2], np.cross([0, 0, 1.0], e.R), e.B[:, 2]],
             "the common roll of both bodies about the tether line": np.r_[e.A @ Rh, np.zeros(3), e.B @ Rh]}
    out, basis = [], np.zeros((9, 0))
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
        out.append("a rigid motion " + " ".join(f"{w[i]:+.2f} {Q_NAMES[i]}" for i in big))
    return out


@dataclass(frozen=True)
class SpinSweep:
    """Modal frequencies against spin rate (what the Campbell diagram shows).

    ``spin_rates`` (n,) [rad/s]; ``frequencies`` (n, 8) [rad/s], column j one mode followed by
    its shape (MAC with the previous point), NaN where that mode is absent; ``names`` (8,) the
    mode each column follows, as :func:`mode_name` names it where first seen; ``growth``
    (n,) the largest real part of the eigenvalues [1/s], rigid drift excluded; ``unstable``
    (n,) bool; ``separation`` (n,) equilibrium |R| [m]; ``no_equilibrium`` the spin rates
    beyond the centrifugal limit; ``solver_failed`` the spin rates where the solver gave up.
    """

    spin_rates: np.ndarray
    frequencies: np.ndarray
    names: tuple
    growth: np.ndarray
    unstable: np.ndarray
    separation: np.ndarray
    no_equilibrium: tuple
    solver_failed: tuple


def mac(U, V, M):
    """Modal assurance criterion |u_iᴴ M v_j|² / (u_iᴴ M u_i v_jᴴ M v_j), shape (nu, nv)."""
    d = np.diag(M)
    G = (U.conj().T * d) @ V
    nu = np.einsum("ij,i,ij->j", U.conj(), d, U).real
    nv = np.einsum("ij,i,ij->j", V.conj(), d, V).real
    return np.abs(G) ** 2 / np.outer(nu, nv)


def spin_sweep(case, spin_rates, tol=eqm.DEFAULT_TOL, max_iter=eqm.DEFAULT_MAX_ITER):
    """Equilibrium and modes at each spin rate, the previous rate's equilibrium as the start.

    The design branch is solved at every rate (a start from the previous rate is accepted on
    the same terms as one from the design orientation), so the sweep's direction does not
    matter. Modes are followed from point to point by their shapes (MAC, one-to-one).
    """
    from scipy.optimize import linear_sum_assignment

    spin_rates = np.asarray(spin_rates, float)
    n, width = len(spin_rates), 8
    freqs = np.full((n, width), np.nan)
    growth, sep = np.full(n, np.nan), np.full(n, np.nan)
    unstable = np.zeros(n, bool)
    names = [""] * width
    none, failed = [], []
    p, last = None, None              # last: (shapes (9, width) tracked, M)
    for i, Om in enumerate(spin_rates):
        c = dataclasses.replace(case, Omega=float(Om))
        try:
            e = eqm.solve(c, p0=p, tol=tol, max_iter=max_iter)
        except NoEquilibriumError:
            none.append(float(Om))
            continue
        except ConvergenceError:
            try:
                e = eqm.solve(c, tol=tol, max_iter=max_iter)
            except ConvergenceError:
                failed.append(float(Om))
                continue
        p = np.array(e.p)
        lm = linear.linearize(c, e)
        modes = lm.modes()
        shapes = modes.shapes[:, :width]
        cols = np.arange(shapes.shape[1])
        if last is not None and shapes.shape[1]:
            prev = last
            present = np.flatnonzero(np.any(prev != 0, axis=0))
            score = mac(prev[:, present], shapes, lm.M)
            r, cidx = linear_sum_assignment(-score)
            cols = np.full(shapes.shape[1], -1)
            cols[cidx] = present[r]
            free = [j for j in range(width) if j not in set(cols)]
            for k in np.flatnonzero(cols < 0):
                cols[k] = free.pop(0)
        tracked = np.zeros((9, width), complex) if last is None else last.copy()
        for k, j in enumerate(cols):
            freqs[i, j] = modes.frequencies[k]
            tracked[:, j] = shapes[:, k]
            if not names[j]:
                names[j] = mode_name(shapes[:, k], lm.M)
        last = tracked
        growth[i] = modes.growth
        unstable[i] = modes.unstable
        sep[i] = e.separation
    return SpinSweep(spin_rates, freqs, tuple(names), growth, unstable, sep, tuple(none), tuple(failed))


@dataclass(frozen=True)
class ValidityMap:
    """The linear model's error against the nonlinear model as the initial perturbation grows.

    ``angular``: scale factors s of the scenario's rates (separation at R_e), the largest body
    angle reached [rad] and the relative error of the angles; ``radial``: offsets f of the
    initial separation from R_e as a fraction of the equilibrium stretch (scenario's rates
    kept), and the relative errors of the distance and of the angles. A relative error is the
    largest |linear − nonlinear| over the run divided by the largest nonlinear excursion.
    ``marks`` maps scenario names to their (f, distance error, angle error) on the radial sweep;
    ``scenario`` is the swept scenario and ``t_end`` the length of each run [s].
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


def validity_map(case, scenario=None, t_end=None, dt=0.5, rtol=1e-9,
                 scales=(0.1, 0.3, 1, 3, 10, 30), fractions=(-1.2, -1.0, -0.6, -0.3, -0.1, 0.1, 0.3, 0.6, 1.0),
                 marks=None):
    """Sweep the initial perturbation of ``scenario`` and measure the linear model's error.

    ``scenario`` defaults to the case's "case1" or else its first scenario; ``t_end`` to that
    scenario's; ``marks`` to all the case's scenarios. The angular sweep scales the scenario's
    angular dq and its rates, so a scenario with neither is refused (CaseError).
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

    def run(q0, qdot0):
        nl = responses.simulate_nonlinear(case, e, q0, qdot0, t, rtol=rtol)
        li = responses.simulate_linear(lm, q0, qdot0, t)
        return relative_errors(nl, li, e)

    ang_amp, ang_err = [], []
    for s in scales:
        d, a, amp = run(s * dq_ang, s * np.asarray(sc.rates))
        ang_amp.append(amp)
        ang_err.append(a)
    rad_d, rad_a = [], []
    for f in fractions:
        q0 = np.zeros(9)
        q0[Q_R] = f * stretch * e_hat
        d, a, _ = run(q0, np.asarray(sc.rates))
        rad_d.append(d)
        rad_a.append(a)
    marked = {}
    for name in marks:
        if name in case.scenarios:
            q0, qdot0 = responses.initial_q(e, case.scenario(name))
            f = float(q0[Q_R] @ e_hat / stretch)
            d, a, _ = run(q0, qdot0)
            marked[name] = (f, d, a)
    return ValidityMap(np.array(scales, float), np.array(ang_amp), np.array(ang_err), np.array(fractions, float),
                       np.array(rad_d), np.array(rad_a), float(stretch), marked, scenario, float(t[-1]))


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
    reduced = dataclasses.replace(case, name=f"{case.name} without cable {', '.join(str(c) for c in cut)}",
                                  a=case.a[keep], b=case.b[keep], AE=case.AE[keep], l0=case.l0[keep],
                                  damping=case.damping[keep], scenarios={})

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
