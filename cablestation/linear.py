"""The linear model M q'' + C q' + K q = B_u u + B_l δl0 about an equilibrium (eqs 68-87), and
its modes.

q = (φ'1, φ'2, φ'3, r_x, r_y, r_z, θ'1, θ'2, θ'3): small rotations about each body's axes
(A = (E - φ̃') A_e, eqs 70-71) and r = R - R_e; u = (T1, T2), external torques in body axes;
δl0 (N,) the changes of the cables' unstretched lengths (winches, docs/winches.md).
"""

from dataclasses import dataclass, field
from functools import cached_property
from typing import NamedTuple

import numpy as np

from . import cables, chains
from . import equilibrium as eqm
from .case import Q_NAMES, Case
from .equilibrium import Equilibrium
from .rotations import S_matrix, skew


def block_diag(*blocks):
    """The square blocks on the diagonal of one matrix (scipy.linalg.block_diag, whose import
    costs start-up ~0.4 s that nothing else here needs)."""
    n = sum(len(b) for b in blocks)
    out = np.zeros((n, n))
    i = 0
    for b in blocks:
        out[i:i + len(b), i:i + len(b)] = b
        i += len(b)
    return out


def _rotational_blocks(I, Omega_e):
    """C and K_d blocks of one body (eq 77): I Ω̃ + Ω̃ I - H̃ and Ω̃ I Ω̃ - H̃ Ω̃, H = I Ω_e (eq 78)."""
    W = skew(Omega_e)
    H = skew(I @ Omega_e)
    return I @ W + W @ I - H, W @ I @ W - H @ W


def cable_jacobians(case, equilibrium):
    """G_i = ∂l_i/∂q at equilibrium, shape (N, 3, 9): [A_eᵀ ã_i, E, -B_eᵀ b̃_i] (from eqs 15, 71)."""
    A, B = equilibrium.A, equilibrium.B
    G = np.empty((case.N, 3, 9))
    for i in range(case.N):
        G[i, :, 0:3] = A.T @ skew(case.a[i])
        G[i, :, 3:6] = np.eye(3)
        G[i, :, 6:9] = -B.T @ skew(case.b[i])
    return G


class StateSpace(NamedTuple):
    """First-order form x' = state_matrix x + input_matrix u of the linear model, x = (q, q'),
    u = (T1, T2) [N m]: state_matrix (18, 18) [1/s, 1/s²], input_matrix (18, 6) [SI]."""

    state_matrix: np.ndarray
    input_matrix: np.ndarray


@dataclass(frozen=True)
class LinearModel:
    """M q'' + C q' + K q = B_u u + B_l δl0 (eq 87 with torque and winch inputs), K = K_d + K_c.

    Shapes: M, C, K, K_d, K_c (9, 9); B_u (9, 6); B_l (9, N), the input matrix of the changes
    δl0 of the unstretched lengths [N/m, N m/m]. ``G`` (N, 3, 9) maps q to cable vector
    changes; ``unit`` (N, 3) are the equilibrium cable directions.
    """

    case: Case
    equilibrium: Equilibrium
    M: np.ndarray
    C: np.ndarray
    K: np.ndarray
    K_d: np.ndarray
    K_c: np.ndarray
    B_u: np.ndarray
    B_l: np.ndarray
    G: np.ndarray
    unit: np.ndarray
    q_names: tuple = Q_NAMES

    @property
    def dim(self):
        """The number of coordinates: 9, or 9 + 3n with n heavy-cable nodes (docs/cables.md)."""
        return len(self.M)

    def state_space(self) -> StateSpace:
        """The first-order form x' = F x + G_u u of eq 87 with x = (q, q'); see :class:`StateSpace`."""
        d = self.dim
        Minv = np.linalg.inv(self.M) if not self.is_heavy else block_diag(   # the nodes' block is diagonal
            np.linalg.inv(self.M[:9, :9]), np.diag(1.0 / np.diag(self.M)[9:]))
        F = np.block([[np.zeros((d, d)), np.eye(d)], [-Minv @ self.K, -Minv @ self.C]])
        G_u = np.vstack([np.zeros((d, 6)), Minv @ self.B_u])
        return StateSpace(F, G_u)

    @property
    def is_heavy(self):
        return self.dim > 9

    @cached_property
    def chord_frames(self):
        """(chains, [(u, p, z) per cable]): the heavy cables' chains and each chord's frame at
        equilibrium, u along the chord (body 1 to body 2), z the spin axis's part normal to it
        (or a normal to u if the chord is along the axis), p = z × u in the spin plane
        (:func:`string_mode`); computed once per model."""
        case, e = self.case, self.equilibrium
        ch = chains.chains(case)
        P = chains.points(ch, case.a, case.b, e.A, e.B, e.R, np.asarray(e.nodes))
        frames = []
        for i in range(case.N):
            u = P[case.N + i] - P[i]
            u = u / np.linalg.norm(u)
            z = np.array([0.0, 0.0, 1.0]) - u[2] * u
            z = z / np.linalg.norm(z) if np.linalg.norm(z) > 1e-9 else np.cross(u, [1.0, 0.0, 0.0])
            frames.append((u, np.cross(z, u), z))
        return ch, frames

    def tensions(self, q, qdot):
        """Cable tensions to first order in q, q' [N]; q, qdot shape (..., dim) -> (..., N);
        with heavy cables those at body 1's ends (``G``, ``unit`` are then per segment)."""
        if self.is_heavy:
            return self.segment_tensions(q, qdot)[..., chains.chains(self.case).first]
        case, active = self.case, self.equilibrium.active
        dL = np.einsum("ni,nij,...j->...n", self.unit, self.G, q)
        dLdot = np.einsum("ni,nij,...j->...n", self.unit, self.G, qdot)
        t = self.equilibrium.tensions + case.k * dL + case.damping * dLdot
        return np.where(active, t, 0.0)

    def segment_tensions(self, q, qdot):
        """Every segment's tension to first order [N], (..., S) (heavy cables; docs/cables.md):
        t_s = t_s,e + k_i M_i u_sᵀ G_s q + c_i M_i u_sᵀ G_s q' (eq 13 per segment: stiffness
        AE_i / (l0_i / M_i), damping M_i c_i; G_s = ∂l_s/∂q)."""
        ch = chains.chains(self.case)
        M = ch.M[ch.cable]
        dL = np.einsum("ni,nij,...j->...n", self.unit, self.G, q)
        dLdot = np.einsum("ni,nij,...j->...n", self.unit, self.G, qdot)
        return (self.equilibrium.segment_tensions + self.case.k[ch.cable] * M * dL
                + self.case.damping[ch.cable] * M * dLdot)

    def end_tensions(self, q, qdot):
        """The tensions at body 2's end of each cable to first order [N], (..., N) (at body 1's:
        :meth:`tensions`); without heavy cables the same as :meth:`tensions`."""
        if not self.is_heavy:
            return self.tensions(q, qdot)
        ch = chains.chains(self.case)
        return self.segment_tensions(q, qdot)[..., np.r_[np.flatnonzero(ch.first)[1:], ch.S] - 1]

    def deflections(self, q):
        """Each cable's largest distance of a node from its chord, to first order in q [m], (..., N)
        (zeros without heavy cables; docs/cables.md).

        Node j of cable i at d_j = P_j - p0 from body 1's attachment p0, the chord c = p1 - p0,
        u = c / |c|: its distance is |w_j|, w_j = d_j - (d_j·u) u. The points move by
        δP = (∂P/∂q) q (chains.point_maps), so δu = (E - u uᵀ)(δp1 - δp0) / |c| and
        δw_j = δd_j - (δd_j·u) u - (d_j·δu) u - (d_j·u) δu, and the distance is |w_j + δw_j|: first
        order in the displacements (|w_j| + ŵ_j·δw_j + O(δw²)), never negative, and right where the
        chord is straight at equilibrium (w_j = 0), the lateral string motions. A rigid turn ω of
        the whole system gives δw_j = ω × w_j, a change of second order only (|w_j| |ω⊥|² / 2)."""
        q = np.asarray(q, float)
        out = np.zeros(q.shape[:-1] + (self.case.N,))
        if not self.is_heavy:
            return out
        case, e = self.case, self.equilibrium
        ch = chains.chains(case)
        P = chains.points(ch, case.a, case.b, e.A, e.B, e.R, np.asarray(e.nodes))
        Gp, _ = chains.point_maps(ch, case.a, case.b, e.A, e.B)
        dP = np.einsum("pij,...j->...pi", Gp, q)
        N, start = case.N, ch.node_slices()
        for i in range(N):
            if ch.M[i] < 2:
                continue
            nodes = slice(2 * N + start[i], 2 * N + start[i + 1])
            c = P[N + i] - P[i]
            u = c / np.linalg.norm(c)
            d = P[nodes] - P[i]
            w = d - np.outer(d @ u, u)
            dd = dP[..., nodes, :] - dP[..., None, i, :]
            dc = dP[..., N + i, :] - dP[..., i, :]
            du = (dc - (dc @ u)[..., None] * u) / np.linalg.norm(c)
            dw = (dd - (dd @ u)[..., None] * u - (np.einsum("ki,...i->...k", d, du))[..., None] * u
                  - (d @ u)[:, None] * du[..., None, :])
            out[..., i] = np.linalg.norm(w + dw, axis=-1).max(axis=-1)
        return out

    def modes(self):
        """Modal analysis of every eigenvalue of the first-order form; see :class:`Modes`.

        The zero eigenvalues are told from the others by K's null space: each null vector v
        (a static rigid motion) gives the eigenvalue 0 twice, (v, 0) and its drift, so the
        2 n0 eigenvalues nearest 0 are the rigid ones. A threshold on |λ| cannot tell them
        apart: heavy cable damping puts real eigenvalues of overdamped modes nearer 0 than the
        rounding of a large spectrum leaves the zeros.
        """
        lam, vec = np.linalg.eig(self.state_space().state_matrix)
        null = self.null_vectors()
        rigid = np.zeros(len(lam), bool)
        rigid[np.argsort(np.abs(lam))[:2 * null.shape[1]]] = True
        scale = np.abs(lam).max()
        unstable = bool(np.any((lam.real > 1e-7 * scale) & ~rigid))
        real = ~rigid & (np.abs(lam.imag) <= 1e-10 * np.abs(lam))
        keep = (lam.imag > 0) & ~rigid & ~real
        order = np.argsort(lam.imag[keep])
        lam_k, vec_k = lam[keep][order], vec[:self.dim, keep][:, order]
        weight = np.abs(vec_k) ** 2 * np.diag(self.M)[:, None]
        dominant = tuple(self.q_names[j] for j in np.argmax(weight, axis=0))
        order_r = np.argsort(np.abs(lam[real]))
        lam_r = lam[real][order_r].real
        return Modes(eigenvalues=lam, frequencies=lam_k.imag, damping_rates=-lam_k.real,
                     shapes=vec_k, dominant=dominant, unstable=unstable, rigid_count=int(rigid.sum()),
                     growth=float(lam.real[~rigid].max()) if (~rigid).any() else 0.0, null_vectors=null,
                     real_eigenvalues=lam_r, real_shapes=np.real(vec[:self.dim, real][:, order_r]),
                     rigid_eigenvalues=lam[rigid])

    def null_vectors(self, rtol=1e-9):
        """Orthonormal basis of K's null space (static rigid motions), shape (dim, n0), lengths in
        units of |R_e| so that angles and lengths weigh alike."""
        L = self.equilibrium.separation
        col = np.r_[np.ones(3), np.full(3, L), np.ones(3), np.full(self.dim - 9, L)]
        _, s, Vt = np.linalg.svd(self.K * col[None, :])
        v = Vt[s <= rtol * s[0]].T
        return v


@dataclass(frozen=True)
class Modes:
    """Eigen-analysis of the first-order linear model: every one of its 18 eigenvalues λ is in
    exactly one of three groups.

    - Oscillatory modes (one per conjugate pair, Im λ > 0), ascending in frequency:
      ``frequencies`` Im λ [rad/s], ``damping_rates`` −Re λ [1/s] (an amplitude decays as
      exp(−rate t)), :attr:`damping_ratios` −Re λ / |λ| [-], ``shapes`` (9, n) the q-part of
      each eigenvector, ``dominant`` the coordinate with the largest share of each mode's
      kinetic energy.
    - Real eigenvalues (overdamped motions, or divergences if positive): ``real_eigenvalues``
      (n_r,) [1/s], nearest 0 first, ``real_shapes`` (9, n_r) their q-parts, and
      :attr:`time_constants` −1/λ [s].
    - Zero eigenvalues: ``rigid_count`` = 2 n0 of them (each null vector of K gives two: a rigid
      displacement and its drift), ``rigid_eigenvalues`` their computed values (0 to rounding),
      ``null_vectors`` (9, n0) K's null space (see :meth:`LinearModel.null_vectors`).

    ``eigenvalues`` all 18, as computed; ``unstable`` whether any non-zero eigenvalue has a
    positive real part; ``growth`` the largest real part of the non-zero ones [1/s].
    """

    eigenvalues: np.ndarray
    frequencies: np.ndarray
    damping_rates: np.ndarray
    shapes: np.ndarray
    dominant: tuple
    unstable: bool
    rigid_count: int
    growth: float = 0.0
    null_vectors: np.ndarray = None
    real_eigenvalues: np.ndarray = field(default_factory=lambda: np.zeros(0))
    real_shapes: np.ndarray = field(default_factory=lambda: np.zeros((9, 0)))
    rigid_eigenvalues: np.ndarray = field(default_factory=lambda: np.zeros(0, complex))

    @property
    def damping_ratios(self):
        """ζ = −Re λ / |λ| of each oscillatory mode [-] (ζ < 0: it grows)."""
        return self.damping_rates / np.hypot(self.frequencies, self.damping_rates)

    @property
    def time_constants(self):
        """−1/λ of each real eigenvalue [s] (negative: the e-folding time of a divergence)."""
        return -1.0 / self.real_eigenvalues

    def distinct_frequencies(self, rtol=1e-6):
        """The distinct positive modal frequencies [rad/s], ascending."""
        out = []
        for w in self.frequencies:
            if not out or w > out[-1] * (1 + rtol):
                out.append(float(w))
        return np.array(out)


def linearize(case, equilibrium=None):
    """Build M, C, K (eqs 81-86) about ``equilibrium`` (solved if not given).

    K_c is ∇c (eq 31) at equilibrium with the φ columns post-multiplied by S⁻¹(φ_e) and the θ
    columns by U⁻¹(θ_e) (eqs 85-86). Cable damping, when given, adds Σ c_i G_iᵀ u_i u_iᵀ G_i to C.
    B_l[:, i] = AE_i L_i / l0_i² G_iᵀ u_i for a taut cable (the generalised force -t_i G_iᵀ u_i
    with ∂t_i/∂l0_i = -AE_i L_i / l0_i², eq 13), 0 for a slack one; with damping, a payout rate
    δl̇0 enters likewise through -c_i G_iᵀ u_i (docs/winches.md).
    """
    e = eqm.solve(case) if equilibrium is None else equilibrium
    if case.heavy:
        return _linearize_heavy(case, e)
    Om, m = case.Omega, case.m
    I1, I2 = case.body1.inertia, case.body2.inertia
    C1, Kd1 = _rotational_blocks(I1, Om * e.A[:, 2])     # Ω_1e = A_e (0, 0, Ω), eq 73
    C2, Kd2 = _rotational_blocks(I2, Om * e.B[:, 2])
    Ct = np.array([[0.0, -2 * m * Om, 0.0], [2 * m * Om, 0.0, 0.0], [0.0, 0.0, 0.0]])   # eq 8
    Kt = np.diag([-m * Om**2, -m * Om**2, 0.0])
    M = mass_matrix(case)                                                              # eq 81
    C = block_diag(C1, Ct, C2)                                                         # eq 82
    K_d = block_diag(Kd1, Kt, Kd2)                                                     # eq 83
    active = e.active
    K_c = eqm.grad_c(case, np.array(e.p), active)
    K_c[:, 0:3] = K_c[:, 0:3] @ np.linalg.inv(S_matrix(e.phi))                         # eq 85
    K_c[:, 6:9] = K_c[:, 6:9] @ np.linalg.inv(S_matrix(e.theta))                       # eq 86
    G = cable_jacobians(case, e)
    l, L = cables.geometry(case.a, case.b, e.A, e.B, e.R)
    unit = l / L[:, None]
    c = np.where(active, case.damping, 0.0)
    C = C + np.einsum("n,nki,nk,nl,nlj->ij", c, G, unit, unit, G)
    B_u = np.zeros((9, 6))
    B_u[0:3, 0:3] = np.eye(3)
    B_u[6:9, 3:6] = np.eye(3)
    B_l = np.einsum("n,nki,nk->in", np.where(active, case.AE * L / case.l0**2, 0.0), G, unit)
    return LinearModel(case=case, equilibrium=e, M=M, C=C, K=K_d + K_c, K_d=K_d, K_c=K_c,
                       B_u=B_u, B_l=B_l, G=G, unit=unit)


def mass_matrix(case):
    """M of the linear model (eq 81): diag(I1, m E, I2), with heavy cables (docs/cables.md) then
    μ_j E for each node; the same at every spin rate."""
    ch = chains.chains(case) if case.heavy else None
    nodes = [] if ch is None else [mu * np.eye(3) for mu in ch.mu]
    return block_diag(case.body1.inertia, case.m * np.eye(3), case.body2.inertia, *nodes)


def node_names(counts):
    """Names of the nodes' coordinates in q, ``counts`` the interior nodes of each cable
    (chains.node_counts): "cable2.node3.x" (cable and node from 1)."""
    return tuple(f"cable{i + 1}.node{j + 1}.{c}" for i in range(len(counts)) for j in range(counts[i]) for c in "xyz")


def _linearize_heavy(case, e):
    """M, C, K, B_u, B_l with heavy cables (docs/cables.md), q = (φ', r, θ', x'), dim 9 + 3n:
    M = diag(I1, m E, I2, μ_j E); C and K_d the bodies' blocks of eqs 77, 82-83 and eq 8's
    Coriolis and centrifugal terms for each node (μ_j in place of m); K_c and the segments'
    damping from chains.stiffness_partials at the equilibrium; B_l[:, i] the generalised force
    of a change of cable i's l0 (each of its segments' l0 by δl0_i / M_i)."""
    ch = chains.chains(case)
    Om, m = case.Omega, case.m
    I1, I2 = case.body1.inertia, case.body2.inertia
    C1, Kd1 = _rotational_blocks(I1, Om * e.A[:, 2])
    C2, Kd2 = _rotational_blocks(I2, Om * e.B[:, 2])

    def translation(mass):                  # eq 8's Coriolis and centrifugal blocks
        return (np.array([[0.0, -2 * mass * Om, 0.0], [2 * mass * Om, 0.0, 0.0], [0.0, 0.0, 0.0]]),
                np.diag([-mass * Om**2, -mass * Om**2, 0.0]))

    Ct, Kt = translation(m)
    nodes = [translation(mu) for mu in ch.mu]
    M = mass_matrix(case)
    C = block_diag(C1, Ct, C2, *[c for c, _ in nodes])
    K_d = block_diag(Kd1, Kt, Kd2, *[k for _, k in nodes])
    P = chains.points(ch, case.a, case.b, e.A, e.B, e.R, np.asarray(e.nodes))
    l = P[ch.to] - P[ch.frm]
    L = np.linalg.norm(l, axis=1)
    unit = l / L[:, None]
    Ms = ch.M[ch.cable]
    AE, l0, c = case.AE[ch.cable], case.l0[ch.cable] / Ms, case.damping[ch.cable] * Ms
    Kseg = chains.axial_stiffness(AE, l0, l, L, np.ones(ch.S, bool))
    K_c, C_c = chains.stiffness_partials(ch, case.a, case.b, e.A, e.B, P, unit * e.segment_tensions[:, None], Kseg,
                                         c[:, None, None] * unit[:, :, None] * unit[:, None, :])
    G, W = chains.point_maps(ch, case.a, case.b, e.A, e.B)
    Gs = G[ch.to] - G[ch.frm]
    Es = W[ch.frm] - W[ch.to]
    B_u = np.zeros((len(M), 6))
    B_u[0:3, 0:3] = np.eye(3)
    B_u[6:9, 3:6] = np.eye(3)
    B_l = np.zeros((len(M), case.N))
    np.add.at(B_l.T, ch.cable, (np.einsum("sia,sa->si", Es, unit) * (-AE * L / (l0**2 * Ms))[:, None]))
    return LinearModel(case=case, equilibrium=e, M=M, C=C + C_c, K=K_d + K_c, K_d=K_d, K_c=K_c, B_u=B_u, B_l=B_l,
                       G=Gs, unit=unit, q_names=Q_NAMES + node_names(ch.M - 1))


class StringMode(NamedTuple):
    """What a mode of a heavy-cable model is on the cables (:func:`string_mode`): the cable
    (from 1) whose nodes carry the most kinetic energy, its share of the mode's kinetic energy,
    the direction its nodes move in (``"in plane"``: lateral in the spin plane, ``"out of plane"``:
    lateral along the spin axis's part normal to the chord, ``"axial"``: along the chord) and
    the harmonic j (loops along the cable: sign changes of the lateral displacement + 1)."""

    cable: int
    share: float
    direction: str
    j: int


def string_mode(lm, shape):
    """:class:`StringMode` of a mode shape (dim,), or None if the nodes carry under half of its
    kinetic energy (or the model has no nodes)."""
    if not lm.is_heavy:
        return None
    case = lm.case
    ch, frames = lm.chord_frames
    energy = np.abs(shape) ** 2 * np.diag(lm.M)
    total = energy.sum()
    per_node = energy[9:].reshape(ch.n, 3).sum(axis=1)
    per_cable = np.bincount(ch.node_cable, per_node, minlength=case.N)
    if per_cable.sum() < 0.5 * total:
        return None
    i = int(np.argmax(per_cable))
    start = ch.node_slices()
    d = shape[9:].reshape(ch.n, 3)[start[i]:start[i + 1]]
    d = np.real(d * np.exp(-1j * np.angle(d.ravel()[np.argmax(np.abs(d.ravel()))])))
    u, p, z = frames[i]
    parts = {"axial": d @ u, "in plane": d @ p, "out of plane": d @ z}
    direction = max(parts, key=lambda k: np.sum(parts[k] ** 2))
    s = parts[direction]
    s = s[np.abs(s) > 1e-6 * np.abs(s).max()]
    return StringMode(cable=i + 1, share=float(per_cable[i] / total), direction=direction,
                      j=int(np.sum(np.diff(np.sign(s)) != 0)) + 1)
