"""The linear model M q'' + C q' + K q = B_u u + B_l δl0 about an equilibrium (eqs 68-87), and
its modes.

q = (φ'1, φ'2, φ'3, r_x, r_y, r_z, θ'1, θ'2, θ'3): small rotations about each body's axes
(A = (E - φ̃') A_e, eqs 70-71) and r = R - R_e; u = (T1, T2), external torques in body axes;
δl0 (N,) the changes of the cables' unstretched lengths (winches, docs/winches.md).
"""

from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np

from . import cables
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

    def state_space(self) -> StateSpace:
        """The first-order form x' = F x + G_u u of eq 87 with x = (q, q'); see :class:`StateSpace`."""
        Minv = np.linalg.inv(self.M)
        F = np.block([[np.zeros((9, 9)), np.eye(9)], [-Minv @ self.K, -Minv @ self.C]])
        G_u = np.vstack([np.zeros((9, 6)), Minv @ self.B_u])
        return StateSpace(F, G_u)

    def tensions(self, q, qdot):
        """Cable tensions to first order in q, q' [N]; q, qdot shape (..., 9) -> (..., N)."""
        case, active = self.case, self.equilibrium.active
        dL = np.einsum("ni,nij,...j->...n", self.unit, self.G, q)
        dLdot = np.einsum("ni,nij,...j->...n", self.unit, self.G, qdot)
        t = self.equilibrium.tensions + case.k * dL + case.damping * dLdot
        return np.where(active, t, 0.0)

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
        lam_k, vec_k = lam[keep][order], vec[:9, keep][:, order]
        weight = np.abs(vec_k) ** 2 * np.diag(self.M)[:, None]
        dominant = tuple(self.q_names[j] for j in np.argmax(weight, axis=0))
        order_r = np.argsort(np.abs(lam[real]))
        lam_r = lam[real][order_r].real
        return Modes(eigenvalues=lam, frequencies=lam_k.imag, damping_rates=-lam_k.real,
                     shapes=vec_k, dominant=dominant, unstable=unstable, rigid_count=int(rigid.sum()),
                     growth=float(lam.real[~rigid].max()) if (~rigid).any() else 0.0, null_vectors=null,
                     real_eigenvalues=lam_r, real_shapes=np.real(vec[:9, real][:, order_r]),
                     rigid_eigenvalues=lam[rigid])

    def null_vectors(self, rtol=1e-9):
        """Orthonormal basis of K's null space (static rigid motions), shape (9, n0), lengths in
        units of |R_e| so that angles and lengths weigh alike."""
        col = np.r_[np.ones(3), np.full(3, self.equilibrium.separation), np.ones(3)]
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
    Om, m = case.Omega, case.m
    I1, I2 = case.body1.inertia, case.body2.inertia
    C1, Kd1 = _rotational_blocks(I1, Om * e.A[:, 2])     # Ω_1e = A_e (0, 0, Ω), eq 73
    C2, Kd2 = _rotational_blocks(I2, Om * e.B[:, 2])
    Ct = np.array([[0.0, -2 * m * Om, 0.0], [2 * m * Om, 0.0, 0.0], [0.0, 0.0, 0.0]])   # eq 8
    Kt = np.diag([-m * Om**2, -m * Om**2, 0.0])
    M = block_diag(I1, m * np.eye(3), I2)                                              # eq 81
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
