"""The nonlinear equations of motion (eqs 1-15) in the spin frame, and their invariants.

State layout (20 numbers), defined once in :data:`LAYOUT`:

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
"""

import numpy as np

from . import cables
from .rotations import quat_rows, quat_to_A

LAYOUT = {"quat1": slice(0, 4), "omega1": slice(4, 7), "R": slice(7, 10),
          "Rdot": slice(10, 13), "quat2": slice(13, 17), "omega2": slice(17, 20)}
NSTATE = 20
_ONES3 = np.ones(3)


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


class Model:
    """Right-hand side of the nonlinear equations for one case, with its constants cached.

    ``rhs(t, y)`` implements eqs 1, 2 (Euler's equations with the cable torques of eqs 11-12),
    eq 8 (relative translation in the spin frame) and eqs 13-15 (cable forces), plus the
    quaternion kinematics. External torques ``T_ext`` (body axes, shape (2, 3)) are held in the
    model; set them with :meth:`set_torques` between integrations.
    """

    def __init__(self, case):
        self.case = case
        self.a, self.b = case.a, case.b
        self.ab = cables.stack(case.a, case.b)
        self.k, self.l0, self.c = case.k, case.l0, case.damping
        self.damped = bool(np.any(case.damping > 0))
        self.tension_only = case.tension_only
        self.I1, self.I2 = case.body1.inertia, case.body2.inertia
        self._I = [self.I1.tolist(), self.I2.tolist()]
        self._Iinv = [np.linalg.inv(self.I1).tolist(), np.linalg.inv(self.I2).tolist()]
        self.Omega = float(case.Omega)
        self.m = case.m
        self.set_torques(np.zeros(3), np.zeros(3))

    def set_torques(self, T1, T2):
        """External torques on body 1 and body 2, each in its own axes [N m]."""
        self.T_ext = np.array([T1, T2], dtype=float)
        self._T_ext = self.T_ext.tolist()

    def cable_state(self, y, s=None):
        """AB = [A; B] (6, 3), cable vectors l (N, 3), lengths L, tensions t and forces F at
        state y (``s`` = y.tolist() if the caller has it)."""
        if s is None:
            s = y.tolist()
        AB = np.array(quat_rows(s[0:4]) + quat_rows(s[13:17]))
        l = cables.vectors(self.ab, AB, y[7:10])                  # eq 15
        # A zero length gives NaN here; the integration driver checks every result it returns.
        L = np.sqrt((l * l) @ _ONES3)
        Ldot = None
        if self.damped:
            Om = self.Omega
            W = np.vstack([skew_T(y[4:7] - Om * AB[0:3, 2]) @ AB[0:3],
                           skew_T(y[17:20] - Om * AB[3:6, 2]) @ AB[3:6]])
            Ldot = np.einsum("ij,ij->i", l, y[10:13] + self.ab @ W) / L
        t = cables.tensions(self.k, self.l0, L, self.tension_only, self.c, Ldot)
        return AB, l, L, t, l * (t / L)[:, None]

    def rhs(self, t, y):
        """dy/dt at time t (s) and state y, shape (20,)."""
        s = y.tolist()
        AB, l, L, tension, F = self.cable_state(y, s)
        (F1, F2, F3), T1, T2 = cables.resultants(self.ab, AB, F)
        Om, m = self.Omega, self.m
        Te1, Te2 = self._T_ext
        w1, w2 = s[4:7], s[17:20]
        Az, Bz = AB[0:3, 2].tolist(), AB[3:6, 2].tolist()
        x, yy, _, vx, vy, vz = s[7:13]
        return np.array(
            _quat_rate(s[0:4], [w1[i] - Om * Az[i] for i in range(3)])
            + _euler(self._I[0], self._Iinv[0], w1, [T1[i] + Te1[i] for i in range(3)])
            + [vx, vy, vz,
               2.0 * Om * vy + Om * Om * x - F1 / m,                    # eq 8
               -2.0 * Om * vx + Om * Om * yy - F2 / m,
               -F3 / m]
            + _quat_rate(s[13:17], [w2[i] - Om * Bz[i] for i in range(3)])
            + _euler(self._I[1], self._Iinv[1], w2, [T2[i] + Te2[i] for i in range(3)]))

    def slack_events(self):
        """Event functions L_i - l0_i (one per cable) marking the kink of a tension-only cable."""
        def make(i):
            def event(t, y):
                return self.cable_state(y)[2][i] - self.l0[i]
            return event
        return [make(i) for i in range(self.case.N)]

    def energy(self, y):
        """Total energy [J]: rotational + translational kinetic energy (inertial velocities)
        plus the cables' strain energy. Conserved without damping and external torque."""
        L = self.cable_state(y)[2]
        w1, w2 = y[4:7], y[17:20]
        v = y[10:13] + self.Omega * np.array([-y[8], y[7], 0.0])   # Ṙ + Ω ẑ × R
        stretch = L - self.l0
        if self.tension_only:
            stretch = np.maximum(stretch, 0.0)
        return 0.5 * (w1 @ self.I1 @ w1 + w2 @ self.I2 @ w2 + self.m * v @ v
                      + np.sum(self.k * stretch**2))

    def angular_momentum(self, t, y):
        """Angular momentum about the system centre of mass, inertial frame [kg m²/s], shape (3,).

        The spin frame coincides with the inertial frame at t = 0 and has turned by Ω t since.
        """
        A, B = quat_to_A(y[0:4]), quat_to_A(y[13:17])
        R = y[7:10]
        v = y[10:13] + self.Omega * np.array([-R[1], R[0], 0.0])
        H = A.T @ (self.I1 @ y[4:7]) + B.T @ (self.I2 @ y[17:20]) + self.m * np.cross(R, v)
        c, s = np.cos(self.Omega * t), np.sin(self.Omega * t)
        return np.array([c * H[0] - s * H[1], s * H[0] + c * H[1], H[2]])


def skew_T(w):
    """Transpose of the skew matrix of w, so that rows v @ skew_T(w) = (w × v) as rows."""
    x, y, z = w
    return np.array([[0.0, z, -y], [-z, 0.0, x], [y, -x, 0.0]])
