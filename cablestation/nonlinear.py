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
from .errors import SimulationError
from .rotations import quat_to_A

LAYOUT = {"quat1": slice(0, 4), "omega1": slice(4, 7), "R": slice(7, 10),
          "Rdot": slice(10, 13), "quat2": slice(13, 17), "omega2": slice(17, 20)}
NSTATE = 20


def _quat_rate(q, w):
    """dq/dt = ½ q ⊗ (0, w) for a body rotating at w (body axes) relative to the spin frame."""
    q0, q1, q2, q3 = q
    w1, w2, w3 = w
    return 0.5 * np.array([-q1 * w1 - q2 * w2 - q3 * w3,
                           q0 * w1 + q2 * w3 - q3 * w2,
                           q0 * w2 + q3 * w1 - q1 * w3,
                           q0 * w3 + q1 * w2 - q2 * w1])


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
        self.k, self.l0, self.c = case.k, case.l0, case.damping
        self.damped = bool(np.any(case.damping > 0))
        self.tension_only = case.tension_only
        self.I1, self.I2 = case.body1.inertia, case.body2.inertia
        self.I1inv, self.I2inv = np.linalg.inv(self.I1), np.linalg.inv(self.I2)
        self.Omega = float(case.Omega)
        self.m = case.m
        self.T_ext = np.zeros((2, 3))

    def set_torques(self, T1, T2):
        """External torques on body 1 and body 2, each in its own axes [N m]."""
        self.T_ext = np.array([T1, T2], dtype=float)

    def cable_state(self, y):
        """A, B, cable vectors l (N, 3), lengths L, tensions t and forces F at state y."""
        A = quat_to_A(y[0:4])
        B = quat_to_A(y[13:17])
        R = y[7:10]
        l = self.a @ A
        l = R + self.b @ B - l                                    # eq 15
        L = np.sqrt(np.einsum("ij,ij->i", l, l))
        if not L.min() > 0.0:
            raise SimulationError(f"a cable has zero or undefined length at state {y.tolist()}")
        Ldot = None
        if self.damped:
            Om = self.Omega
            w1 = skew_T(y[4:7] - Om * A[:, 2])
            w2 = skew_T(y[17:20] - Om * B[:, 2])
            ldot = y[10:13] + self.b @ (w2 @ B) - self.a @ (w1 @ A)
            Ldot = np.einsum("ij,ij->i", l, ldot) / L
        t = cables.tensions(self.k, self.l0, L, self.tension_only, self.c, Ldot)
        return A, B, l, L, t, l * (t / L)[:, None]

    def rhs(self, t, y):
        """dy/dt at time t (s) and state y, shape (20,)."""
        A, B, l, L, tension, F = self.cable_state(y)
        Fs, T1, T2 = cables.resultants(self.a, self.b, A, B, F)
        Om = self.Omega
        w1 = y[4:7]
        w2 = y[17:20]
        dy = np.empty(NSTATE)
        dy[0:4] = _quat_rate(y[0:4], w1 - Om * A[:, 2])
        dy[4:7] = self.I1inv @ (T1 + self.T_ext[0] - np.cross(w1, self.I1 @ w1))   # eq 1
        x, yy, _ = y[7:10]
        vx, vy, vz = y[10:13]
        dy[7:10] = y[10:13]
        m = self.m                                                                   # eq 8
        dy[10] = 2.0 * Om * vy + Om * Om * x - Fs[0] / m
        dy[11] = -2.0 * Om * vx + Om * Om * yy - Fs[1] / m
        dy[12] = -Fs[2] / m
        dy[13:17] = _quat_rate(y[13:17], w2 - Om * B[:, 2])
        dy[17:20] = self.I2inv @ (T2 + self.T_ext[1] - np.cross(w2, self.I2 @ w2))  # eq 2
        return dy

    def slack_events(self):
        """Event functions L_i - l0_i (one per cable) marking the kink of a tension-only cable."""
        def make(i):
            def event(t, y):
                l = self.cable_state(y)
                return l[3][i] - self.l0[i]
            return event
        return [make(i) for i in range(self.case.N)]

    def energy(self, y):
        """Total energy [J]: rotational + translational kinetic energy (inertial velocities)
        plus the cables' strain energy. Conserved without damping and external torque."""
        A, B, l, L, t, F = self.cable_state(y)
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
