"""The nonlinear equations of motion (eqs 1-15) in the spin frame, and their invariants.

State layout (20 numbers), defined once in :data:`SLICES` (slice a state as ``y[SLICES.R]``,
a stack of states as ``Y[:, SLICES.R]``):

==========  =====  ===============================================================
name        size   meaning
==========  =====  ===============================================================
``quat1``   4      quaternion of body 1's attitude, A = quat_to_A(quat1) (eq 9)
``omega1``  3      absolute angular velocity of body 1, body-1 axes [rad/s]
``R``       3      position of body 2's centre relative to body 1's, spin frame [m]
``Rdot``    3      dR/dt as seen in the spin frame [m/s]
``quat2``   4      quaternion of body 2's attitude, B = quat_to_A(quat2) (eq 10)
``omega2``  3      absolute angular velocity of body 2, body-2 axes [rad/s]
==========  =====  ===============================================================

Quaternions integrate the attitudes without Euler-angle singularities; the RHS divides by
|q|² so the attitude matrices stay orthogonal whatever the integrator does to |q|.

With heavy cables (docs/cables.md, :mod:`cablestation.chains`) the state goes on with the n
interior nodes: their positions x (3n, node by node, cable by cable, spin frame about the
system's centre of mass) then their velocities ẋ (3n): :func:`node_slices`.
"""

from typing import NamedTuple

import numpy as np

from . import cables
from . import chains as lumped
from .core import orbit as gg
from .rotations import quat_rows, quat_to_A


class StateLayout(NamedTuple):
    """Where each part of the nonlinear state sits (see the module's table); ``size`` = 20."""

    quat1: slice = slice(0, 4)
    omega1: slice = slice(4, 7)
    R: slice = slice(7, 10)
    Rdot: slice = slice(10, 13)
    quat2: slice = slice(13, 17)
    omega2: slice = slice(17, 20)
    size: int = 20


SLICES = StateLayout()
"""The state layout by name: ``y[SLICES.R]``, ``Y[:, SLICES.omega1]``."""
NSTATE = SLICES.size


def node_slices(n):
    """Where n nodes' positions and velocities sit in the state: (slice x, slice ẋ), 3n each."""
    return slice(NSTATE, NSTATE + 3 * n), slice(NSTATE + 3 * n, NSTATE + 6 * n)
_ONES3 = np.ones(3)
SCALAR_MAX_CABLES = 12
"""Up to this many cables the RHS runs cable by cable on floats (see benchmarks/bench_core.py)."""


def _quat_rate(q, w):
    """dq/dt = ½ q ⊗ (0, w) for a body rotating at w (body axes) relative to the spin frame."""
    q0, q1, q2, q3 = q
    w1, w2, w3 = w
    return [0.5 * (-q1 * w1 - q2 * w2 - q3 * w3), 0.5 * (q0 * w1 + q2 * w3 - q3 * w2),
            0.5 * (q0 * w2 + q3 * w1 - q1 * w3), 0.5 * (q0 * w3 + q1 * w2 - q2 * w1)]


def _euler(I, Iinv, w, T):
    """ω̇ = I⁻¹ (T - ω × I ω) (eqs 1, 2), on 3-lists and nested 3x3 lists of floats.

    Plain floats: for 3-vectors, numpy's per-call overhead costs more than the arithmetic.
    """
    w1, w2, w3 = w
    h1 = I[0][0] * w1 + I[0][1] * w2 + I[0][2] * w3
    h2 = I[1][0] * w1 + I[1][1] * w2 + I[1][2] * w3
    h3 = I[2][0] * w1 + I[2][1] * w2 + I[2][2] * w3
    g1 = T[0] - (w2 * h3 - w3 * h2)
    g2 = T[1] - (w3 * h1 - w1 * h3)
    g3 = T[2] - (w1 * h2 - w2 * h1)
    return [r[0] * g1 + r[1] * g2 + r[2] * g3 for r in Iinv]


class Cables(NamedTuple):
    """The winch and cut inputs of the cables at some times: unstretched lengths ``l0`` [m],
    payout rates ``l0dot`` [m/s] and ``alive`` (False once cut), each (N,) or (n, N)."""

    l0: np.ndarray
    l0dot: np.ndarray
    alive: np.ndarray


class Model:
    """Right-hand side of the nonlinear equations for one case, with its constants cached.

    ``rhs(t, y)`` implements eqs 1, 2 (Euler's equations with the cable torques of eqs 11-12),
    eq 8 (relative translation in the spin frame) and eqs 13-15 (cable forces), plus the
    quaternion kinematics. External torques ``T_ext`` (body axes, shape (2, 3)) are held in the
    model; set them with :meth:`set_torques` between integrations.

    The winches and cuts (docs/winches.md) are held likewise, set with :meth:`set_cables`:
    cable i's unstretched length is l0_i(t) = l0_i + l0dot_i (t - t_ref), its tension
    AE_i (L_i - l0_i(t)) / l0_i(t) + c_i (dL_i/dt - l0dot_i) (eq 13 with AE fixed), and a cable
    not ``alive`` (cut) carries nothing.

    On a circular orbit (``orbit``, a :class:`cablestation.case.Orbit`; default the case's, None
    for none) the gravity gradient acts (docs/orbit.md, :mod:`cablestation.core.orbit`): the force
    μ n² (3 (ô·R) ô - R) on R and the torques 3 n² ô_i × (I_i ô_i) on the bodies. Its rate n,
    tilt β and anomaly u0 are the attributes ``n``, ``tilt``, ``anomaly`` (zeros without an orbit).
    """

    def __init__(self, case, scalar=None, orbit=None):
        self.case = case
        self.a, self.b = case.a, case.b
        self.ab = cables.stack(case.a, case.b)
        self.AE, self.c = case.AE, case.damping
        self.damped = bool(np.any(case.damping > 0))
        self.tension_only = case.tension_only
        self.I1, self.I2 = case.body1.inertia, case.body2.inertia
        self._I = [self.I1.tolist(), self.I2.tolist()]
        self._I_flat = [self.I1.ravel().tolist(), self.I2.ravel().tolist()]
        self.orbit = case.orbit if orbit is None else orbit
        o = self.orbit
        self.n, self.tilt, self.anomaly = (0.0, 0.0, 0.0) if o is None else (float(o.rate), float(o.tilt),
                                                                              float(o.anomaly))
        self._Iinv = [np.linalg.inv(self.I1).tolist(), np.linalg.inv(self.I2).tolist()]
        self.Omega = float(case.Omega)
        self.m = case.m
        self.set_torques(np.zeros(3), np.zeros(3))
        # Few cables: the cable-by-cable float formulation beats numpy's per-call overhead.
        self._scalar = case.N <= SCALAR_MAX_CABLES if scalar is None else scalar
        self.chains = lumped.chains(case)
        self.size = NSTATE + (0 if self.chains is None else 6 * self.chains.n)
        if self.chains is not None:
            self._scalar = False
            self.X, self.V = node_slices(self.chains.n)
        self.set_cables(0.0, case.l0, np.zeros(case.N), np.ones(case.N, bool))

    def set_torques(self, T1, T2):
        """External torques on body 1 and body 2, each in its own axes [N m]."""
        self.T_ext = np.array([T1, T2], dtype=float)
        self._T_ext = self.T_ext.tolist()

    def set_cables(self, t_ref, l0, l0dot, alive):
        """The winch and cut inputs from t_ref [s] on: l0 (N,) [m] the unstretched lengths at
        t_ref, l0dot (N,) [m/s] the payout rates, alive (N,) False for a cut cable."""
        self.t_ref = float(t_ref)
        self.l0 = np.array(l0, dtype=float)
        self.l0dot = np.array(l0dot, dtype=float)
        self.alive = np.array(alive, dtype=bool)
        if self.chains is not None:
            self._segments = lumped.segment_laws(self.chains, self.AE, self.l0, self.l0dot, self.c, self.alive)
        self._table = (cables.scalar_table(self.a, self.b, self.AE, self.l0, self.l0dot, self.c, self.alive)
                       if self._scalar else None)

    def cables_at(self, t):
        """The cable inputs at times t (scalar or (n,)) [s]: :class:`Cables` of shape (N,) or (n, N)."""
        tau = np.asarray(t, float)[..., None] - self.t_ref
        l0 = self.l0 + self.l0dot * tau
        return Cables(l0, np.broadcast_to(self.l0dot, l0.shape), np.broadcast_to(self.alive, l0.shape))

    def cable_forces(self, y, s=None, t=None):
        """Everything about the cables at one state y (20,) at time t (default t_ref): AB = [A; B]
        (6, 3), cable vectors l (N, 3) [m], lengths L (N,) [m], tensions t (N,) [N] and forces
        F = t l / L (N, 3) [N] (eqs 13-15); ``s`` = y.tolist() if the caller has it. For many
        states, see :meth:`cable_tensions`."""
        if s is None:
            s = y.tolist()
        l0 = self.l0 if t is None else self.l0 + self.l0dot * (t - self.t_ref)
        AB = np.array(quat_rows(s[SLICES.quat1]) + quat_rows(s[SLICES.quat2]))
        l = cables.vectors(self.ab, AB, y[SLICES.R])                  # eq 15
        # A zero length gives NaN here; the integration driver checks every result it returns.
        L = np.sqrt((l * l) @ _ONES3)
        Ldot = None
        if self.damped:
            Om = self.Omega
            W = np.vstack([skew_T(y[SLICES.omega1] - Om * AB[0:3, 2]) @ AB[0:3],
                           skew_T(y[SLICES.omega2] - Om * AB[3:6, 2]) @ AB[3:6]])
            Ldot = np.einsum("ij,ij->i", l, y[SLICES.Rdot] + self.ab @ W) / L
        t = cables.tensions(self.AE, l0, L, self.tension_only, self.c, Ldot, self.l0dot, self.alive)
        return AB, l, L, t, l * (t / L)[:, None]

    def rhs(self, t, y):
        """dy/dt at time t (s) and state y, shape (size,)."""
        if self.chains is not None:
            return self._rhs_chains(t, y)
        s = y.tolist()
        Om, m = self.Omega, self.m
        w1, w2 = s[SLICES.omega1], s[SLICES.omega2]
        if self._table is not None:
            A, B = quat_rows(s[SLICES.quat1]), quat_rows(s[SLICES.quat2])
            Az, Bz = [A[0][2], A[1][2], A[2][2]], [B[0][2], B[1][2], B[2][2]]
        else:
            AB, l, L, tension, F = self.cable_forces(y, s, t)
            Az, Bz = AB[0:3, 2].tolist(), AB[3:6, 2].tolist()
        w1r = [w1[0] - Om * Az[0], w1[1] - Om * Az[1], w1[2] - Om * Az[2]]
        w2r = [w2[0] - Om * Bz[0], w2[1] - Om * Bz[1], w2[2] - Om * Bz[2]]
        if self._table is not None:
            (F1, F2, F3), T1, T2 = cables.resultants_scalar(
                self._table, A, B, s[SLICES.R], self.tension_only, (s[SLICES.Rdot], w1r, w2r) if self.damped else None,
                float(t) - self.t_ref)
        else:
            (F1, F2, F3), T1, T2 = cables.resultants(self.ab, AB, F)
        if self.n != 0.0:                                            # on an orbit (docs/orbit.md)
            if self._table is None:
                A, B = AB[0:3].tolist(), AB[3:6].tolist()
            gx, gy, gz, G1, G2 = self._gravity_gradient(t, s[SLICES.R], A, B)
            F1, F2, F3 = F1 - gx, F2 - gy, F3 - gz
            T1 = [T1[0] + G1[0], T1[1] + G1[1], T1[2] + G1[2]]
            T2 = [T2[0] + G2[0], T2[1] + G2[1], T2[2] + G2[2]]
        Te1, Te2 = self._T_ext
        x, yy, _ = s[SLICES.R]
        vx, vy, vz = s[SLICES.Rdot]
        return np.array(
            _quat_rate(s[SLICES.quat1], w1r)
            + _euler(self._I[0], self._Iinv[0], w1, [T1[0] + Te1[0], T1[1] + Te1[1], T1[2] + Te1[2]])
            + [vx, vy, vz,
               2.0 * Om * vy + Om * Om * x - F1 / m,                    # eq 8
               -2.0 * Om * vx + Om * Om * yy - F2 / m,
               -F3 / m]
            + _quat_rate(s[SLICES.quat2], w2r)
            + _euler(self._I[1], self._Iinv[1], w2, [T2[0] + Te2[0], T2[1] + Te2[1], T2[2] + Te2[2]]))

    def chain_forces(self, t, y):
        """Everything about the segments at one state of a heavy-cable model (docs/cables.md):
        A, B, the points P (2N + n, 3), segment vectors l (S, 3), lengths L (S,), tensions (S,)
        and the forces on the points f (2N + n, 3)."""
        ch = self.chains
        A, B = quat_to_A(y[SLICES.quat1]), quat_to_A(y[SLICES.quat2])
        X = y[self.X].reshape(ch.n, 3)
        P = lumped.points(ch, self.a, self.b, A, B, y[SLICES.R], X)
        l = P[ch.to] - P[ch.frm]
        L = np.sqrt(np.sum(l * l, axis=1))
        AE, l0, l0dot, c, alive = self._segments
        l0 = l0 + l0dot * (t - self.t_ref)
        Ldot = None
        if self.damped:
            Om = self.Omega
            Vp = lumped.point_velocities(ch, self.a, self.b, A, B, y[SLICES.Rdot], y[self.V].reshape(ch.n, 3),
                                         y[SLICES.omega1] - Om * A[:, 2], y[SLICES.omega2] - Om * B[:, 2])
            Ldot = np.sum(l * (Vp[ch.to] - Vp[ch.frm]), axis=1) / L
        tn = cables.tensions(AE, l0, L, self.tension_only, c, Ldot, l0dot, alive)
        return A, B, P, l, L, tn, lumped.point_forces(ch, P, l * (tn / L)[:, None])

    def _rhs_chains(self, t, y):
        """dy/dt with heavy cables: eqs 1, 2 with the end segments' torques, R̈ = Ω-terms +
        F2/m2 - F1/m1 and ẍ_j = Ω-terms + f_j/μ_j (docs/cables.md)."""
        ch, N, Om = self.chains, self.case.N, self.Omega
        A, B, P, _, _, _, f = self.chain_forces(t, y)
        F1, F2 = f[:N].sum(axis=0), f[N:2 * N].sum(axis=0)
        T1 = np.cross(self.a, f[:N] @ A.T).sum(axis=0)                 # eq 11: a × A f
        T2 = np.cross(self.b, f[N:2 * N] @ B.T).sum(axis=0)            # eq 12: b × B f (f on body 2)
        X = y[self.X].reshape(ch.n, 3)
        acc_R = F2 / ch.m2 - F1 / ch.m1
        acc_X = f[2 * N:] / ch.mu[:, None]
        if self.n != 0.0:                                            # on an orbit (docs/orbit.md)
            A_, B_ = A.tolist(), B.tolist()
            gx, gy, gz, G1, G2 = self._gravity_gradient(t, y[SLICES.R].tolist(), A_, B_)
            acc_R = acc_R + np.array([gx, gy, gz]) / self.m
            o = gg.vertical_spin(float(t), self.n, self.tilt, self.anomaly, Om)
            acc_X = acc_X + np.array([gg.relative_force(1.0, self.n, *o, *x) for x in X.tolist()])
            T1, T2 = T1 + G1, T2 + G2
        Te1, Te2 = self._T_ext
        w1, w2 = y[SLICES.omega1].tolist(), y[SLICES.omega2].tolist()
        w1r = [w1[k] - Om * A[k, 2] for k in range(3)]
        w2r = [w2[k] - Om * B[k, 2] for k in range(3)]
        V = y[self.V].reshape(ch.n, 3)
        out = np.empty(self.size)
        out[SLICES.quat1] = _quat_rate(y[SLICES.quat1], w1r)
        out[SLICES.omega1] = _euler(self._I[0], self._Iinv[0], w1, (T1 + Te1).tolist())
        out[SLICES.R] = y[SLICES.Rdot]
        out[SLICES.Rdot] = _frame_acceleration(Om, y[SLICES.R], y[SLICES.Rdot]) + acc_R      # eq 8
        out[SLICES.quat2] = _quat_rate(y[SLICES.quat2], w2r)
        out[SLICES.omega2] = _euler(self._I[1], self._Iinv[1], w2, (T2 + Te2).tolist())
        out[self.X] = y[self.V]
        out[self.V] = (_frame_acceleration(Om, X.T, V.T).T + acc_X).ravel()
        return out

    def _vertical(self, t, A, B):
        """ô at time t in the spin frame's axes and in each body's (A, B: nested 3x3 lists)."""
        o = gg.vertical_spin(float(t), self.n, self.tilt, self.anomaly, self.Omega)
        return o, gg.rotate(A[0] + A[1] + A[2], 0, *o), gg.rotate(B[0] + B[1] + B[2], 0, *o)

    def _gravity_gradient(self, t, R, A, B):
        """The gravity gradient at time t: the force on R (spin axes) and the torques on the bodies
        (their axes), as in :func:`cablestation.core.kernel.gravity_gradient`."""
        o, o1, o2 = self._vertical(t, A, B)
        gx, gy, gz = gg.relative_force(self.m, self.n, *o, *R)
        return (gx, gy, gz, gg.body_torque(self.n, self._I_flat[0], 0, *o1),
                gg.body_torque(self.n, self._I_flat[1], 0, *o2))

    def orbit_potential(self, t, Y):
        """The gravity-gradient potential V = ½ μ n² (R² - 3 (ô·R)²) + Σ_i (3/2) n² ô_i·I_i ô_i [J]
        of states Y ((20,) or (n, 20)) at times t (docs/orbit.md); zeros without an orbit."""
        Y2 = np.atleast_2d(Y)
        t = np.broadcast_to(np.asarray(t, float), (len(Y2),))
        V = np.zeros(len(Y2))
        if self.n != 0.0:
            for j, (tj, y) in enumerate(zip(t.tolist(), Y2.tolist(), strict=True)):
                o, o1, o2 = self._vertical(tj, quat_rows(y[SLICES.quat1]), quat_rows(y[SLICES.quat2]))
                V[j] = (gg.relative_potential(self.m, self.n, *o, *y[SLICES.R])
                        + gg.body_potential(self.n, self._I_flat[0], 0, *o1)
                        + gg.body_potential(self.n, self._I_flat[1], 0, *o2))
        return V if np.ndim(Y) == 2 else float(V[0])

    def jacobi(self, t, Y, cab=None, E=None, H=None):
        """The Jacobi integral J = E + V - n ĥ·H [J] of states Y ((20,) or (n, 20)) at times t
        (docs/orbit.md): E the :meth:`energy`, V the :meth:`orbit_potential` and H the
        :meth:`angular_momentum` (pass E and H if you have them). Conserved on an orbit without
        damping, external torques, winches and cuts; J = E without an orbit."""
        E = self.energy(Y, cab) if E is None else E
        if self.n == 0.0:
            return E.copy() if np.ndim(E) else E
        H = self.angular_momentum(t, Y) if H is None else H
        V = self.orbit_potential(t, Y)
        J = np.vectorize(gg.jacobi, otypes=[float])(E, V, self.n, self.tilt, *np.moveaxis(np.asarray(H), -1, 0))
        return J if np.ndim(Y) == 2 else float(J)

    def _cable_quantities(self, Y, cab):
        """L, dL/dt (None without damping), the tensions t and the elastic tensions
        t_e = AE (L - l0) / l0 of states Y (n, size) with cable inputs ``cab`` (n, N), for each
        segment (n, S) (each cable is one segment without heavy cables); and ``cab`` per
        segment (:func:`cablestation.chains.segment_laws`)."""
        if self.chains is not None:
            return self._segment_quantities(Y, cab)
        A, B = quat_to_A(Y[:, SLICES.quat1]), quat_to_A(Y[:, SLICES.quat2])
        l = Y[:, None, SLICES.R] + self.b @ B - self.a @ A             # eq 15, (n, N, 3)
        L = np.sqrt(np.sum(l * l, axis=2))
        Ldot = None
        if self.damped:
            w1 = Y[:, SLICES.omega1] - self.Omega * A[:, :, 2]
            w2 = Y[:, SLICES.omega2] - self.Omega * B[:, :, 2]
            ldot = (Y[:, None, SLICES.Rdot] + np.cross(w2[:, None, :], self.b[None]) @ B
                    - np.cross(w1[:, None, :], self.a[None]) @ A)
            Ldot = np.sum(l * ldot, axis=2) / L
        t = cables.tensions(self.AE, cab.l0, L, self.tension_only, self.c, Ldot, cab.l0dot, cab.alive)
        return L, Ldot, t, self.AE / cab.l0 * (L - cab.l0), cab

    def _segment_quantities(self, Y, cab):
        ch = self.chains
        AE, _, _, c, _ = self._segments
        seg = Cables(cab.l0[:, ch.cable] / ch.M[ch.cable], cab.l0dot[:, ch.cable] / ch.M[ch.cable],
                     cab.alive[:, ch.cable] | ~ch.first)
        n = len(Y)
        L, Ldot, t = np.empty((n, ch.S)), np.empty((n, ch.S)) if self.damped else None, np.empty((n, ch.S))
        Om = self.Omega
        for j, y in enumerate(Y):
            A, B = quat_to_A(y[SLICES.quat1]), quat_to_A(y[SLICES.quat2])
            P = lumped.points(ch, self.a, self.b, A, B, y[SLICES.R], y[self.X].reshape(ch.n, 3))
            l = P[ch.to] - P[ch.frm]
            L[j] = np.sqrt(np.sum(l * l, axis=1))
            if self.damped:
                Vp = lumped.point_velocities(ch, self.a, self.b, A, B, y[SLICES.Rdot], y[self.V].reshape(ch.n, 3),
                                             y[SLICES.omega1] - Om * A[:, 2], y[SLICES.omega2] - Om * B[:, 2])
                Ldot[j] = np.sum(l * (Vp[ch.to] - Vp[ch.frm]), axis=1) / L[j]
            t[j] = cables.tensions(AE, seg.l0[j], L[j], self.tension_only, c, None if Ldot is None else Ldot[j],
                                   seg.l0dot[j], seg.alive[j])
        return L, Ldot, t, AE / seg.l0 * (L - seg.l0), seg

    def _cab(self, n, cab):
        """The cable inputs for n states: ``cab`` as given, else the model's at t_ref."""
        if cab is None:
            cab = self.cables_at(self.t_ref)
        return Cables(*(np.broadcast_to(x, (n, len(self.AE))) for x in cab))

    def cable_tensions(self, Y, cab=None):
        """Cable lengths L [m] and tensions t [N], each (n, N), of many states Y (n, size) (eqs 13-15),
        with the cable inputs ``cab`` (:class:`Cables`, (N,) or (n, N); default the model's at t_ref).
        With heavy cables L is the length along the chain and t the tension at body 1's end
        (:meth:`segment_tensions` has every segment's)."""
        L, _, t, _, _ = self._cable_quantities(Y, self._cab(len(Y), cab))
        if self.chains is None:
            return L, t
        ch = self.chains
        total = np.zeros((len(Y), ch.N))
        np.add.at(total.T, ch.cable, L.T)
        return total, t[:, ch.first]

    def segment_tensions(self, Y, cab=None):
        """Every segment's tension (n, S) [N] (each cable is one segment without heavy cables)."""
        return self._cable_quantities(Y, self._cab(len(Y), cab))[2]

    def end_tensions(self, Y, cab=None):
        """The tensions at body 2's end of each cable (n, N) [N] (at body 1's: :meth:`cable_tensions`)."""
        t = self.segment_tensions(Y, cab)
        return t if self.chains is None else t[:, np.r_[np.flatnonzero(self.chains.first)[1:], self.chains.S] - 1]

    def deflections(self, Y):
        """Each cable's largest distance of a node from its chord (n, N) [m] (docs/cables.md)."""
        out = np.zeros((len(Y), self.case.N))
        if self.chains is not None:
            for j, y in enumerate(Y):
                A, B = quat_to_A(y[SLICES.quat1]), quat_to_A(y[SLICES.quat2])
                P = lumped.points(self.chains, self.a, self.b, A, B, y[SLICES.R], y[self.X].reshape(self.chains.n, 3))
                out[j] = lumped.deflection(self.chains, P)
        return out

    def strain_energy(self, Y, cab=None):
        """Strain energy of the cables, U = Σ AE (L - l0)² / (2 l0) over the cables (segments)
        that are stretched (all of them if not tension-only) and not cut [J], shape (n,)
        (docs/winches.md)."""
        L, _, _, _, cab = self._cable_quantities(Y, self._cab(len(Y), cab))
        AE = self.AE if self.chains is None else self._segments[0]
        stretch = L - cab.l0
        if self.tension_only:
            stretch = np.maximum(stretch, 0.0)
        return 0.5 * np.sum(np.where(cab.alive, AE / cab.l0 * stretch**2, 0.0), axis=1)

    def winch_power(self, Y, cab=None):
        """The power the winches put into the system [W], shape (n,): Σ -(t + t_e ε / 2) l0dot
        over the cables (segments), ε = L / l0 - 1 (docs/winches.md); t_e ε / 2 counts only
        where the cable holds strain energy."""
        L, _, t, te, cab = self._cable_quantities(Y, self._cab(len(Y), cab))
        stored = cab.alive & ((L > cab.l0) | (not self.tension_only))
        eps = L / cab.l0 - 1.0
        return -np.sum((t + np.where(stored, 0.5 * te * eps, 0.0)) * cab.l0dot, axis=1)

    def dissipation(self, Y, cab=None):
        """The power the cables' damping dissipates [W], shape (n,): Σ (t - t_e)(dL/dt - l0dot)
        over the stretched cables (segments) (docs/winches.md); zeros without damping."""
        L, Ldot, t, te, cab = self._cable_quantities(Y, self._cab(len(Y), cab))
        if Ldot is None:
            return np.zeros(len(Y))
        stored = cab.alive & ((L > cab.l0) | (not self.tension_only))
        return np.sum(np.where(stored, (t - te) * (Ldot - cab.l0dot), 0.0), axis=1)

    def energy(self, Y, cab=None):
        """Total energy [J] of states Y ((20,) or (n, 20)): rotational and translational kinetic
        energy (inertial velocities) plus the cables' strain energy, with the cable inputs
        ``cab`` (default the model's at t_ref). Conserved without damping, external torque,
        winches and cuts; dE/dt = winch_power - dissipation (docs/winches.md)."""
        Y2 = np.atleast_2d(Y)
        w1, w2 = Y2[:, SLICES.omega1], Y2[:, SLICES.omega2]
        R = Y2[:, SLICES.R]
        v = Y2[:, SLICES.Rdot] + self.Omega * np.column_stack([-R[:, 1], R[:, 0], np.zeros(len(Y2))])  # Ṙ + Ω ẑ × R
        E = (0.5 * (np.sum((w1 @ self.I1) * w1, axis=1) + np.sum((w2 @ self.I2) * w2, axis=1)
                    + self.m * np.sum(v * v, axis=1)) + self.strain_energy(Y2, cab))
        if self.chains is not None:       # ½ Σ μ_j |v_j|² + ½ |Σ μ_j v_j|² / (m1 + m2) (docs/cables.md)
            X, Vn = self._node_inertial(Y2)
            S = np.einsum("j,njk->nk", self.chains.mu, Vn)
            E = E + 0.5 * (np.einsum("j,njk,njk->n", self.chains.mu, Vn, Vn)
                           + np.sum(S * S, axis=1) / (self.chains.m1 + self.chains.m2))
        return E if np.ndim(Y) == 2 else float(E[0])

    def _node_inertial(self, Y2):
        """The nodes' positions and inertial velocities ẋ + Ω ẑ × x, each (n, nodes, 3)."""
        n = self.chains.n
        X = Y2[:, self.X].reshape(len(Y2), n, 3)
        V = Y2[:, self.V].reshape(len(Y2), n, 3).copy()
        V[:, :, 0] -= self.Omega * X[:, :, 1]
        V[:, :, 1] += self.Omega * X[:, :, 0]
        return X, V

    def angular_momentum(self, t, Y):
        """Angular momentum about the system centre of mass, inertial frame [kg m²/s], of states
        Y ((20,) or (n, 20)) at times t; shape (3,) or (n, 3).

        The spin frame coincides with the inertial frame at t = 0 and has turned by Ω t since.
        """
        Y2 = np.atleast_2d(Y)
        A, B = quat_to_A(Y2[:, SLICES.quat1]), quat_to_A(Y2[:, SLICES.quat2])
        R = Y2[:, SLICES.R]
        v = Y2[:, SLICES.Rdot] + self.Omega * np.column_stack([-R[:, 1], R[:, 0], np.zeros(len(Y2))])
        # Aᵀ (I1 ω1) as rows: (I1 ω1)ᵀ A
        Rxv = np.column_stack([R[:, 1] * v[:, 2] - R[:, 2] * v[:, 1], R[:, 2] * v[:, 0] - R[:, 0] * v[:, 2],
                               R[:, 0] * v[:, 1] - R[:, 1] * v[:, 0]])
        H = ((Y2[:, None, SLICES.omega1] @ self.I1.T @ A)[:, 0] + (Y2[:, None, SLICES.omega2] @ self.I2.T @ B)[:, 0]
             + self.m * Rxv)
        if self.chains is not None:       # Σ μ_j x_j × v_j + S × Ṡ / (m1 + m2) (docs/cables.md)
            mu = self.chains.mu
            X, Vn = self._node_inertial(Y2)
            S, Sd = np.einsum("j,njk->nk", mu, X), np.einsum("j,njk->nk", mu, Vn)
            H = H + np.einsum("j,njk->nk", mu, np.cross(X, Vn)) + np.cross(S, Sd) / (self.chains.m1 + self.chains.m2)
        c, s = np.cos(self.Omega * np.asarray(t, float)), np.sin(self.Omega * np.asarray(t, float))
        out = np.column_stack([c * H[:, 0] - s * H[:, 1], s * H[:, 0] + c * H[:, 1], H[:, 2]])
        return out if np.ndim(Y) == 2 else out[0]

    def spin_axis(self, t, Y, H=None):
        """The inertial direction H / |H| of the angular momentum of states Y ((20,) or (n, 20))
        at times t, shape (3,) or (n, 3) (pass H = :meth:`angular_momentum` if you have it)."""
        H = self.angular_momentum(t, Y) if H is None else np.asarray(H)
        return H / np.linalg.norm(H, axis=-1, keepdims=True)


def _frame_acceleration(Om, x, v):
    """The spin frame's Coriolis and centrifugal terms of eq 8, (2Ω v_y + Ω² x, -2Ω v_x + Ω² y, 0)."""
    return np.array([2.0 * Om * v[1] + Om * Om * x[0], -2.0 * Om * v[0] + Om * Om * x[1], 0.0 * x[2]])


def skew_T(w):
    """Transpose of the skew matrix of w, so that rows v @ skew_T(w) = (w × v) as rows."""
    x, y, z = w
    return np.array([[0.0, z, -y], [-z, 0.0, x], [y, -x, 0.0]])
