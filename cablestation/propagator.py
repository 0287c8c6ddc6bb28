"""Integration of the nonlinear model (eqs 1-15): the one propagator of the library and the FMU.

:class:`Propagator` steps DOP853 (a port of scipy's, :mod:`cablestation.core.kernel`) at its natural
step size, never bounded by the times it is asked for, and reads each requested time off the
step's dense output (order 7). So a co-simulation master's communication step costs only an
interpolation when it is shorter than the solver's step, and the result does not depend on how finely a run is sampled.

The integrator is restarted only where the right-hand side is not smooth:

- where an input changes (:meth:`Propagator.set_input`: torques, winch payout rates, cuts),
  or the state is saved or replaced, from the state at that time;
- at each slack kink of a tension-only cable (l = l0). A step that would cross a kink is
  bounded at its predicted crossing (repeatedly, until a step ends with the cable at l0), and a
  trial step rejected across a kink is retried to just past the kink located on it (so the
  error control does not fight the kink with a cascade of rejected steps); a step that crosses
  anyway is re-integrated from its start to the crossing located on its interpolant. The
  integrator restarts exactly there, and the kink costs no accuracy.

The algorithm (:mod:`cablestation.core.kernel`) runs on one of two paths, with the same steps and
the same results to the bit on the cases tested:
the numpy path (plain Python calling :meth:`cablestation.nonlinear.Model.rhs`) and the compiled
path (the same source compiled by numba with its own statement of the RHS,
:mod:`cablestation.compiled`), used when numba is importable unless the environment variable
``CABLESTATION_NUMBA=0`` or ``Propagator(..., compiled=False)`` asks for the numpy path.
"""

import os
import time
from functools import cached_property
from types import SimpleNamespace

import numpy as np

from . import checks
from . import compiled as loader  # cheap; it reads the kernel's source while the files are there
from .core import kernel
from .errors import InputError, SimulationError
from .nonlinear import SLICES, Model, node_slices

CHUNK_SECONDS = 0.05
"""Wall time of one call of the compiled kernel [s]: a Ctrl-C or a sweep's timeout waits at most
about this long."""

AMPLITUDE_FLOOR = 1e-3
"""Smallest excursion :func:`tolerance_scale` assumes, relative to 1 rad and to |R_e|."""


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
    amplitude times frequency. Each amplitude is floored at AMPLITUDE_FLOOR = 1e-3 of its kind's
    natural size (1 rad, |R_e|): a run starting at rest (driven by inputs only), or a tiny
    perturbation, then gets an absolute accuracy of rtol * 1e-3 of that size instead of one so
    fine that it costs without bound (an instability grown from 1e-7 took 60 times longer with
    a 1e-6 floor).

    Parameters
    ----------
    case : Case
    equilibrium : Equilibrium
    y0 : ndarray, shape (20 + 6n,)
        Initial state (layout of :mod:`cablestation.nonlinear`; n heavy-cable nodes).

    Returns
    -------
    ndarray, shape (20 + 6n,)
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
              np.linalg.norm(d[S.omega1]) / Om, np.linalg.norm(d[S.omega2]) / Om, AMPLITUDE_FLOOR)
    trans = max(np.linalg.norm(d[S.R]), np.linalg.norm(d[S.Rdot]) / w_a, AMPLITUDE_FLOOR * L)
    scale = np.empty(len(y0))
    scale[S.quat1] = scale[S.quat2] = rot / 2          # a quaternion moves by half the angle
    scale[S.omega1] = scale[S.omega2] = rot * Om
    scale[S.R] = trans
    scale[S.Rdot] = trans * w_a
    n = (len(y0) - S.size) // 6
    if n:
        # A heavy cable's node moves with the cable's ends: R's excursion, and the attachments
        # swung by the bodies' rotation θ* on their lever arms; and its rate as R's does (the
        # chain's own axial and string modes are faster, but start small unless kicked, in
        # which case the node's initial deviation says how large).
        X, V = node_slices(n)
        arm = float(np.max(np.linalg.norm(np.vstack([case.a, case.b]), axis=1)))
        dX, dV = d[X].reshape(n, 3), d[V].reshape(n, 3)
        node = max(trans, rot * arm, float(np.max(np.linalg.norm(dX, axis=1))),
                   float(np.max(np.linalg.norm(dV, axis=1))) / w_a)
        scale[X] = node
        scale[V] = node * w_a
    return scale


def compiled_kernel(model, compiled=None):
    """The compiled kernel module for ``model``, or None for the numpy path.

    ``compiled``: None (automatic: numba importable, ``CABLESTATION_NUMBA`` not "0", and the
    model's RHS is :class:`~cablestation.nonlinear.Model`'s own), True (required) or False.
    """
    return _compiled(model, compiled, "kernel")


def compiled_sampler(model, compiled=None):
    """The compiled ``kernel.sample`` that the propagator runs (:func:`cablestation.compiled.sampler`:
    compiled ahead of time where that could be built, so that it starts without importing numba),
    or None for the numpy path; ``compiled`` as in :func:`compiled_kernel`."""
    return _compiled(model, compiled, "sampler")


def _compiled(model, compiled, what):
    if compiled is False or (compiled is None and os.environ.get("CABLESTATION_NUMBA", "") == "0"):
        return None
    if type(model) is not Model:      # a subclass may change the RHS; only Model's is compiled
        if compiled:
            raise InputError(f"compiled: the compiled path has the RHS of Model, not of {type(model).__name__}")
        return None
    try:
        return getattr(loader, what)()
    except (ImportError, OSError):
        if compiled:
            raise
        return None


def chain_params(model):
    """kernel.params' ``chain`` of a model: (m1, m2, M, μ), the bodies' masses (with the cables'
    lumped ends), each cable's segments and node mass (docs/cables.md; M = 1, μ = 0 for a
    massless cable)."""
    ch = model.chains
    if ch is None:
        N = len(model.l0)
        return float(model.case.body1.mass), float(model.case.body2.mass), np.ones(N, int), np.zeros(N)
    return ch.m1, ch.m2, np.asarray(ch.M, int), np.where(ch.M > 1, model.case.cable_mass / ch.M, 0.0)


class Propagator:
    """The nonlinear model's state, advanced in time by DOP853 with slack-kink restarts.

    Parameters
    ----------
    model : nonlinear.Model
        The right-hand side; its external torques are the propagator's input.
    t0 : float
        Start time [s].
    y0 : ndarray, shape (20 + 6n,)
        Start state (layout of :mod:`cablestation.nonlinear`; n heavy-cable nodes).
    rtol : float
        Relative tolerance, in [1e-14, 1e-2].
    scale : ndarray, shape like y0
        atol = rtol * scale (see :func:`tolerance_scale`).
    compiled : bool or None
        The compiled path: None uses it when available (see :func:`compiled_kernel`).

    Attributes
    ----------
    t, y : float, ndarray (20 + 6n,)
        The current point: the last time asked for (or set) and the state there.
    nfev : int
        Evaluations of the right-hand side so far, including those of dropped solvers.
    events : int
        Slack kinks crossed.
    compiled : bool
        Whether the compiled path runs.
    """

    def __init__(self, model, t0, y0, rtol, scale, compiled=None):
        self.model = model
        self.rtol = checks.rtol(rtol)
        size = getattr(model, "size", 20)             # 20 + 6 n with n heavy-cable nodes
        # DOP853's error norm is the RMS over the state's components: a step passes while one
        # component's error is up to sqrt(size) times its share. Dividing both tolerances by
        # sqrt(size) makes rtol what it reads: each component's local error is at most
        # rtol (|y_i| + scale_i).
        self._rtol = max(self.rtol / np.sqrt(size), 100 * np.finfo(float).eps)
        self.atol = self._rtol * np.asarray(scale, float)
        y0 = np.array(y0, dtype=float)
        if y0.shape != (size,) or self.atol.shape != (size,):
            raise InputError(f"y0, scale: expected shape ({size},), got {y0.shape} and {self.atol.shape}")
        if not np.all(np.isfinite(y0)):
            raise SimulationError(f"state at t = {t0:.6g} s: all components must be finite, got {y0.tolist()}")
        # the integrator's state (layout in cablestation.kernel); st[ST_T] is the current time
        self._st = np.zeros(kernel.ST_SIZE)
        self._y = y0                          # the current state, changed in place only (native_advance)
        self.t = t0
        sample = compiled_sampler(model, compiled)
        self.compiled = sample is not None
        self._run = sample if sample is not None else kernel.sample
        m = model
        chain = chain_params(m)
        self._P = kernel.params(m.Omega, m.m, m.tension_only, m.damped, m.I1, m.I2, m.T_ext, m.a, m.b, m.AE, m.l0,
                                m.c, m.l0dot, m.alive, m.t_ref, (m.n, m.tilt, m.anomaly), chain)
        self._M = chain[2]                # segments per cable: one gap l - l0 (and kink) per segment
        # what the kernel's primitives get: the flat parameters (compiled), or the model's RHS
        # with them (numpy path)
        self._args = self._P if self.compiled else SimpleNamespace(rhs=model.rhs, flat=self._P)
        n_segments = int(self._M.sum())
        self._sol, self._sub = np.zeros(kernel.SOL_SIZE), np.zeros(kernel.SOL_SIZE)
        self._sv, self._subv = np.zeros((3, size)), np.zeros((3, size))
        self._K, self._K2 = np.zeros((kernel.N_STAGES_EXTENDED, size)), np.zeros((kernel.N_STAGES_EXTENDED, size))
        self._D = np.zeros((kernel.INTERPOLATOR_POWER + 1, size))   # the last step's interpolant
        self._G = np.zeros((2, n_segments))                         # gaps l - l0 now and a step ago
        self._work = np.zeros((2, size))
        self._work_AB = np.zeros((2, 3, 3))                          # room for state_outputs' A and B
        self._kink_tol = np.zeros(n_segments)
        self._set_kink_tol()

    # ------------------------------------------------------------------ state and inputs
    @property
    def t(self):
        return float(self._st[kernel.ST_T])

    @t.setter
    def t(self, value):
        self._st[kernel.ST_T] = value

    @property
    def y(self):
        return self._y

    @y.setter
    def y(self, value):
        self._y[:] = value

    @property
    def h(self):
        """The step size carried across restarts [s] (None before the first step)."""
        return float(self._st[kernel.ST_H]) or None

    @property
    def events(self):
        return int(self._st[kernel.ST_EVENTS])

    @property
    def nfev(self):
        return int(self._st[kernel.ST_NFEV])

    def _set_torques(self, T):
        self.model.set_torques(T[0], T[1])
        self._P[kernel.P_T1:kernel.P_T1 + 6] = self.model.T_ext.ravel()

    def _set_cables(self, t_ref, l0, l0dot, alive):
        self.model.set_cables(t_ref, l0, l0dot, alive)
        m = self.model
        kernel.set_cables(self._P, m.t_ref, m.l0, m.l0dot, m.alive)
        self._set_kink_tol()

    def _set_kink_tol(self):
        # |l - l0| [m] within which a cable (segment) counts as at its kink: the position
        # accuracy asked for. In place: native_advance's C function holds the array's address.
        self._kink_tol[:] = max(self.rtol, 1e-13) * np.repeat(np.abs(self.model.cables_at(self.t).l0) / self._M,
                                                               self._M)

    @cached_property
    def _k(self):
        """The kernel module of this propagator's path (numba's, on the compiled path: for
        state_outputs and native_advance, which the FMU uses; the loop itself runs _run)."""
        return compiled_kernel(self.model, True) if self.compiled else kernel

    @property
    def l0(self):
        """The cables' unstretched lengths at the current point [m], shape (N,)."""
        return self.model.cables_at(self.t).l0

    @property
    def cut(self):
        """Which cables are cut, shape (N,) bool."""
        return ~self.model.alive

    def set_input(self, T1, T2, l0dot=None, cut=None):
        """The inputs from the current point on; restarts the integrator there if they change.

        Parameters
        ----------
        T1, T2 : array_like, shape (3,)
            External torques on body 1 and body 2, each in its own axes [N m].
        l0dot : array_like, shape (N,), optional
            The winches' payout rates dl0/dt [m/s], held until the next call (unchanged if
            not given). l0 stays continuous: it is taken at the current point and grows
            linearly from there.
        cut : array_like of bool, shape (N,), optional
            Cables cut from now on; a cut cable stays cut (False does not mend it).
        """
        T = np.array([T1, T2], dtype=float)
        if T.shape != (2, 3) or not np.all(np.isfinite(T)):
            raise InputError(f"inputs T1, T2: expected two finite 3-vectors, got {np.asarray(T).tolist()}")
        m, n = self.model, len(self.model.AE)
        rates = m.l0dot
        if l0dot is not None:
            rates = np.array(l0dot, dtype=float)
            if rates.shape != (n,) or not np.all(np.isfinite(rates)):
                raise InputError(f"input l0dot: expected {n} finite payout rates [m/s], got "
                                 f"{np.asarray(l0dot).tolist()}")
        alive = m.alive
        if cut is not None:
            c = np.asarray(cut)
            if c.shape != (n,) or c.dtype != bool:
                raise InputError(f"input cut: expected {n} booleans, got {c.tolist()}")
            alive = m.alive & ~c
        changed = False
        if not np.array_equal(T, m.T_ext):
            self._set_torques(T)
            changed = True
        if not np.array_equal(rates, m.l0dot):
            # rebase l0 at the current point only when a rate changes, so that a constant rate
            # gives the same l0(t) however often the inputs are set
            self._set_cables(self.t, self.l0, rates, alive)
            changed = True
        elif not np.array_equal(alive, m.alive):
            self._set_cables(m.t_ref, m.l0, m.l0dot, alive)
            changed = True
        if changed:
            self.restart()

    def restart(self, t=None, y=None):
        """Drop the integrator's history (keeping its step size) and continue from the current
        point, or from (t, y) if given."""
        if t is not None:
            self.t = float(t)
        if y is not None:
            y = np.array(y, dtype=float)
            if y.shape != self._y.shape or not np.all(np.isfinite(y)):
                raise SimulationError(f"state: expected {self._y.size} finite numbers, got {y.tolist()}")
            self.y = y
        st = self._st
        st[kernel.ST_ALIVE] = st[kernel.ST_SPAN] = st[kernel.ST_GVALID] = 0.0

    def save(self):
        """The propagator's state as a JSON-serialisable dict, for :meth:`restore`.

        The live integrator restarts here too, so that continuing from now and continuing from
        a restored copy take exactly the same steps (bit for bit).
        """
        self.restart()
        m = self.model
        return {"t": self.t, "y": self.y.tolist(), "h": self.h, "T": m.T_ext.tolist(),
                "events": self.events, "t_ref": m.t_ref, "l0": m.l0.tolist(), "l0dot": m.l0dot.tolist(),
                "cut": (~m.alive).tolist()}

    def restore(self, state):
        """Return to a state from :meth:`save`."""
        self._set_torques(np.asarray(state["T"], float))
        self.restart(state["t"], state["y"])
        self._set_cables(state["t_ref"], state["l0"], state["l0dot"], ~np.asarray(state["cut"], bool))
        self._st[kernel.ST_H] = state["h"] or 0.0
        self._st[kernel.ST_EVENTS] = state["events"]

    # ------------------------------------------------------------------ time
    def advance(self, t1):
        """Move the current point to t1 >= t; returns y(t1), shape (20,).

        On failure (SimulationError) the current point stays where it was.
        """
        t1 = float(t1)
        if not t1 >= self.t:
            raise SimulationError(f"cannot go back in time: asked for t = {t1!r} s, the state is at t = {self.t} s")
        if t1 > self.t:
            self.y, self.t = self._sample(np.array([t1]))[0], t1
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

    def _check_lengths(self, t1):
        """SimulationError if a winch would reel a cable in to zero length before t1."""
        m = self.model
        ending = m.alive & (m.l0dot < 0.0) & ~(m.cables_at(t1).l0 > 0.0)
        if np.any(ending):
            k = int(np.flatnonzero(ending)[0])
            t_zero = m.t_ref - m.l0[k] / m.l0dot[k]
            raise SimulationError(f"cable {k + 1}: its winch reels it in to zero unstretched length at "
                                  f"t = {t_zero:.6g} s (payout rate {m.l0dot[k]:.6g} m/s); stop or reverse it sooner")

    def _sample(self, t_eval):
        """States at the increasing times t_eval >= t, stepping as far as needed."""
        t_eval = np.ascontiguousarray(t_eval, dtype=float)
        out = np.empty((len(t_eval), self._y.size))
        i = 0
        while i < len(t_eval) and t_eval[i] == self.t:
            out[i] = self.y
            i += 1
        if i == len(t_eval):
            return out
        self._check_lengths(t_eval[-1])
        try:
            if not self.compiled:      # plain Python: signals and async exceptions get through anyway
                _, status = self._run(*self._kernel_args(t_eval, i, out))
            else:
                status = self._sample_in_chunks(t_eval, i, out)
        except BaseException:          # interrupted (Ctrl-C, a timeout): back to the current point
            self.restart()
            raise
        if status != kernel.OK:
            raise self.failure(status)
        return out

    def _sample_in_chunks(self, t_eval, i, out):
        """kernel.sample on the compiled path in calls of about CHUNK_SECONDS of work each.

        Compiled code holds the interpreter: a SIGINT (Ctrl-C) or a sweep's point timeout
        (an exception raised asynchronously in the thread) waits until it returns. Between
        calls they are honoured. Each call covers a span of the run's time sized from the
        last call's wall time; a span without a requested time ends at a time sampled only
        to bound the work (the steps do not depend on the times asked for, so the results
        are the same to the bit). Returns the kernel's status.
        """
        stop, scratch = np.zeros(1), np.zeros((1, self._y.size))
        h = self.h
        span = (t_eval[-1] - self.t) / 1000 if h is None else 20 * h
        n, reached = len(t_eval), self.t
        while i < n:
            t_stop = min(max(reached + span, np.nextafter(reached, np.inf)), t_eval[-1])
            j = int(np.searchsorted(t_eval, t_stop, side="right"))
            start = time.perf_counter()
            if j > i:
                i, status = self._run(*self._kernel_args(t_eval[:j], i, out[:j]))
                reached = t_eval[j - 1]
            else:
                stop[0] = reached = t_stop
                _, status = self._run(*self._kernel_args(stop, 0, scratch))
            if status != kernel.OK:
                return status
            span *= min(8.0, max(0.25, CHUNK_SECONDS / max(time.perf_counter() - start, 1e-6)))
        return kernel.OK

    def _kernel_args(self, t_eval, i, out):
        """The arguments of kernel.sample filling out[i:] at t_eval[i:] from the current point."""
        return (t_eval, i, out, self.y, self._st, self._sol, self._sv, self._K, self._D, self._G, self._sub,
                self._subv, self._K2, self._work, self._kink_tol, self._rtol, self.atol, self._args,
                bool(self.model.tension_only))

    def failure(self, status, t1=None):
        """After kernel.sample returned ``status`` (not OK) on its way to t1: back to the last
        good point, which is untouched, and the SimulationError that says why (a winch reeling
        a cable in to zero length before t1, which :meth:`advance` checks before it steps and
        a caller of :meth:`native_advance` does not)."""
        self.restart()
        if t1 is not None:
            try:
                self._check_lengths(t1)
            except SimulationError as exc:
                return exc
        reason = ("the step size fell below the spacing of floating-point numbers" if status == kernel.FAIL_STEP
                  else "the state became non-finite (a cable of zero length?)")
        return SimulationError(f"integration failed at t = {self._st[kernel.ST_FAIL_T]:.6g} s: {reason}")

    # ------------------------------------------------------------------ outputs, and the C-callable step
    def state_outputs(self, E, out):
        """out = kernel.state_outputs of the current state (E: kernel.equilibrium_params), on
        this propagator's path."""
        if self.compiled:
            self._k.state_outputs(self.t, self.y, self._P, E, out, self._work_AB)
        else:       # on plain floats: numpy's scalars cost more than the arithmetic
            values = [0.0] * len(out)
            kernel.state_outputs(self.t, self.y.tolist(), self._P.tolist(), np.asarray(E, float).tolist(), values,
                                 self._work_AB)
            out[:] = values
        return out

    def native_advance(self, E, out):
        """The compiled path's :meth:`advance` followed by :meth:`state_outputs` (E, out), as a C
        function ``int64 f(void **arrays, double *scalars, double t1)`` for a caller without
        Python (the FMU's native layer); None on the numpy path. See
        :func:`cablestation.compiled.advance_function` for its return codes.

        Returns a namespace with ``address`` (of the function), ``arrays`` and ``scalars``
        (numpy arrays whose data pointers are its first two arguments); the arrays it works on
        belong to this propagator (kept alive by it), so the function is valid while the
        propagator is, and :meth:`restore`, :meth:`restart` and :meth:`set_input` keep it so.
        """
        if not self.compiled:
            return None
        t_eval, row = np.zeros(1), np.zeros((1, len(self.y)))
        args = self._kernel_args(t_eval, 0, row)
        f, arrays, scalars = loader.advance_function(args, [self._st[kernel.ST_T:kernel.ST_T + 1], self._y, self._P,
                                                            E, out, self._work_AB])
        return SimpleNamespace(address=f.address, arrays=arrays, scalars=scalars, keep=(t_eval, row, E, out))
