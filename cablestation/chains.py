"""Cables with mass (docs/cables.md): each heavy cable a chain of point masses joined by
tension-only spring-dampers, as GTOSS, Tethers.jl and KiteModels.jl model tethers.

Cable i of mass m_i in M_i segments (``Case.cable_mass``, ``Case.segments``):

- M_i - 1 interior nodes, each of mass μ_i = m_i / M_i;
- the two end halves, μ_i / 2 each, are point masses of the bodies at the attachments
  (:func:`cablestation.case.lump`, at load time: the bodies' masses, centres and inertias are
  recomputed, the attachments re-expressed about the new centres);
- M_i segments, each a cable of eq 13 with unstretched length l0_i / M_i (its stiffness
  AE_i / (l0_i / M_i)), damping M_i c_i (the series of M_i of them stretched uniformly has the
  cable's c_i), payout rate l0dot_i / M_i (a winch changes every segment's l0 alike); a cut
  frees the first segment (body 1's end), the chain stays on body 2.

A massless cable (m_i = 0) is one segment from body to body: the paper's cable.

**Coordinates.** Node positions x_j and velocities ẋ_j are in the spin frame relative to the
system's centre of mass, which is held fixed: the bodies' centres are then
r1 = -(m2 R + S) / (m1 + m2), r2 = r1 + R, S = Σ μ_j x_j. In these coordinates the kinetic
energy is ½ μ|v_R|² + ½ Σ μ_j |v_j|² + ½ |Σ μ_j v_j|² / (m1 + m2) (v inertial velocities,
μ = m1 m2 / (m1 + m2)), and the equations of motion are

    R̈ = Ω-terms(R) + F2 / m2 - F1 / m1,      ẍ_j = Ω-terms(x_j) + f_j / μ_j      (eq 8 extended)

with F1, F2 the cables' forces on the bodies, f_j the segments' forces on node j and the
Ω-terms those of eq 8 (Coriolis 2Ω(ẏ, -ẋ, 0), centrifugal Ω²(x, y, 0)).

**Points.** One stacked array of every point the segments join, in the spin frame:
``[body-1 attachments (N); body-2 attachments (N); nodes (n)]``. Segment s runs from point
``frm[s]`` to point ``to[s]`` (cable i: body 1 -> its nodes in order -> body 2); its force
F_s = t_s l_s / L_s pulls ``frm[s]`` by +F_s and ``to[s]`` by -F_s.

The linear model and the equilibrium's Jacobian use, for each point, the map ∂P/∂q (3 x dim)
and the map from a force at the point to the equations' rows (dim x 3), q = (φ', r, θ', x'):
see :func:`point_maps`.
"""

from typing import NamedTuple

import numpy as np

from .rotations import skew


class Chains(NamedTuple):
    """The segments and nodes of a case's cables (see the module docstring).

    ``M`` (N,) segments per cable (1 for a massless cable); ``n`` interior nodes; ``mu`` (n,)
    node masses [kg]; ``node_cable`` (n,) each node's cable; ``cable`` (S,) each segment's cable;
    ``first`` (S,) True for a cable's first segment (cut there); ``frm``, ``to`` (S,) the points
    a segment joins; ``m1``, ``m2`` the bodies' masses (with their lumped ends) [kg].
    """

    M: np.ndarray
    n: int
    mu: np.ndarray
    node_cable: np.ndarray
    cable: np.ndarray
    first: np.ndarray
    frm: np.ndarray
    to: np.ndarray
    m1: float
    m2: float

    @property
    def N(self):
        return len(self.M)

    @property
    def S(self):
        return len(self.cable)

    def node_slices(self):
        """Cable i's nodes are x[start[i]:start[i + 1]] (start (N + 1,))."""
        return np.r_[0, np.cumsum(self.M - 1)]


def node_counts(cable_mass, segments):
    """Interior nodes of each cable: M_i - 1 where m_i > 0, else 0."""
    return np.where(np.asarray(cable_mass) > 0, np.asarray(segments, int) - 1, 0)


def chains(case):
    """The :class:`Chains` of a case, or None if no cable has an interior node (the paper's model)."""
    counts = node_counts(case.cable_mass, case.segments)
    if not counts.any():
        return None
    N = case.N
    M = counts + 1
    start = np.r_[0, np.cumsum(counts)]
    n = int(start[-1])
    mu = np.repeat(np.where(counts > 0, case.cable_mass / M, 0.0), counts)
    frm, to, cable, first = [], [], [], []
    for i in range(N):
        pts = [i] + [2 * N + start[i] + j for j in range(counts[i])] + [N + i]
        frm += pts[:-1]
        to += pts[1:]
        cable += [i] * M[i]
        first += [True] + [False] * (M[i] - 1)
    return Chains(M=M, n=n, mu=mu, node_cable=np.repeat(np.arange(N), counts), cable=np.array(cable),
                  first=np.array(first), frm=np.array(frm), to=np.array(to), m1=float(case.body1.mass),
                  m2=float(case.body2.mass))


def body_centre(ch, R, X):
    """r1 = -(m2 R + Σ μ_j x_j) / (m1 + m2): body 1's centre when the system's is at the origin."""
    return -(ch.m2 * R + ch.mu @ X) / (ch.m1 + ch.m2)


def points(ch, a, b, A, B, R, X):
    """Every point, stacked [body-1 attachments; body-2 attachments; nodes], (2N + n, 3), in the
    spin frame about the system's centre (eq 15 split at the nodes). Complex-safe."""
    r1 = body_centre(ch, R, X)
    return np.vstack([r1 + a @ A, r1 + R + b @ B, X])


def point_velocities(ch, a, b, A, B, Rdot, V, w1r, w2r):
    """d/dt in the spin frame of every point (as :func:`points`); w1r = ω1 - AΩẑ, w2r likewise."""
    v1 = -(ch.m2 * Rdot + ch.mu @ V) / (ch.m1 + ch.m2)
    return np.vstack([v1 + np.cross(w1r, a) @ A, v1 + Rdot + np.cross(w2r, b) @ B, V])


def segment_laws(ch, AE, l0, l0dot, damping, alive):
    """Per-segment (AE, l0_s, l0dot_s, c_s, alive_s) from the cables' values (module docstring)."""
    M = ch.M[ch.cable]
    return (AE[ch.cable], l0[ch.cable] / M, l0dot[ch.cable] / M, damping[ch.cable] * M,
            np.asarray(alive, bool)[ch.cable] | ~ch.first)


def point_forces(ch, P, F):
    """The segments' forces on every point (2N + n, 3): +F_s on frm[s], -F_s on to[s]."""
    out = np.zeros(P.shape, dtype=np.result_type(P, F))
    np.add.at(out, ch.frm, F)
    np.add.at(out, ch.to, -F)
    return out


def deflection(ch, P):
    """Each cable's largest distance of a node from the chord between its attachments [m], (N,)."""
    N = ch.N
    out = np.zeros(N)
    start = ch.node_slices()
    for i in range(N):
        if ch.M[i] > 1:
            p0, p1 = P[i], P[N + i]
            u = (p1 - p0) / np.linalg.norm(p1 - p0)
            d = P[2 * N + start[i]:2 * N + start[i + 1]] - p0
            out[i] = np.max(np.linalg.norm(d - np.outer(d @ u, u), axis=1))
    return out


def point_maps(ch, a, b, A, B):
    """For each point, G (3, dim) = ∂P/∂q and W (dim, 3), the generalised force of a unit force
    at the point in the equations' rows, q = (φ', r, θ', x') (dim = 9 + 3n; rotations φ', θ' in
    body axes as in eq 71): shapes (2N + n, 3, dim) and (2N + n, dim, 3).

    - body-1 attachment a: P = r1 + Aᵀa, ∂P/∂φ' = -Aᵀã; row φ' gets ã A f (eq 11), row r gets
      -μ/m1 f (R̈ = F2/m2 - F1/m1 times μ);
    - body-2 attachment b: ∂P/∂θ' = -Bᵀb̃; row θ' gets b̃ B f, row r gets +μ/m2 f;
    - both: ∂r1/∂r = -m2/(m1 + m2), ∂r1/∂x_j = -μ_j/(m1 + m2) (r2 = r1 + R);
    - node j: ∂P/∂x_j = E; row x_j gets f (ẍ_j = f_j / μ_j times μ_j).
    """
    N, n = ch.N, ch.n
    dim = 9 + 3 * n
    Mb = ch.m1 + ch.m2
    mu_red = ch.m1 * ch.m2 / Mb
    E = np.eye(3)
    G = np.zeros((2 * N + n, 3, dim))
    W = np.zeros((2 * N + n, dim, 3))
    dr1 = np.zeros((3, dim))
    dr1[:, 3:6] = -ch.m2 / Mb * E
    for j in range(n):
        dr1[:, 9 + 3 * j:12 + 3 * j] = -ch.mu[j] / Mb * E
    for i in range(N):
        G[i] = dr1
        G[i, :, 0:3] += -A.T @ skew(a[i])
        W[i, 0:3] = skew(a[i]) @ A
        W[i, 3:6] = -mu_red / ch.m1 * E
        G[N + i] = dr1
        G[N + i, :, 3:6] += E
        G[N + i, :, 6:9] += -B.T @ skew(b[i])
        W[N + i, 6:9] = skew(b[i]) @ B
        W[N + i, 3:6] = mu_red / ch.m2 * E
    for j in range(n):
        G[2 * N + j, :, 9 + 3 * j:12 + 3 * j] = E
        W[2 * N + j, 9 + 3 * j:12 + 3 * j] = E
    return G, W


def stiffness_partials(ch, a, b, A, B, P, F, Kseg, C=None):
    """-∂Q/∂q of the segments' generalised forces Q = Σ_s (W_frm - W_to) F_s at the points P
    with forces F (S, 3) and ∂F_s/∂l_s = Kseg (S, 3, 3): Σ_s (W_to - W_frm) Kseg_s (G_to - G_frm)
    plus the turn of the lever arms (ã A f changes as A does: ã (A f)~ per unit φ'), shape
    (dim, dim). With C (S, 3, 3) = ∂F_s/∂l̇_s also -∂Q/∂q̇ (the damping matrix); returns (K, C)."""
    G, W = point_maps(ch, a, b, A, B)
    dG = G[ch.to] - G[ch.frm]
    dW = W[ch.to] - W[ch.frm]
    K = np.einsum("sia,sab,sbj->ij", dW, Kseg, dG)
    f = point_forces(ch, P, F)
    N = ch.N
    for i in range(N):
        K[0:3, 0:3] -= skew(a[i]) @ skew(A @ f[i])
        K[6:9, 6:9] -= skew(b[i]) @ skew(B @ f[N + i])
    Cm = None if C is None else np.einsum("sia,sab,sbj->ij", dW, C, dG)
    return K, Cm


def axial_stiffness(AE, l0, l, L, active):
    """∂F/∂l of a spring F = AE (L - l0)/l0 · l/L: k[(1 - l0/L) E + (l0/L) u uᵀ] (eq 54), (S, 3, 3);
    zero where not ``active``."""
    k = np.where(active, AE / l0, 0.0)
    u = l / L[:, None]
    ratio = 1.0 - l0 / L
    return k[:, None, None] * (ratio[:, None, None] * np.eye(3) + (l0 / L)[:, None, None]
                               * u[:, :, None] * u[:, None, :])
