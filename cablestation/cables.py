"""Cable vectors, tensions, forces and torques, and their partials, for all N cables at once.

Arrays of cables have shape (N, 3) (attachments a in body-1 axes, b in body-2 axes) or (N,).
Sign conventions (Fig. 2): l_i points from body 1 to body 2; F_i acts on body 1, -F_i on body 2.
"""

import numpy as np


def stack(a, b):
    """Attachments side by side, ab = [-a | b], shape (N, 6), for :func:`vectors` and
    :func:`resultants` (one matrix product serves both bodies)."""
    return np.hstack([-np.asarray(a), np.asarray(b)])


def vectors(ab, AB, R):
    """Cable vectors in the spin frame, l_i = R + Bᵀ b_i - Aᵀ a_i (eq 15); shape (N, 3).

    ``ab`` from :func:`stack`; ``AB`` = [A; B], shape (6, 3).
    """
    return R + ab @ AB


def tensions(k, l0, L, tension_only, damping=None, Ldot=None):
    """Axial tensions t_i = k_i (L_i - l0_i) + c_i dL_i/dt [N] (eq 13 plus optional damping).

    With ``tension_only`` a cable carries no compression: t_i = max(t_i, 0), and a cable
    shorter than l0 is slack whatever its rate.
    """
    stretch = L - l0
    t = k * stretch
    if Ldot is not None:
        t = t + damping * Ldot
        if tension_only:
            return np.where(stretch > 0.0, np.maximum(t, 0.0), 0.0)
    if tension_only:
        return np.maximum(t, 0.0)
    return t


def resultants(ab, AB, F):
    """Resultant force F = Σ F_i (spin frame) and torques T1 = Σ a_i × A F_i (eq 11),
    T2 = -Σ b_i × B F_i (eq 12), in body axes; three lists of 3 numbers.

    Σ a_i × g_i is read off the antisymmetric part of Σ a_i g_iᵀ = aᵀ F Aᵀ: one batched 3x3
    product for both bodies instead of 2N cross products (at small N the cost is numpy's
    per-call overhead, not arithmetic).
    """
    M = (ab.T @ F).reshape(2, 3, 3) @ AB.reshape(2, 3, 3).transpose(0, 2, 1)
    (m00, m01, m02), (m10, m11, m12), (m20, m21, m22) = M[0].tolist()
    T1 = [m21 - m12, m02 - m20, m10 - m01]       # -vee(M[0]), M[0] = -aᵀ F Aᵀ
    (m00, m01, m02), (m10, m11, m12), (m20, m21, m22) = M[1].tolist()
    T2 = [m21 - m12, m02 - m20, m10 - m01]       # -vee(M[1]), M[1] = bᵀ F Bᵀ
    return F.sum(axis=0).tolist(), T1, T2


def forces(case, A, B, R):
    """Static cable state at attitudes A, B and separation R.

    Returns
    -------
    l : ndarray (N, 3)   cable vectors [m]
    L : ndarray (N,)     lengths [m]
    t : ndarray (N,)     tensions [N]
    F : ndarray (N, 3)   forces on body 1, spin frame [N] (eq 13)
    """
    l = vectors(stack(case.a, case.b), np.vstack([A, B]), R)
    L = np.sqrt(np.sum(l * l, axis=1))
    t = tensions(case.k, case.l0, L, case.tension_only)
    return l, L, t, l * (t / L)[:, None]


def force_partials(a, b, k, l0, A, B, P, Q, l, L):
    """Partials of F_i, T_1i, T_2i with respect to φ, R, θ, summed over cables (eqs 54-67).

    Cables are the two-sided springs of eq 13 (give k_i = 0 to leave one out). P, Q are ∂A/∂φ
    and ∂B/∂θ (eqs 42, 44), shape (3, 3, 3). Returns a dict of 3x3 blocks keyed like
    ``"T1_phi"`` (∂T1/∂φ).
    """
    ratio = 1.0 - l0 / L
    kt = k
    u = l / L[:, None]
    # eq 54: ∂F/∂R = ∂F/∂l = k[(1 - l0/L) δ + l0 l lᵀ / L³]
    dF_dl = kt[:, None, None] * (ratio[:, None, None] * np.eye(3)
                                 + (l0 / L)[:, None, None] * u[:, :, None] * u[:, None, :])
    dl_dphi = -np.einsum("jlm,nj->nlm", P, a)          # eq 56
    dl_dtheta = np.einsum("jlm,nj->nlm", Q, b)         # from eq 48
    dF_dphi = dF_dl @ dl_dphi                          # eq 58
    dF_dtheta = dF_dl @ dl_dtheta                      # eq 59
    F = (kt * ratio)[:, None] * l                      # eq 45
    ta = _skew_rows(a) @ A                             # ã A, (N, 3, 3)
    tb = _skew_rows(b) @ B
    Pf = np.einsum("klm,nl->nkm", P, F)                # P_klm F_l
    Qf = np.einsum("klm,nl->nkm", Q, F)
    return {
        "F_R": dF_dl.sum(0), "F_phi": dF_dphi.sum(0), "F_theta": dF_dtheta.sum(0),
        "T1_R": (ta @ dF_dl).sum(0),                                     # eq 62
        "T1_theta": (ta @ dF_dtheta).sum(0),                             # eq 64
        "T1_phi": (ta @ dF_dphi + _skew_rows(a) @ Pf).sum(0),            # eq 66
        "T2_R": -(tb @ dF_dl).sum(0),                                    # eq 63
        "T2_phi": -(tb @ dF_dphi).sum(0),                                # eq 65
        "T2_theta": -(tb @ dF_dtheta + _skew_rows(b) @ Qf).sum(0),       # eq 67
    }


def _skew_rows(v):
    """Skew matrices of each row of v (N, 3); shape (N, 3, 3)."""
    z = np.zeros(len(v))
    x, y, w = v.T
    return np.stack([np.stack([z, -w, y], -1), np.stack([w, z, -x], -1), np.stack([-y, x, z], -1)], 1)
