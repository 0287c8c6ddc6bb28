"""Integration of the nonlinear model (eqs 1-15): the one propagator of the library and the FMU.

:class:`Propagator` steps scipy's DOP853 at its natural step size, never bounded by the times
it is asked for, and reads each requested time off the step's dense output (order 7). So a
co-simulation master's communication step costs only an interpolation when it is shorter than
the solver's step, and the result does not depend on how finely a run is sampled.

The integrator is restarted only where the right-hand side is not smooth:

- where an input changes (:meth:`Propagator.set_input`), or the state is saved or replaced,
  from the state at that time;
- at each slack kink of a tension-only cable (l = l0). A step that would cross a kink is first
  bounded at its predicted crossing (so the error control does not fight the kink with a
  cascade of rejected steps); a step that crosses anyway is re-integrated from its start to
  the crossing located on its interpolant. Either way the integrator restarts exactly there,
  and the kink costs no accuracy.
"""

import numpy as np
from scipy.integrate import DOP853
from scipy.optimize import brentq

from .errors import CaseError, SimulationError
from .nonlinear import SLICES


def check_tolerance(rtol):
    """rtol must be a finite number in [1e-14, 1e-2]; raises CaseError naming the field."""
    if not (isinstance(rtol, (int, float)) and np.isfinite(rtol) and 1e-14 <= rtol <= 1e-2):
        raise CaseError([f"rtol: must be a number between 1e-14 and 1e-2, got {rtol!r}"])
    return float(rtol)


def tolerance_scale(case, equilibrium, y0):
    """Size of each state component's excursion about steady spin, for atol = rtol * scale.

    Each component's absolute tolerance follows the perturbation it actually carries, not the
    size of the steady-spin state: Ṙ in the spin frame is the translational perturbation's rate
    (for Case I ~0.07 m/s, where Ω|R| = 6.1 m/s), and the x, y body rates and small quaternion
    components are the rotational perturbation's. Large components (|R|, the spin rate, the
    attitude quaternion's large parts) are held by rtol |y| anyway.

    The excursions are estimated from the initial deviation y0 - y_e: a rotation amplitude
    θ* = max(|δ angles|, |δ rates| / Ω) and a translation amplitude r* = max(|δR|, |δṘ| / ω_a),
    where ω_a = sqrt(k_axial / m) is the axial stretch frequency (eqs 8, 13). Rates scale as
    amplitude times frequency. Each amplitude is floored at 1e-6 of its kind's natural size (1 rad,
    |R_e|), so a run starting at rest (driven by inputs only) keeps a sensible atol; a floor
    too small only costs steps, never accuracy.

    Parameters
    ----------
    case : Case
    equilibrium : Equilibrium
    y0 : ndarray, shape (20,)
        Initial state (layout of :mod:`cablestation.nonlinear`).

    Returns
    -------
    ndarray, shape (20,)
    """
    from . import cables
    from .coords import state_from_q

    S = SLICES
    y0 = np.asarray(y0, float)
    ye = state_from_q(equilibrium, case.Omega, np.zeros(9), np.zeros(9))
    L = equilibrium.separation
    Om = max(abs(case.Omega), 1e-12)
    l = cables.vectors(cables.stack(case.a, case.b), np.vstack([equilibrium.A, equilibrium.B]), equilibrium.R)
    along = (l @ (equilibrium.R / L)) / np.linalg.norm(l, axis=1)
    taut = np.isin(np.arange(case.N), equilibrium.slack, invert=True)
    w_a = np.sqrt(max(float(np.sum(case.k * taut * along**2)), 1e-300) / case.m)
    d = y0 - ye

    def angle(q, qe):             # 2 |δq| is the rotation angle to first order; q ~ -q
        return 2.0 * min(np.linalg.norm(q - qe), np.linalg.norm(q + qe))

    rot = max(angle(y0[S.quat1], ye[S.quat1]), angle(y0[S.quat2], ye[S.quat2]),
              np.linalg.norm(d[S.omega1]) / Om, np.linalg.norm(d[S.omega2]) / Om, 1e-6)
    trans = max(np.linalg.norm(d[S.R]), np.linalg.norm(d[S.Rdot]) / w_a, 1e-6 * L)
    scale = np.empty(20)
    scale[S.quat1] = scale[S.quat2] = rot / 2          # a quaternion moves by half the angle
    scale[S.omega1] = scale[S.omega2] = rot * Om
    scale[S.R] = trans
    scale[S.Rdot] = trans * w_a
    return scale


class Propagator:
    """The nonlinear model's state, advanced in time by DOP853 with slack-kink restarts.

    Parameters
    ----------
    model : nonlinear.Model
        The right-hand side; its external torques are the propagator's input.
    t0 : float
        Start time [s].
    y0 : ndarray, shape (20,)
        Start state (layout of :mod:`cablestation.nonlinear`).
    rtol : float
        Relative tolerance, in [1e-14, 1e-2].
    scale : ndarray, shape (20,)
        atol = rtol * scale (see :func:`tolerance_scale`).

    Attributes
    ----------
    t, y : float, ndarray (20,)
        The current point: the last time asked for (or set) and the state there.
    nfev : int
        Evaluations of the right-hand side so far, including those of dropped solvers.
    events : int
        Slack kinks crossed.
    """

    def __init__(self, model, t0, y0, rtol, scale):
        self.model = model
        self.rtol = check_tolerance(rtol)
        # DOP853's error norm is the RMS over the 20 components: a step passes while one
        # component's error is up to sqrt(20) times its share. Dividing both tolerances by
        # sqrt(20) makes rtol what it reads: each component's local error is at most
        # rtol (|y_i| + scale_i).
        self._rtol = max(self.rtol / np.sqrt(20), 100 * np.finfo(float).eps)
        self.atol = self._rtol * np.asarray(scale, float)
        y0 = np.array(y0, dtype=float)
        if y0.shape != (20,) or self.atol.shape != (20,):
            raise CaseError([f"y0, scale: expected shape (20,), got {y0.shape} and {self.atol.shape}"])
        if not np.all(np.isfinite(y0)):
            raise SimulationError(f"state at t = {t0:.6g} s: all components must be finite, got {y0.tolist()}")
        self.t, self.y = float(t0), y0
        self.h = None                 # step size, carried across restarts
        self.events = 0
        self._nfev_done = 0           # evaluations of solvers already dropped
        self._solver = None           # DOP853 whose (t, y) is at or ahead of the current point
        self._step_span = None        # (t_old, t_new, dense) of the solver's last step
        self._g = None                # l - l0 of every cable at the solver's t (tension-only)
        self._g_prev = None           # (t, g) at the previous step's start, for the kink prediction
        self._kink_bound = None       # the solver's t_bound when it was bounded at a predicted kink
        self._bounds_in_a_row = 0

    # ------------------------------------------------------------------ state and inputs
    def set_input(self, T1, T2):
        """External torques on body 1 and body 2 (each in its own axes) [N m] from the current
        point on; restarts the integrator there if they change."""
        T = np.array([T1, T2], dtype=float)
        if T.shape != (2, 3) or not np.all(np.isfinite(T)):
            raise SimulationError(f"inputs T1, T2: expected two finite 3-vectors, got {np.asarray(T).tolist()}")
        if not np.array_equal(T, self.model.T_ext):
            self.model.set_torques(T[0], T[1])
            self.restart()

    def restart(self, t=None, y=None):
        """Drop the integrator's history (keeping its step size) and continue from the current
        point, or from (t, y) if given."""
        if t is not None:
            self.t = float(t)
        if y is not None:
            y = np.array(y, dtype=float)
            if y.shape != (20,) or not np.all(np.isfinite(y)):
                raise SimulationError(f"state: expected 20 finite numbers, got {y.tolist()}")
            self.y = y
        self._drop_solver()
        self._g = None

    def save(self):
        """The propagator's state as a JSON-serialisable dict, for :meth:`restore`.

        The live integrator restarts here too, so that continuing from now and continuing from
        a restored copy take exactly the same steps (bit for bit).
        """
        self.restart()
        return {"t": self.t, "y": self.y.tolist(), "h": self.h, "T": self.model.T_ext.tolist(),
                "events": self.events}

    def restore(self, state):
        """Return to a state from :meth:`save`."""
        self.model.set_torques(*np.asarray(state["T"], float))
        self.restart(state["t"], state["y"])
        self.h = state["h"]
        self.events = state["events"]

    @property
    def nfev(self):
        return self._nfev_done + (self._solver.nfev if self._solver is not None else 0)

    # ------------------------------------------------------------------ time
    def advance(self, t1):
        """Move the current point to t1 >= t; returns y(t1), shape (20,).

        On failure (SimulationError) the current point stays where it was.
        """
        t1 = float(t1)
        if not t1 >= self.t:
            raise SimulationError(f"cannot go back in time: asked for t = {t1!r} s, the state is at t = {self.t} s")
        if t1 > self.t:
            self.y = self._sample(np.array([t1]))[0]
            self.t = t1
        return self.y.copy()

    def run(self, t_eval):
        """States at the increasing times t_eval (t_eval[0] >= t), shape (n, 20); the current
        point moves to t_eval[-1]. On failure it stays where it was."""
        t_eval = np.asarray(t_eval, float)
        if t_eval.ndim != 1 or len(t_eval) == 0 or t_eval[0] < self.t or np.any(np.diff(t_eval) < 0):
            raise SimulationError(f"t_eval: expected increasing times from t = {self.t} s on")
        Y = self._sample(t_eval)
        self.t, self.y = float(t_eval[-1]), Y[-1].copy()
        return Y

    def _sample(self, t_eval):
        """States at the increasing times t_eval >= t, stepping as far as needed."""
        out = np.empty((len(t_eval), 20))
        i = 0
        while i < len(t_eval) and t_eval[i] == self.t:
            out[i] = self.y
            i += 1
        try:
            if self._solver is None:
                self._new_solver()
            while i < len(t_eval):
                if self._step_span is not None and self._step_span[0] < t_eval[i] <= self._step_span[1]:
                    t_old, t_new, dense = self._step_span
                    j = np.searchsorted(t_eval, t_new, side="right")
                    out[i:j] = dense(t_eval[i:j]).T
                    i = j
                else:
                    self._step()
        except SimulationError:
            self._drop_solver()       # back to the last good point, which is untouched
            self._g = None
            raise
        return out

    # ------------------------------------------------------------------ stepping
    def _new_solver(self, t=None, y=None, t_bound=np.inf):
        """A fresh DOP853 from (t, y), default the current point, with the step size kept."""
        self._drop_solver()
        t = self.t if t is None else t
        y = self.y if y is None else y
        first = min(self.h, t_bound - t) if self.h else None
        self._solver = DOP853(self.model.rhs, t, y, t_bound, rtol=self._rtol, atol=self.atol, first_step=first)
        self._kink_bound = t_bound if np.isfinite(t_bound) else None
        if self.model.tension_only and self._g is None:
            self._g = self._gap(y)
            self._g_prev = None

    def _drop_solver(self):
        if self._solver is not None:
            self._nfev_done += self._solver.nfev
        self._solver = None
        self._step_span = None

    def _gap(self, y):
        """l_i - l0_i of every cable (the slack events), shape (N,)."""
        return self.model.cable_forces(y)[2] - self.model.l0

    def _step(self):
        """One accepted step of the solver; sets _step_span = (t_old, t_new, dense output)."""
        s = self._solver
        if s.status == "finished":           # at the bound of a predicted kink
            self._from_bound(s.t, s.y.copy())
            s = self._solver
        t_old, y_old = s.t, s.y.copy()
        message = s.step()
        if s.status == "failed" or not np.all(np.isfinite(s.y)):
            raise SimulationError(f"integration failed at t = {t_old:.6g} s: "
                                  f"{message or 'the state became non-finite (a cable of zero length?)'}")
        if s.status == "running":            # a step clipped at a bound says little of the step size
            self.h = s.h_abs
        if not self.model.tension_only:
            self._step_span = (t_old, s.t, s.dense_output())
            return
        g_new = self._gap(s.y)
        crossed = np.flatnonzero(np.sign(g_new) * np.sign(self._g) < 0)
        if crossed.size:
            self._cross(t_old, y_old, s, crossed)
            return
        self._g_prev, self._g = (t_old, self._g), g_new
        self._step_span = (t_old, s.t, s.dense_output())
        if self._kink_bound is None:
            self._bounds_in_a_row = 0
            t_c = self._predicted_kink(s.t, s.h_abs)
            if t_c is not None:
                span = self._step_span
                self._new_solver(s.t, s.y.copy(), t_bound=t_c)
                self._step_span = span

    def _cross(self, t_old, y_old, s, crossed):
        """A cable went slack or taut inside the last step: find the first kink on the
        interpolant, integrate from the step's start to exactly there (an interpolated state
        would carry the interpolant's error across the kink), and restart there."""
        dense = s.dense_output()
        t_k = min(brentq(lambda tt, i=i: self._gap(dense(tt))[i], t_old, s.t, xtol=1e-14, rtol=1e-15)
                  for i in crossed)
        y_k = y_old
        if t_k > t_old:
            sub = DOP853(self.model.rhs, t_old, y_old, t_k, rtol=self._rtol, atol=self.atol,
                         first_step=t_k - t_old)
            while sub.status == "running":
                message = sub.step()
                if sub.status == "failed" or not np.all(np.isfinite(sub.y)):
                    self._nfev_done += sub.nfev
                    raise SimulationError(f"integration failed at t = {sub.t:.6g} s: {message}")
            self._nfev_done += sub.nfev
            y_k = sub.y
        self._at_kink(t_k, y_k, self._gap(y_k))
        self._step_span = (t_old, t_k, dense)   # (t_old, t_k] is smooth: sampled on the interpolant

    def _at_kink(self, t_k, y_k, g):
        """Restart at a slack kink. The cables at l0 there count as sign 0 from now on, so the
        same root is not found again."""
        g[np.abs(g) <= self._kink_tol] = 0.0
        self.events += 1
        self._g = g
        self._new_solver(t_k, y_k)
        self._g_prev = None

    @property
    def _kink_tol(self):
        """|l - l0| [m] within which a cable counts as at its kink: the position accuracy asked for."""
        return max(self.rtol, 1e-13) * self.model.l0

    def _from_bound(self, t_b, y_b):
        """The solver stopped at a predicted kink: restart there if a cable is at l0, else
        predict again from the last step (the secant converges fast) or go on unbounded."""
        if np.any(np.abs(self._g) <= self._kink_tol):
            self._at_kink(t_b, y_b, self._g.copy())
            return
        self._bounds_in_a_row += 1
        t_c = self._predicted_kink(t_b, self.h) if self._bounds_in_a_row <= 6 else None
        self._new_solver(t_b, y_b, t_bound=np.inf if t_c is None else t_c)

    def _predicted_kink(self, t_b, h):
        """The time a cable heading for its kink reaches it, by the secant through the gaps at
        the last step's ends, if that is within the next step (else None). The solver is then
        bounded there: a step straddling the kink would be rejected over and over by the error
        control."""
        if self._g_prev is None:
            return None
        (t_a, g_a), g_b = self._g_prev, self._g
        closing = (g_a * g_b > 0) & (np.abs(g_b) < np.abs(g_a))
        if not closing.any():
            return None
        t_c = t_b + float(np.min((t_b - t_a) * g_b[closing] / (g_a[closing] - g_b[closing])))
        return t_c if t_c < t_b + 1.5 * h else None
