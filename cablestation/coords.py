"""Between the nonlinear state (see :mod:`cablestation.nonlinear`) and the linear model's
coordinates q = (φ', r, θ') and rates q' about an equilibrium.

A = exp(-φ̃') A_e and B = exp(-θ̃') B_e (eq 71 to first order); r = R - R_e; the angular rates
are each body's angular velocity relative to the spin frame in its own axes, ω - A (0, 0, Ω).
"""

import numpy as np

from .case import Q_PHI, Q_R, Q_THETA
from .nonlinear import SLICES, node_slices
from .rotations import A_to_quat, expm_skew, log_rotation, quat_to_A


def state_from_q(equilibrium, Omega, q, qdot):
    """Nonlinear state y (20,) for a deviation q (9,) [rad, m] and rates qdot (9,) [rad/s, m/s]
    from equilibrium. With heavy cables (``equilibrium.nodes``, n of them) y has 20 + 6n numbers:
    q and qdot may go on with the nodes' displacements and rates (3n each); without them the
    nodes are where the equilibrium puts them, at rest in the spin frame."""
    q, qdot = np.asarray(q, float), np.asarray(qdot, float)
    A = expm_skew(-q[Q_PHI]) @ equilibrium.A
    B = expm_skew(-q[Q_THETA]) @ equilibrium.B
    nodes = getattr(equilibrium, "nodes", None)
    n = 0 if nodes is None else len(nodes)
    y = np.empty(SLICES.size + 6 * n)
    if n:
        X, V = node_slices(n)
        y[X] = np.ravel(nodes) + (q[9:] if len(q) > 9 else 0.0)
        y[V] = qdot[9:] if len(qdot) > 9 else 0.0
    y[SLICES.quat1] = A_to_quat(A)
    y[SLICES.omega1] = Omega * A[:, 2] + qdot[Q_PHI]
    y[SLICES.R] = np.asarray(equilibrium.R) + q[Q_R]
    y[SLICES.Rdot] = qdot[Q_R]
    y[SLICES.quat2] = A_to_quat(B)
    y[SLICES.omega2] = Omega * B[:, 2] + qdot[Q_THETA]
    return y


def q_from_states(equilibrium, Omega, Y):
    """q and q' (each (n, 9), or (n, 9 + 3 nodes) with heavy cables) of nonlinear states Y: the
    inverse of state_from_q."""
    Y = np.atleast_2d(Y)
    A, B = quat_to_A(Y[:, SLICES.quat1]), quat_to_A(Y[:, SLICES.quat2])
    nodes = getattr(equilibrium, "nodes", None)
    n = 0 if nodes is None else len(nodes)
    q = np.empty((len(Y), 9 + 3 * n))
    qdot = np.empty((len(Y), 9 + 3 * n))
    if n:
        X, V = node_slices(n)
        q[:, 9:] = Y[:, X] - np.ravel(nodes)
        qdot[:, 9:] = Y[:, V]
    q[:, Q_PHI] = -log_rotation(A @ equilibrium.A.T)
    q[:, Q_R] = Y[:, SLICES.R] - np.asarray(equilibrium.R)
    q[:, Q_THETA] = -log_rotation(B @ equilibrium.B.T)
    qdot[:, Q_PHI] = Y[:, SLICES.omega1] - Omega * A[:, :, 2]
    qdot[:, Q_R] = Y[:, SLICES.Rdot]
    qdot[:, Q_THETA] = Y[:, SLICES.omega2] - Omega * B[:, :, 2]
    return q, qdot


def qddot(model, y):
    """d/dt of (ω1 - AΩẑ, Ṙ, ω2 - BΩẑ) along the nonlinear motion at state y; shape (9,).

    d/dt(ω - AΩẑ) = ω̇ + (ω - AΩẑ) × AΩẑ, since dA/dt = -(ω - AΩẑ)~ A. This equals q'' of the
    linear model to first order about equilibrium.
    """
    dy = model.rhs(0.0, y)
    Om = model.Omega
    W1 = Om * quat_to_A(y[SLICES.quat1])[:, 2]
    W2 = Om * quat_to_A(y[SLICES.quat2])[:, 2]
    w1, w2 = y[SLICES.omega1], y[SLICES.omega2]
    return np.concatenate([dy[SLICES.omega1] + np.cross(w1 - W1, W1), dy[SLICES.Rdot],
                           dy[SLICES.omega2] + np.cross(w2 - W2, W2)])
