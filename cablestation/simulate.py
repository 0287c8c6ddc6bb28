"""Time responses of the nonlinear and the linear model from one initial condition.

The nonlinear model is integrated with scipy's DOP853 by :class:`Propagator`, which is shared
by the library and the FMU: it can run freely to an end time (outputs from the dense output),
or advance to a communication point without ever stepping past it. Tension-only cables have a
kink at l = l0; the propagator locates each crossing and restarts the integrator there, so the
kink costs no accuracy.
"""

from dataclasses import dataclass

import numpy as np
from scipy.integrate import DOP853
from scipy.linalg import expm
from scipy.optimize import brentq

from . import coords
from .errors import CaseError, SimulationError
from .nonlinear import Model


def initial_q(equilibrium, scenario):
    """(q0, qdot0) of a scenario: dq, with R moved to ``separation`` along R_e if given."""
    q0 = np.array(scenario.dq, dtype=float)
    if scenario.separation is not None:
        Re = np.asarray(equilibrium.R)
        q0[3:6] += (scenario.separation - equilibrium.separation) * Re / np.linalg.norm(Re)
    return q0, np.array(scenario.rates, dtype=float)


def state_scale(equilibrium, Omega):
    """Typical size of each state component, for absolute tolerances: atol = rtol * scale."""
    L, W = equilibrium.separation, abs(Omega)
    return np.r_[np.ones(4), np.full(3, W), np.full(3, L), np.full(3, L * W), np.ones(4), np.full(3, W)]


def check_tolerance(rtol):
    """rtol must be a finite number in [1e-14, 1e-2]; raises CaseError naming the field."""
    if not (isinstance(rtol, (int, float)) and np.isfinite(rtol) and 1e-14 <= rtol <= 1e-2):
        raise CaseError([f"rtol: must be a number between 1e-14 and 1e-2, got {rtol!r}"])
    return float(rtol)


class Propagator:
    """Integrates the nonlinear model (DOP853) from a state, keeping its step size across calls.

    Parameters
    ----------
    model : nonlinear.Model
    t0 : float
    y0 : ndarray, shape (20,)
    rtol : float
    scale : ndarray, shape (20,)  (atol = rtol * scale)

    ``advance(t1)`` lands exactly on t1 and never integrates past it (co-simulation semantics);
    ``run(t_eval)`` steps freely and samples the dense output. ``restart()`` must be called when
    the right-hand side jumps (new external torques) or the state is replaced.
    """

    def __init__(self, model, t0, y0, rtol, scale):
        self.model = model
        self.rtol = check_tolerance(rtol)
        self.atol = self.rtol * np.asarray(scale)
        self.t = float(t0)
        self.y = np.array(y0, dtype=float)
        self.h = None
        self.nfev = 0
        self.events = 0
        self._solver = None
        self._g = None
        self._slack_watch = model.tension_only

    def restart(self, t=None, y=None):
        """Forget the integrator's history (keeping its step size); optionally set t and y."""
        if t is not None:
            self.t = float(t)
        if y is not None:
            self.y = np.array(y, dtype=float)
            self._g = None
        if self._solver is not None:
            self.nfev += self._solver.nfev
        self._solver = None

    def _new_solver(self, t_bound):
        if self._solver is not None:
            self.nfev += self._solver.nfev
        first = min(self.h, t_bound - self.t) if self.h else None
        if not np.all(np.isfinite(self.y)):
            raise SimulationError(f"state at t = {self.t:.6g} s: all components must be finite, got {self.y.tolist()}")
        self._solver = DOP853(self.model.rhs, self.t, self.y, t_bound, rtol=self.rtol, atol=self.atol,
                              first_step=first)
        if self._g is None:
            self._g = self._gap(self.y)

    def _gap(self, y):
        """l_i - l0_i of every cable (the slack events), or None when cables are two-sided."""
        return self.model.cable_state(y)[2] - self.model.l0 if self._slack_watch else None

    def _step(self, t_bound, dense_wanted=False):
        """One accepted step towards t_bound; returns the step's dense output if wanted (DOP853's
        interpolant costs three more evaluations of the right-hand side)."""
        s = self._solver
        if s is None:
            self._new_solver(t_bound)
            s = self._solver
        elif s.t_bound != t_bound:
            # Same trajectory, new communication point: move the bound, keep the step size.
            s.t_bound, s.status = t_bound, "running"
        t_old, y_old = s.t, s.y.copy()
        message = s.step()
        self._check(s, t_old, message)
        dense = s.dense_output() if dense_wanted else None
        self.h = s.h_abs
        t_new, y_new = s.t, s.y
        if self._slack_watch:
            g_new = self._gap(y_new)
            # A cable exactly at l0 at the step's start is at the kink already (we restarted
            # there, or start there): only strict sign changes count.
            crossed = np.flatnonzero(np.sign(g_new) * np.sign(self._g) < 0)
            if crossed.size:
                # A cable went slack or taut inside the step. Find the first kink on the
                # interpolant, then integrate from the step's start to exactly there (an
                # interpolated state would carry the interpolant's larger error), and restart.
                dense = dense or s.dense_output()
                t_new = min(brentq(lambda tt, i=i: self._gap(dense(tt))[i], t_old, t_new, xtol=1e-14, rtol=1e-15)
                            for i in crossed)
                self.nfev += s.nfev
                sub = DOP853(self.model.rhs, t_old, y_old, t_new, rtol=self.rtol, atol=self.atol,
                             first_step=t_new - t_old) if t_new > t_old else None
                while sub is not None and sub.status == "running":
                    self._check(sub, sub.t, sub.step())
                if sub is not None:
                    self.nfev += sub.nfev
                    y_new = sub.y
                else:
                    y_new = y_old
                g_new = self._gap(y_new)
                # The crossed cables now sit at their kink: from here on their sign at the
                # step's start is 0, so the same root cannot be found again.
                g_new[crossed[np.abs(g_new[crossed]) <= 1e-7 * self.model.l0[crossed]]] = 0.0
                self.events += 1
                self._solver = None
            self._g = g_new
        self.t, self.y = t_new, np.array(y_new)
        return dense

    def _check(self, solver, t_old, message):
        if solver.status == "failed" or not np.all(np.isfinite(solver.y)):
            self._solver = None
            raise SimulationError(f"integration failed at t = {t_old:.6g} s: "
                                  f"{message or 'the state became non-finite (a cable of zero length?)'}")

    def advance(self, t1):
        """Integrate to exactly t1 (never past it); returns y(t1)."""
        while self.t < t1:
            self._step(t1)
        return self.y.copy()

    def run(self, t_eval):
        """States at the increasing times t_eval (t_eval[0] >= current t), shape (n, 20)."""
        t_eval = np.asarray(t_eval, float)
        out = np.empty((len(t_eval), len(self.y)))
        i = 0
        while i < len(t_eval) and t_eval[i] <= self.t:
            out[i] = self.y
            i += 1
        t_end = t_eval[-1]
        while i < len(t_eval):
            dense = self._step(t_end, dense_wanted=True)
            j = np.searchsorted(t_eval, self.t, side="right")
            if j > i:
                out[i:j] = dense(t_eval[i:j]).T
                i = j
        return out

    @property
    def total_nfev(self):
        return self.nfev + (self._solver.nfev if self._solver is not None else 0)


@dataclass(frozen=True)
class Response:
    """A time response with the CLI's CSV quantities (SI, radians).

    ``q`` (n, 9): rotation vectors of each body relative to its equilibrium attitude (body
    axes) and r = R - R_e; ``qdot`` (n, 9); ``separation`` |R|; ``omega1``, ``omega2``
    absolute angular velocities in body axes; ``tensions`` (n, N). Nonlinear responses also
    carry ``states`` (n, 20), ``energy`` and ``H`` (inertial angular momentum, (n, 3)).
    """

    model: str
    t: np.ndarray
    q: np.ndarray
    qdot: np.ndarray
    separation: np.ndarray
    omega1: np.ndarray
    omega2: np.ndarray
    tensions: np.ndarray
    states: np.ndarray = None
    energy: np.ndarray = None
    H: np.ndarray = None
    nfev: int = 0


def time_grid(t_end, dt):
    """0, dt, 2 dt, ..., t_end (t_end included)."""
    if not (np.isfinite(t_end) and t_end > 0):
        raise CaseError([f"t_end: must be a finite time > 0, got {t_end}"])
    if not (np.isfinite(dt) and 0 < dt <= t_end):
        raise CaseError([f"dt: must be a finite time in (0, t_end], got {dt}"])
    n = int(np.floor(t_end / dt + 1e-9))
    t = np.round(np.arange(n + 1) * dt, 12)      # 0.3, not 0.30000000000000004
    return t if t[-1] >= t_end * (1 - 1e-12) else np.append(t, t_end)


def nonlinear_outputs(model, equilibrium, t, Y):
    """Response quantities of nonlinear states Y (n, 20) at times t."""
    q, qdot = coords.q_from_states(equilibrium, model.Omega, Y)
    return Response(model="nonlinear", t=t, q=q, qdot=qdot, separation=np.linalg.norm(Y[:, 7:10], axis=1),
                    omega1=Y[:, 4:7].copy(), omega2=Y[:, 17:20].copy(), tensions=model.cable_states(Y)[1],
                    states=Y, energy=model.energy(Y), H=model.angular_momentum(t, Y))


def simulate_nonlinear(case, equilibrium, q0, qdot0, t, rtol=1e-10, torques=None):
    """Nonlinear response at times t (from t[0]) from deviation q0 and rates qdot0.

    ``torques``: external torques on the bodies (body axes) [N m], either constant, shape (2, 3),
    or a history of shape (len(t), 6) = (T1, T2) held from each t[k] to t[k+1], as a
    co-simulation master applies inputs at communication points. With a history the
    integrator lands on every t[k] and restarts wherever the torques change.
    """
    model = Model(case)
    history = None
    if torques is not None:
        torques = np.asarray(torques, float)
        if torques.shape == (2, 3):
            model.set_torques(*torques)
        elif torques.shape == (len(t), 6):
            history = torques
        else:
            raise CaseError([f"torques: expected shape (2, 3) or ({len(t)}, 6), got {torques.shape}"])
    y0 = coords.state_from_q(equilibrium, case.Omega, q0, qdot0)
    prop = Propagator(model, t[0], y0, rtol, state_scale(equilibrium, case.Omega))
    if history is None:
        Y = prop.run(t)
    else:
        Y = np.empty((len(t), len(y0)))
        Y[0] = y0
        for k in range(1, len(t)):
            if k == 1 or not np.array_equal(history[k - 1], history[k - 2]):
                model.set_torques(history[k - 1, :3], history[k - 1, 3:])
                prop.restart()
            Y[k] = prop.advance(t[k])
    r = nonlinear_outputs(model, equilibrium, np.asarray(t), Y)
    return Response(**{**r.__dict__, "nfev": prop.total_nfev})


def linear_propagator(lm, dt):
    """Exact one-step maps of the linear model over dt: x(t + dt) = Φ x(t) + Γ u (u constant)."""
    A, B = lm.state_matrices()
    n, m = A.shape[0], B.shape[1]
    big = np.zeros((n + m, n + m))
    big[:n, :n], big[:n, n:] = A * dt, B * dt
    E = expm(big)
    return E[:n, :n], E[:n, n:]


def simulate_linear(lm, q0, qdot0, t, torques=None):
    """Exact response of M q'' + C q' + K q = B_u u at times t (constant u = torques (2, 3))."""
    t = np.asarray(t, float)
    u = np.zeros(6) if torques is None else np.asarray(torques, float).ravel()
    X = np.empty((len(t), 18))
    X[0] = np.r_[q0, qdot0]
    maps = {}
    for i in range(1, len(t)):
        dt = round(t[i] - t[i - 1], 12)
        if dt not in maps:
            maps[dt] = linear_propagator(lm, dt)
        Phi, Gam = maps[dt]
        X[i] = Phi @ X[i - 1] + Gam @ u
    return linear_outputs(lm, t, X[:, :9], X[:, 9:])


def linear_outputs(lm, t, q, qdot):
    """Response quantities of the linear model (eqs 72-74 for ω, first-order tensions)."""
    e, Om = lm.equilibrium, lm.case.Omega
    W1, W2 = Om * e.A[:, 2], Om * e.B[:, 2]
    omega1 = W1 + qdot[:, 0:3] + np.cross(W1, q[:, 0:3])       # eq 74
    omega2 = W2 + qdot[:, 6:9] + np.cross(W2, q[:, 6:9])
    return Response(model="linear", t=t, q=q, qdot=qdot,
                    separation=np.linalg.norm(np.asarray(e.R) + q[:, 3:6], axis=1),
                    omega1=omega1, omega2=omega2, tensions=lm.tensions(q, qdot))


PAPER_QUANTITIES = ("distance", "phi1", "phi2", "psi1", "theta1", "theta2", "psi2")
"""What Figs 4-5 plot: distance between the centres, body angles about x and y, and z-axis
angles psi measured from the line through the centres of mass."""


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
        distance = np.linalg.norm(Re) + q[:, 3:6] @ e_hat
        azimuth = q[:, 3:6] @ perp / np.hypot(Re[0], Re[1])
    else:
        distance = response.separation
        R = Re + q[:, 3:6]
        azimuth = np.arctan2(R @ perp, R @ np.r_[e_hat[:2], 0.0] / np.hypot(*e_hat[:2]))
    spin1, spin2 = equilibrium.A[:, 2], equilibrium.B[:, 2]
    return {"distance": distance, "phi1": q[:, 0], "phi2": q[:, 1], "psi1": q[:, 0:3] @ spin1 - azimuth,
            "theta1": q[:, 6], "theta2": q[:, 7], "psi2": q[:, 6:9] @ spin2 - azimuth}


def compare(nonlinear, linear_response, equilibrium):
    """Max and RMS differences, linear minus nonlinear, per paper quantity: dict name -> (max, rms)."""
    a = paper_quantities(nonlinear, equilibrium)
    b = paper_quantities(linear_response, equilibrium)
    return {k: (float(np.abs(b[k] - a[k]).max()), float(np.sqrt(np.mean((b[k] - a[k]) ** 2)))) for k in a}
