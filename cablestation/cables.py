"""Cable vectors, tensions, forces and torques, and their partials, for all N cables at once.

Arrays of cables have shape (N, 3) (attachments a in body-1 axes, b in body-2 axes) or (N,).
Sign conventions (Fig. 2): l_i points from body 1 to body 2; F_i acts on body 1, -F_i on body 2.
"""

import math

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


def geometry(a, b, A, B, R):
    """Cable vectors l_i = R + Bᵀ b_i - Aᵀ a_i (eq 15), shape (N, 3), and lengths L_i, shape (N,).

    The one home of the cable geometry (works for complex R, A, B: complex-step derivatives).
    """
    l = vectors(stack(a, b), np.vstack([A, B]), R)
    return l, np.sqrt(np.sum(l * l, axis=1))


def tensions(AE, l0, L, tension_only, damping=None, Ldot=None, l0dot=None, alive=None):
    """Axial tensions t_i = AE_i (L_i - l0_i) / l0_i + c_i (dL_i/dt - dl0_i/dt) [N] (eq 13 with
    the unstretched length l0 of a winch and optional damping on the strain rate).

    With ``tension_only`` a cable carries no compression: t_i = max(t_i, 0), and a cable
    shorter than l0 is slack whatever its rate. A cable not ``alive`` (cut) carries nothing.
    Arrays broadcast: (N,) or (n, N).
    """
    stretch = L - l0
    t = AE / l0 * stretch
    if Ldot is not None:
        t = t + damping * (Ldot if l0dot is None else Ldot - l0dot)
        if tension_only:
            t = np.where(stretch > 0.0, np.maximum(t, 0.0), 0.0)
    elif tension_only:
        t = np.maximum(t, 0.0)
    return t if alive is None else np.where(alive, t, 0.0)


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


def force_partials(a, b, k, l0, A, B, P, Q, l, L, t=None):
    """Partials of F_i, T_1i, T_2i with respect to φ, R, θ, summed over cables (eqs 54-67).

    Cables are the two-sided springs of eq 13 (give k_i = 0 to leave one out). P, Q are ∂A/∂φ
    and ∂B/∂θ (eqs 42, 44), shape (3, 3, 3). With tensions ``t`` (N,) given, the partials are
    those at fixed tension, F_i = t_i l_i / L_i (∂F/∂l = t (δ - u uᵀ) / L; ``k``, ``l0`` unused).
    Returns a dict of 3x3 blocks keyed like ``"T1_phi"`` (∂T1/∂φ).
    """
    ratio = 1.0 - l0 / L
    u = l / L[:, None]
    uu = u[:, :, None] * u[:, None, :]
    if t is None:
        # eq 54: ∂F/∂R = ∂F/∂l = k[(1 - l0/L) δ + l0 l lᵀ / L³]
        dF_dl = k[:, None, None] * (ratio[:, None, None] * np.eye(3) + (l0 / L)[:, None, None] * uu)
        F = (k * ratio)[:, None] * l                   # eq 45
    else:
        dF_dl = (t / L)[:, None, None] * (np.eye(3) - uu)
        F = (t / L)[:, None] * l
    dl_dphi = -np.einsum("jlm,nj->nlm", P, a)          # eq 56
    dl_dtheta = np.einsum("jlm,nj->nlm", Q, b)         # from eq 48
    dF_dphi = dF_dl @ dl_dphi                          # eq 58
    dF_dtheta = dF_dl @ dl_dtheta                      # eq 59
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


def length_partials(a, b, P, Q, l, L):
    """∂L_i/∂p = u_iᵀ ∂l_i/∂p for p = (φ, R, θ), shape (N, 9) (eqs 15, 56, 48)."""
    u = l / L[:, None]
    dl_dphi = -np.einsum("jlm,nj->nlm", P, a)
    dl_dtheta = np.einsum("jlm,nj->nlm", Q, b)
    return np.hstack([np.einsum("nl,nlm->nm", u, dl_dphi), u, np.einsum("nl,nlm->nm", u, dl_dtheta)])


def _skew_rows(v):
    """Skew matrices of each row of v (N, 3); shape (N, 3, 3)."""
    z = np.zeros(len(v))
    x, y, w = v.T
    return np.stack([np.stack([z, -w, y], -1), np.stack([w, z, -x], -1), np.stack([-y, x, z], -1)], 1)


def scalar_table(a, b, AE, l0, l0dot, damping, alive):
    """Per-cable tuples of plain floats for :func:`resultants_scalar` (cut cables left out)."""
    return [(tuple(ai), tuple(bi), float(Ei), float(li), float(di), float(ci))
            for ai, bi, Ei, li, di, ci, ok in zip(np.asarray(a).tolist(), np.asarray(b).tolist(), AE, l0, l0dot,
                                                  damping, alive, strict=True) if ok]


def resultants_scalar(table, A, B, R, tension_only, rates=None, tau=0.0):
    """F, T1, T2 as :func:`resultants` (eqs 11-15 with :func:`tensions`), on plain floats.

    The same physics cable by cable: for a few cables numpy's per-call overhead costs more
    than the arithmetic, and this form is about 2.5 times faster (benchmarks/bench_core.py).
    ``A``, ``B`` are nested 3x3 lists; ``rates`` = (Ṙ, ω1 - AΩẑ, ω2 - BΩẑ) as 3-lists when
    cables are damped (for dL/dt), else None; ``tau`` = t - t_ref, the time since the winch
    inputs were set (l0_i(t) = l0_i + l0dot_i tau).
    """
    (a00, a01, a02), (a10, a11, a12), (a20, a21, a22) = A
    (b00, b01, b02), (b10, b11, b12), (b20, b21, b22) = B
    Rx, Ry, Rz = R
    Fx = Fy = Fz = T1x = T1y = T1z = T2x = T2y = T2z = 0.0
    for (ax, ay, az), (bx, by, bz), AE, l0r, l0dot, c in table:
        l0 = l0r + l0dot * tau
        # eq 15: l = R + Bᵀ b - Aᵀ a
        lx = Rx + b00 * bx + b10 * by + b20 * bz - (a00 * ax + a10 * ay + a20 * az)
        ly = Ry + b01 * bx + b11 * by + b21 * bz - (a01 * ax + a11 * ay + a21 * az)
        lz = Rz + b02 * bx + b12 * by + b22 * bz - (a02 * ax + a12 * ay + a22 * az)
        L = math.sqrt(lx * lx + ly * ly + lz * lz)
        t = AE / l0 * (L - l0)
        if rates is not None and c:
            (vx, vy, vz), (p1, p2, p3), (r1, r2, r3) = rates
            # dl/dt = Ṙ + Bᵀ(ω2' × b) - Aᵀ(ω1' × a)
            ux, uy, uz = r2 * bz - r3 * by, r3 * bx - r1 * bz, r1 * by - r2 * bx
            sx, sy, sz = p2 * az - p3 * ay, p3 * ax - p1 * az, p1 * ay - p2 * ax
            dx = vx + b00 * ux + b10 * uy + b20 * uz - (a00 * sx + a10 * sy + a20 * sz)
            dy = vy + b01 * ux + b11 * uy + b21 * uz - (a01 * sx + a11 * sy + a21 * sz)
            dz = vz + b02 * ux + b12 * uy + b22 * uz - (a02 * sx + a12 * sy + a22 * sz)
            t += c * ((lx * dx + ly * dy + lz * dz) / L - l0dot)
        if tension_only and (t <= 0.0 or L <= l0):
            continue
        f = t / L                                           # eq 13
        fx, fy, fz = f * lx, f * ly, f * lz
        Fx += fx
        Fy += fy
        Fz += fz
        gx, gy, gz = a00 * fx + a01 * fy + a02 * fz, a10 * fx + a11 * fy + a12 * fz, a20 * fx + a21 * fy + a22 * fz
        T1x += ay * gz - az * gy                            # eq 11: a × A F
        T1y += az * gx - ax * gz
        T1z += ax * gy - ay * gx
        hx, hy, hz = b00 * fx + b01 * fy + b02 * fz, b10 * fx + b11 * fy + b12 * fz, b20 * fx + b21 * fy + b22 * fz
        T2x -= by * hz - bz * hy                            # eq 12: -b × B F
        T2y -= bz * hx - bx * hz
        T2z -= bx * hy - by * hx
    return [Fx, Fy, Fz], [T1x, T1y, T1z], [T2x, T2y, T2z]
