"""Between the nonlinear state (see :mod:`cablestation.nonlinear`) and the linear model's
coordinates q = (φ', r, θ') and rates q' about an equilibrium.

A = exp(-φ̃') A_e and B = exp(-θ̃') B_e (eq 71 to first order); r = R - R_e; the angular rates
are each body's angular velocity relative to the spin frame in its own axes, ω - A (0, 0, Ω).
"""

import numpy as np

from .nonlinear import NSTATE
from .rotations import A_to_quat, expm_skew, log_rotation, quat_to_A


def state_from_q(equilibrium, Omega, q, qdot):
    """Nonlinear state y (20,) for a deviation q (9,) and rates qdot (9,) from equilibrium."""
    q, qdot = np.asarray(q, float), np.asarray(qdot, float)
    A = expm_skew(-q[0:3]) @ equilibrium.A
    B = expm_skew(-q[6:9]) @ equilibrium.B
    y = np.empty(NSTATE)
    y[0:4] = A_to_quat(A)
    y[4:7] = Omega * A[:, 2] + qdot[0:3]
    y[7:10] = np.asarray(equilibrium.R) + q[3:6]
    y[10:13] = qdot[3:6]
    y[13:17] = A_to_quat(B)
    y[17:20] = Omega * B[:, 2] + qdot[6:9]
    return y


def q_from_states(equilibrium, Omega, Y):
    """q and q' (each (n, 9)) of nonlinear states Y (n, 20): the inverse of state_from_q."""
    Y = np.atleast_2d(Y)
    A, B = quat_to_A(Y[:, 0:4]), quat_to_A(Y[:, 13:17])
    q = np.empty((len(Y), 9))
    qdot = np.empty((len(Y), 9))
    q[:, 0:3] = -log_rotation(A @ equilibrium.A.T)
    q[:, 3:6] = Y[:, 7:10] - np.asarray(equilibrium.R)
    q[:, 6:9] = -log_rotation(B @ equilibrium.B.T)
    qdot[:, 0:3] = Y[:, 4:7] - Omega * A[:, :, 2]
    qdot[:, 3:6] = Y[:, 10:13]
    qdot[:, 6:9] = Y[:, 17:20] - Omega * B[:, :, 2]
    return q, qdot


def qddot(model, y):
    """d/dt of (ω1 - AΩẑ, Ṙ, ω2 - BΩẑ) along the nonlinear motion at state y; shape (9,).

    d/dt(ω - AΩẑ) = ω̇ + (ω - AΩẑ) × AΩẑ, since dA/dt = -(ω - AΩẑ)~ A. This equals q'' of the
    linear model to first order about equilibrium.
    """
    dy = model.rhs(0.0, y)
    Om = model.Omega
    W1 = Om * quat_to_A(y[0:4])[:, 2]
    W2 = Om * quat_to_A(y[13:17])[:, 2]
    return np.concatenate([dy[4:7] + np.cross(y[4:7] - W1, W1), dy[10:13],
                           dy[17:20] + np.cross(y[17:20] - W2, W2)])
