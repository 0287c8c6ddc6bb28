"""The linear model about a steady spin (eqs 68-87), its exact zero-order-hold map and its
outputs, for the compiled core: plain functions on numpy arrays and math, no exceptions on
reachable paths (status codes), compiled by numba or run as plain Python.

The statement of reference is :func:`cablestation.linear.linearize` (M, C, K, B_u, B_l),
:func:`cablestation.responses.linear_propagator` (Φ, Γ) and
:func:`cablestation.responses.linear_outputs`; tests/test_core_linear.py holds these functions
equal to them. The equilibrium comes in as p (9,) = (φ1, φ2, φ3, R, θ1, θ2, θ3), the Euler
angles of :func:`cablestation.rotations.euler123`, and ``active`` (N,), 1.0 for a cable that
carries load at equilibrium, 0.0 for a slack one; the parameters as the kernel's flat P.

q = (φ'1, φ'2, φ'3, r_x, r_y, r_z, θ'1, θ'2, θ'3) as in :mod:`cablestation.linear`; the
first-order state is x = (q, q') (18,), the input u = (T1, T2) (6,).
"""

import math

import numpy as np

from cablestation.core.kernel import (
    C_AE,
    C_ALIVE,
    C_C,
    C_L0,
    CAB,
    P_CAB,
    P_I1,
    P_I2,
    P_M,
    P_NC,
    P_OM,
    cable_vector,
)

NQ = 9                      # q
NX = 18                     # x = (q, q')
NU = 6                      # u = (T1, T2)
NA = NX + NU                # the augmented matrix [[F, G], [0, 0]] of linear_map
MAP_WORK = 7                # linear_map's work: MAP_WORK matrices of NA x NA
PADE13 = (64764752532480000.0, 32382376266240000.0, 7771770303897600.0, 1187353796428800.0, 129060195264000.0,
          10559470521600.0, 670442572800.0, 33522128640.0, 1323241920.0, 40840800.0, 960960.0, 16380.0, 182.0,
          1.0)
THETA13 = 5.371920351148152  # the 1-norm up to which Padé(13) is exact to double precision (Higham 2005)

# status codes
LIN_OK, LIN_GIMBAL, LIN_ZERO_LENGTH, LIN_SINGULAR, LIN_NONFINITE = 0, 1, 2, 3, 4
"""OK; cos φ2 or cos θ2 = 0 (S of eq 69 singular); a cable of zero length at p; M (or the Padé
denominator) singular; a non-finite step h or result."""


# ---------------------------------------------------------------- rotations
def euler123_fill(phi1, phi2, phi3, A, D):
    """A[:] = A(φ) of the (1,2,3) sequence (eq 9, as rotations.euler123) and D[i, j, k] =
    ∂A_ij/∂φ_k (eq 42, as rotations.euler123_partials)."""
    c1, c2, c3 = math.cos(phi1), math.cos(phi2), math.cos(phi3)
    s1, s2, s3 = math.sin(phi1), math.sin(phi2), math.sin(phi3)
    A[0, 0], A[0, 1], A[0, 2] = c2 * c3, c1 * s3 + s1 * s2 * c3, s1 * s3 - c1 * s2 * c3
    A[1, 0], A[1, 1], A[1, 2] = -c2 * s3, c1 * c3 - s1 * s2 * s3, s1 * c3 + c1 * s2 * s3
    A[2, 0], A[2, 1], A[2, 2] = s2, -s1 * c2, c1 * c2
    D[0, 0, 0], D[0, 1, 0], D[0, 2, 0] = 0.0, -s1 * s3 + c1 * s2 * c3, c1 * s3 + s1 * s2 * c3
    D[1, 0, 0], D[1, 1, 0], D[1, 2, 0] = 0.0, -s1 * c3 - c1 * s2 * s3, c1 * c3 - s1 * s2 * s3
    D[2, 0, 0], D[2, 1, 0], D[2, 2, 0] = 0.0, -c1 * c2, -s1 * c2
    D[0, 0, 1], D[0, 1, 1], D[0, 2, 1] = -s2 * c3, s1 * c2 * c3, -c1 * c2 * c3
    D[1, 0, 1], D[1, 1, 1], D[1, 2, 1] = s2 * s3, -s1 * c2 * s3, c1 * c2 * s3
    D[2, 0, 1], D[2, 1, 1], D[2, 2, 1] = c2, s1 * s2, -c1 * s2
    D[0, 0, 2], D[0, 1, 2], D[0, 2, 2] = -c2 * s3, c1 * c3 - s1 * s2 * s3, s1 * c3 + c1 * s2 * s3
    D[1, 0, 2], D[1, 1, 2], D[1, 2, 2] = -c2 * c3, -c1 * s3 - s1 * s2 * c3, -s1 * s3 + c1 * s2 * c3
    D[2, 0, 2], D[2, 1, 2], D[2, 2, 2] = 0.0, 0.0, 0.0


def s_inverse_columns(K, o, phi2, phi3):
    """K[:, o:o+3] = K[:, o:o+3] S⁻¹(φ) (eqs 85, 86), S of eq 69, S⁻¹ = [[c3, -s3, 0],
    [s3 c2, c3 c2, 0], [-s2 c3, s2 s3, c2]] / c2. Returns LIN_GIMBAL where c2 = 0."""
    c2, c3 = math.cos(phi2), math.cos(phi3)
    s2, s3 = math.sin(phi2), math.sin(phi3)
    if c2 == 0.0:
        return LIN_GIMBAL
    i00, i01 = c3 / c2, -s3 / c2
    i10, i11 = s3, c3
    i20, i21 = -s2 * c3 / c2, s2 * s3 / c2
    for r in range(NQ):
        k0, k1, k2 = K[r, o], K[r, o + 1], K[r, o + 2]
        K[r, o] = k0 * i00 + k1 * i10 + k2 * i20
        K[r, o + 1] = k0 * i01 + k1 * i11 + k2 * i21
        K[r, o + 2] = k2
    return LIN_OK


# ---------------------------------------------------------------- the linear model
def rotational_blocks(P, oI, Om, A, M, C, K, o):
    """Body blocks at rows and columns o:o+3 (eqs 77, 81-83): M = I, and C += I Ω̃ + Ω̃ I - H̃,
    K += Ω̃ I Ω̃ - H̃ Ω̃ with Ω_e = A_e (0, 0, Ω) (eq 73) and H = I Ω_e (eq 78)."""
    W = np.empty((3, 3))
    H = np.empty((3, 3))
    IW = np.empty((3, 3))
    w0, w1, w2 = Om * A[0, 2], Om * A[1, 2], Om * A[2, 2]
    h = np.empty(3)
    for r in range(3):
        h[r] = P[oI + 3 * r] * w0 + P[oI + 3 * r + 1] * w1 + P[oI + 3 * r + 2] * w2
    skew_fill(w0, w1, w2, W)
    skew_fill(h[0], h[1], h[2], H)
    for r in range(3):
        for c in range(3):
            acc = 0.0
            for k in range(3):
                acc += P[oI + 3 * r + k] * W[k, c]
            IW[r, c] = acc
    for r in range(3):
        for c in range(3):
            wi = 0.0
            wiw = 0.0
            hw = 0.0
            for k in range(3):
                wi += W[r, k] * P[oI + 3 * k + c]
                wiw += W[r, k] * IW[k, c]
                hw += H[r, k] * W[k, c]
            M[o + r, o + c] = P[oI + 3 * r + c]
            C[o + r, o + c] += IW[r, c] + wi - H[r, c]
            K[o + r, o + c] += wiw - hw


def skew_fill(x, y, z, S):
    """S[:] = ṽ for v = (x, y, z): ṽ u = v × u."""
    S[0, 0], S[0, 1], S[0, 2] = 0.0, -z, y
    S[1, 0], S[1, 1], S[1, 2] = z, 0.0, -x
    S[2, 0], S[2, 1], S[2, 2] = -y, x, 0.0


def cable_row(P, i, A, B, ux, uy, uz, g):
    """g[:] = G_iᵀ u_i (9,), G_i = ∂l_i/∂q = [A_eᵀ ã_i, E, -B_eᵀ b̃_i] (from eqs 15, 71), u_i the
    unit vector of cable i: g = ((A u) × a, u, b × (B u)), the change of L_i per unit q."""
    o = P_CAB + CAB * i
    ax, ay, az, bx, by, bz = P[o], P[o + 1], P[o + 2], P[o + 3], P[o + 4], P[o + 5]
    gx = A[0, 0] * ux + A[0, 1] * uy + A[0, 2] * uz
    gy = A[1, 0] * ux + A[1, 1] * uy + A[1, 2] * uz
    gz = A[2, 0] * ux + A[2, 1] * uy + A[2, 2] * uz
    hx = B[0, 0] * ux + B[0, 1] * uy + B[0, 2] * uz
    hy = B[1, 0] * ux + B[1, 1] * uy + B[1, 2] * uz
    hz = B[2, 0] * ux + B[2, 1] * uy + B[2, 2] * uz
    g[0], g[1], g[2] = gy * az - gz * ay, gz * ax - gx * az, gx * ay - gy * ax
    g[3], g[4], g[5] = ux, uy, uz
    g[6], g[7], g[8] = by * hz - bz * hy, bz * hx - bx * hz, bx * hy - by * hx


def carries(P, i, active):
    """Cable i carries load in the linear model: active at equilibrium and not cut."""
    return active[i] != 0.0 and P[P_CAB + CAB * i + C_ALIVE] != 0.0


def linear_model(P, p, active, M, C, K, Bu, Bl):
    """M, C, K (9, 9), B_u (9, 6) and B_l (9, N) of M q'' + C q' + K q = B_u u + B_l δl0 about
    the equilibrium p (eqs 68-87), as :func:`cablestation.linear.linearize` builds them.

    M = diag(I1, m E, I2) (eq 81); C = diag(C1, C_t, C2) (eqs 77, 82) plus Σ c_i g_i g_iᵀ of the
    damped cables; K = K_d + K_c, K_d = diag(K_d1, K_t, K_d2) (eq 83) and K_c the cables' part
    ∇c of the residual's Jacobian (eqs 31, 54-67) with its φ columns post-multiplied by S⁻¹(φ_e)
    and its θ columns by U⁻¹(θ_e) (eqs 85-86); B_l[:, i] = AE_i L_i / l0_i² g_i (∂t_i/∂l0_i, eq 13),
    g_i = G_iᵀ u_i (:func:`cable_row`). Cables are the two-sided springs of eq 13 with the l0
    of P; those not active (``active[i] == 0``) or cut carry nothing.

    Parameters
    ----------
    P : ndarray
        The kernel's flat parameters (:func:`cablestation.core.kernel.params`).
    p : ndarray, shape (9,)
        The equilibrium (φ, R, θ) [rad, m, rad].
    active : ndarray, shape (N,)
        1.0 for a cable that carries load at equilibrium, 0.0 for a slack one.
    M, C, K, Bu, Bl : ndarray, shapes (9, 9), (9, 9), (9, 9), (9, 6), (9, N)
        Filled [SI].

    Returns
    -------
    int
        LIN_OK, LIN_GIMBAL or LIN_ZERO_LENGTH.
    """
    Om, m, n = P[P_OM], P[P_M], int(P[P_NC])
    A, B = np.empty((3, 3)), np.empty((3, 3))
    dA, dB = np.empty((3, 3, 3)), np.empty((3, 3, 3))
    euler123_fill(p[0], p[1], p[2], A, dA)
    euler123_fill(p[6], p[7], p[8], B, dB)
    M[:, :] = 0.0
    C[:, :] = 0.0
    K[:, :] = 0.0
    Bu[:, :] = 0.0
    Bl[:, :] = 0.0
    # K_c first: its columns are post-multiplied by S⁻¹ before K_d is added
    y = np.zeros(10)                      # R where kernel.cable_vector reads it, y[7:10]
    y[7], y[8], y[9] = p[3], p[4], p[5]
    Dl = np.empty((3, 3))                 # ∂F_i/∂l (eq 54)
    Jl = np.empty((3, NQ))                # ∂l_i/∂(φ, R, θ) (eqs 15, 56, 48)
    dF = np.empty((3, NQ))                # ∂F_i/∂(φ, R, θ) (eqs 54, 58, 59)
    g = np.empty(NQ)
    for i in range(n):
        if not carries(P, i, active):
            continue
        o = P_CAB + CAB * i
        ax, ay, az, bx, by, bz = P[o], P[o + 1], P[o + 2], P[o + 3], P[o + 4], P[o + 5]
        AE, l0, c = P[o + C_AE], P[o + C_L0], P[o + C_C]
        k = AE / l0
        lx, ly, lz, L = cable_vector(P, i, A, B, y)
        if L == 0.0:
            return LIN_ZERO_LENGTH
        ux, uy, uz = lx / L, ly / L, lz / L
        ratio, s = 1.0 - l0 / L, l0 / L
        Fx, Fy, Fz = k * ratio * lx, k * ratio * ly, k * ratio * lz            # eq 45
        u = (ux, uy, uz)
        for r in range(3):
            for cc in range(3):
                Dl[r, cc] = k * ((ratio if r == cc else 0.0) + s * u[r] * u[cc])
            for mm in range(3):
                Jl[r, mm] = -(dA[0, r, mm] * ax + dA[1, r, mm] * ay + dA[2, r, mm] * az)    # eq 56
                Jl[r, 3 + mm] = 1.0 if r == mm else 0.0
                Jl[r, 6 + mm] = dB[0, r, mm] * bx + dB[1, r, mm] * by + dB[2, r, mm] * bz
        for r in range(3):
            for cc in range(NQ):
                dF[r, cc] = Dl[r, 0] * Jl[0, cc] + Dl[r, 1] * Jl[1, cc] + Dl[r, 2] * Jl[2, cc]
        for cc in range(NQ):
            # ∂(A F)/∂q and ∂(B F)/∂q at fixed attitude; the attitude's own part below
            gx = A[0, 0] * dF[0, cc] + A[0, 1] * dF[1, cc] + A[0, 2] * dF[2, cc]
            gy = A[1, 0] * dF[0, cc] + A[1, 1] * dF[1, cc] + A[1, 2] * dF[2, cc]
            gz = A[2, 0] * dF[0, cc] + A[2, 1] * dF[1, cc] + A[2, 2] * dF[2, cc]
            hx = B[0, 0] * dF[0, cc] + B[0, 1] * dF[1, cc] + B[0, 2] * dF[2, cc]
            hy = B[1, 0] * dF[0, cc] + B[1, 1] * dF[1, cc] + B[1, 2] * dF[2, cc]
            hz = B[2, 0] * dF[0, cc] + B[2, 1] * dF[1, cc] + B[2, 2] * dF[2, cc]
            K[0, cc] -= ay * gz - az * gy                                        # -∂T1/∂q (eqs 62, 64, 66)
            K[1, cc] -= az * gx - ax * gz
            K[2, cc] -= ax * gy - ay * gx
            K[3, cc] += dF[0, cc]                                                # ∂F/∂q (eqs 54, 58, 59)
            K[4, cc] += dF[1, cc]
            K[5, cc] += dF[2, cc]
            K[6, cc] += by * hz - bz * hy                                        # -∂T2/∂q (eqs 63, 65, 67)
            K[7, cc] += bz * hx - bx * hz
            K[8, cc] += bx * hy - by * hx
        for mm in range(3):
            # a × (∂A/∂φ_m F) (eq 66) and b × (∂B/∂θ_m F) (eq 67)
            px = dA[0, 0, mm] * Fx + dA[0, 1, mm] * Fy + dA[0, 2, mm] * Fz
            py = dA[1, 0, mm] * Fx + dA[1, 1, mm] * Fy + dA[1, 2, mm] * Fz
            pz = dA[2, 0, mm] * Fx + dA[2, 1, mm] * Fy + dA[2, 2, mm] * Fz
            K[0, mm] -= ay * pz - az * py
            K[1, mm] -= az * px - ax * pz
            K[2, mm] -= ax * py - ay * px
            qx = dB[0, 0, mm] * Fx + dB[0, 1, mm] * Fy + dB[0, 2, mm] * Fz
            qy = dB[1, 0, mm] * Fx + dB[1, 1, mm] * Fy + dB[1, 2, mm] * Fz
            qz = dB[2, 0, mm] * Fx + dB[2, 1, mm] * Fy + dB[2, 2, mm] * Fz
            K[6, 6 + mm] += by * qz - bz * qy
            K[7, 6 + mm] += bz * qx - bx * qz
            K[8, 6 + mm] += bx * qy - by * qx
        cable_row(P, i, A, B, ux, uy, uz, g)
        f = AE * L / (l0 * l0)
        for r in range(NQ):
            Bl[r, i] = f * g[r]
            for cc in range(NQ):
                C[r, cc] += c * g[r] * g[cc]
    status = s_inverse_columns(K, 0, p[1], p[2])                                # eq 85
    if status == LIN_OK:
        status = s_inverse_columns(K, 6, p[7], p[8])                            # eq 86
    if status != LIN_OK:
        return status
    rotational_blocks(P, P_I1, Om, A, M, C, K, 0)
    rotational_blocks(P, P_I2, Om, B, M, C, K, 6)
    for r in range(3):
        M[3 + r, 3 + r] = m                                                      # eq 81
        Bu[r, r] = 1.0
        Bu[6 + r, 3 + r] = 1.0
    C[3, 4] -= 2.0 * m * Om                                                      # eq 8 (eq 82)
    C[4, 3] += 2.0 * m * Om
    K[3, 3] -= m * Om * Om                                                       # eq 83
    K[4, 4] -= m * Om * Om
    return LIN_OK
