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
first-order state is x = (q, q') (18,), the input u = (T1, T2) (6,). With heavy cables
(docs/cables.md, :func:`heavy_linear_model`) q goes on with the n nodes' displacements (spin
frame), dim = 9 + 3n, x has 2 dim numbers; the sizes come from the arrays and P's chain block.
"""

import math

import numpy as np

from .design import euler123, euler123_partials, gauss_solve
from .kernel import (
    C_AE,
    C_ALIVE,
    C_C,
    C_L0,
    CAB,
    CH_CAB,
    CH_FIRST,
    CH_M1,
    CH_M2,
    CH_MU,
    CH_NODES,
    CH_SEG,
    CHC,
    E_A,
    E_B,
    E_R,
    OUT_OMEGA1,
    OUT_OMEGA2,
    OUT_Q,
    OUT_QDOT,
    OUT_SEP,
    OUT_TENSION,
    P_CAB,
    P_I1,
    P_I2,
    P_M,
    P_NC,
    P_OM,
    cable_torques,
    cable_vector,
    chain_offset,
    out_size,
    spin_point,
)

NQ = 9                      # q
NX = 18                     # x = (q, q')
NU = 6                      # u = (T1, T2)
NA = NX + NU                # the augmented matrix [[F, G], [0, 0]] of linear_map
MAP_WORK = 7                # linear_map's work: MAP_WORK matrices of NA x NA (2 dim + NU with nodes)
PADE13 = (64764752532480000.0, 32382376266240000.0, 7771770303897600.0, 1187353796428800.0, 129060195264000.0,
          10559470521600.0, 670442572800.0, 33522128640.0, 1323241920.0, 40840800.0, 960960.0, 16380.0, 182.0,
          1.0)
THETA13 = 5.371920351148152  # the largest |Z|_1 at which r13(Z) has backward error <= 2^-53 (Higham 2005)

# status codes
LIN_OK, LIN_GIMBAL, LIN_ZERO_LENGTH, LIN_SINGULAR, LIN_NONFINITE = 0, 1, 2, 3, 4
"""OK; cos φ2 or cos θ2 = 0 (S of eq 69 singular); a cable that carries load of zero length at p
or zero unstretched length; M (or the Padé denominator) singular; a non-finite step h or result."""


# ---------------------------------------------------------------- rotations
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


def body_blocks(P, Om, m, A, B, M, C, K, Bu):
    """The bodies' part of M, C, K and B_u (eqs 77, 81-83): each body's rotational blocks
    (:func:`rotational_blocks`), m at r, eq 8's Coriolis and centrifugal terms on r, the torques'
    columns of B_u. :func:`linear_model` and :func:`heavy_linear_model` add the cables' part."""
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


def skew_fill(x, y, z, S):
    """S[:] = ṽ for v = (x, y, z): ṽ u = v × u."""
    S[0, 0], S[0, 1], S[0, 2] = 0.0, -z, y
    S[1, 0], S[1, 1], S[1, 2] = z, 0.0, -x
    S[2, 0], S[2, 1], S[2, 2] = -y, x, 0.0


def cable_row(P, i, A, B, ux, uy, uz, g):
    """g[:] = G_iᵀ u_i (9,), G_i = ∂l_i/∂q = [A_eᵀ ã_i, E, -B_eᵀ b̃_i] (from eqs 15, 71), u_i the
    unit vector of cable i: g = ((A u) × a, u, b × (B u)), the change of L_i per unit q."""
    o = P_CAB + CAB * i
    # the torques of a unit force u: a × A u and -b × B u (kernel.cable_torques), negated
    t1x, t1y, t1z, t2x, t2y, t2z = cable_torques(A, B, P[o], P[o + 1], P[o + 2], P[o + 3], P[o + 4], P[o + 5],
                                                 ux, uy, uz)
    g[0], g[1], g[2] = -t1x, -t1y, -t1z
    g[3], g[4], g[5] = ux, uy, uz
    g[6], g[7], g[8] = -t2x, -t2y, -t2z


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
        LIN_OK, LIN_GIMBAL or LIN_ZERO_LENGTH (M, C, K, B_u, B_l then incomplete).
    """
    Om, m, n = P[P_OM], P[P_M], int(P[P_NC])
    A, B = np.empty((3, 3)), np.empty((3, 3))
    dA, dB = np.empty((3, 3, 3)), np.empty((3, 3, 3))
    euler123(p[0], p[1], p[2], A)
    euler123(p[6], p[7], p[8], B)
    euler123_partials(p[0], p[1], p[2], dA)
    euler123_partials(p[6], p[7], p[8], dB)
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
        lx, ly, lz, L = cable_vector(P, i, A, B, y)
        if not (L > 0.0 and l0 > 0.0):
            return LIN_ZERO_LENGTH
        k = AE / l0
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
    body_blocks(P, Om, m, A, B, M, C, K, Bu)
    return LIN_OK


# ---------------------------------------------------------------- the exact zero-order-hold map
def matmul(X, Y, out, n):
    """out[:n, :n] = X Y (out must not be X or Y)."""
    for r in range(n):
        for c in range(n):
            out[r, c] = 0.0
        for k in range(n):
            x = X[r, k]
            if x != 0.0:
                for c in range(n):
                    out[r, c] += x * Y[k, c]


def expm(W, n):
    """W[6][:n, :n] = exp(W[0][:n, :n]) by scaling and squaring with the Padé(13) approximant
    (Higham 2005, "The scaling and squaring method for the matrix exponential revisited",
    SIAM J. Matrix Anal. Appl. 26, 1179-1193, Algorithm 2.3 at m = 13): Z = W[0] / 2^s with
    |Z|_1 <= θ13, r13(Z) = (V - U)⁻¹ (V + U), then squared s times. W (>= 7, n, n) is work;
    W[0] is overwritten. The work is bounded: s <= 1100 for any finite W[0]. Returns LIN_OK,
    LIN_NONFINITE or LIN_SINGULAR."""
    Z, Z2, Z4, Z6, U, T, V = W[0], W[1], W[2], W[3], W[4], W[5], W[6]
    b = PADE13
    norm = 0.0
    for c in range(n):
        col = 0.0
        for r in range(n):
            col += abs(Z[r, c])
        norm = max(norm, col)
    if not norm < math.inf:
        return LIN_NONFINITE
    s = 0
    while norm > THETA13:
        norm *= 0.5
        s += 1
    scale = 0.5 ** s
    for r in range(n):
        for c in range(n):
            Z[r, c] *= scale
    matmul(Z, Z, Z2, n)
    matmul(Z2, Z2, Z4, n)
    matmul(Z4, Z2, Z6, n)
    for r in range(n):
        for c in range(n):
            U[r, c] = b[13] * Z6[r, c] + b[11] * Z4[r, c] + b[9] * Z2[r, c]
    matmul(Z6, U, T, n)
    for r in range(n):
        for c in range(n):
            T[r, c] += b[7] * Z6[r, c] + b[5] * Z4[r, c] + b[3] * Z2[r, c]
        T[r, r] += b[1]
    matmul(Z, T, U, n)                                              # U = Z (Z6 (...) + ... + b1 E)
    for r in range(n):
        for c in range(n):
            T[r, c] = b[12] * Z6[r, c] + b[10] * Z4[r, c] + b[8] * Z2[r, c]
    matmul(Z6, T, V, n)
    for r in range(n):
        for c in range(n):
            V[r, c] += b[6] * Z6[r, c] + b[4] * Z4[r, c] + b[2] * Z2[r, c]
        V[r, r] += b[0]                                             # V = Z6 (...) + ... + b0 E
    for r in range(n):
        for c in range(n):
            u, v = U[r, c], V[r, c]
            T[r, c] = v - u
            V[r, c] = v + u
    status = LIN_SINGULAR if gauss_solve(T, V, n, n) else LIN_OK
    if status != LIN_OK:
        return status
    for _ in range(s):
        matmul(V, V, Z, n)
        for r in range(n):
            for c in range(n):
                if not abs(Z[r, c]) < math.inf:         # overflowed: no need to square on
                    return LIN_NONFINITE
                V[r, c] = Z[r, c]
    return LIN_OK


def map_work_size(dim):
    """The size of linear_map's work W for dim coordinates: MAP_WORK matrices of
    (2 dim + NU) x (2 dim + NU)."""
    na = 2 * dim + NU
    return MAP_WORK * na * na


def linear_map(M, C, K, Bu, h, Phi, Gam, W):
    """The exact map of the linear model over a step h with the input u held:
    x(t + h) = Φ x(t) + Γ u, x = (q, q'), as :func:`cablestation.responses.linear_propagator`.

    x' = F x + G u with F = [[0, E], [-M⁻¹ K, -M⁻¹ C]], G = [[0], [M⁻¹ B_u]] (eq 87 in first-order
    form); exp(h [[F, G], [0, 0]]) = [[Φ, Γ], [0, E]] (:func:`expm`).

    Parameters
    ----------
    M, C, K : ndarray, shape (dim, dim)
        dim = 9, or 9 + 3n with heavy cables' nodes (:func:`heavy_linear_model`).
    Bu : ndarray, shape (dim, 6)
    h : float
        The step [s], finite.
    Phi, Gam : ndarray, shapes (2 dim, 2 dim), (2 dim, 6)
        Filled.
    W : ndarray, shape (MAP_WORK, 2 dim + 6, 2 dim + 6)
        Work (:func:`map_work_size`).

    Returns
    -------
    int
        LIN_OK, LIN_SINGULAR (M) or LIN_NONFINITE (h or the result).
    """
    if not abs(h) < math.inf:
        return LIN_NONFINITE
    nq = M.shape[0]
    nx = 2 * nq
    na = nx + NU
    A, X = W[0], W[1]
    for r in range(nq):
        for c in range(nq):
            A[r, c] = M[r, c]
            X[r, c] = K[r, c]
            X[r, nq + c] = C[r, c]
        for c in range(NU):
            X[r, nx + c] = Bu[r, c]
    status = LIN_SINGULAR if gauss_solve(A, X, nq, na) else LIN_OK      # X = M⁻¹ [K, C, B_u]
    if status != LIN_OK:
        return status
    Z = W[0]
    for r in range(na):
        for c in range(na):
            Z[r, c] = 0.0
    for r in range(nq):
        Z[r, nq + r] = h
        for c in range(nx):
            Z[nq + r, c] = -h * X[r, c]
        for c in range(NU):
            Z[nq + r, nx + c] = h * X[r, nx + c]
    status = expm(W, na)
    if status != LIN_OK:
        return status
    E = W[6]
    for r in range(nx):
        for c in range(nx):
            Phi[r, c] = E[r, c]
        for c in range(NU):
            Gam[r, c] = E[r, nx + c]
        for c in range(na):
            if not abs(E[r, c]) < math.inf:
                return LIN_NONFINITE
    return LIN_OK


# ---------------------------------------------------------------- the outputs of a linear state
def tension_rows(P, p, active, G, te):
    """What the linear tensions need of the equilibrium p: G[i] = g_i = G_iᵀ u_i (:func:`cable_row`)
    and te[i] = AE_i (L_i - l0_i) / l0_i (eq 13) for a cable that carries load, zeros for one
    that does not (so that its tension is 0 whatever q). Returns LIN_OK or LIN_ZERO_LENGTH."""
    A, B = np.empty((3, 3)), np.empty((3, 3))
    euler123(p[0], p[1], p[2], A)
    euler123(p[6], p[7], p[8], B)
    y = np.zeros(10)                      # R where kernel.cable_vector reads it, y[7:10]
    y[7], y[8], y[9] = p[3], p[4], p[5]
    for i in range(int(P[P_NC])):
        for r in range(NQ):
            G[i, r] = 0.0
        te[i] = 0.0
        if not carries(P, i, active):
            continue
        o = P_CAB + CAB * i
        lx, ly, lz, L = cable_vector(P, i, A, B, y)
        if not (L > 0.0 and P[o + C_L0] > 0.0):
            return LIN_ZERO_LENGTH
        cable_row(P, i, A, B, lx / L, ly / L, lz / L, G[i])
        te[i] = P[o + C_AE] / P[o + C_L0] * (L - P[o + C_L0])
    return LIN_OK


def separation(E, x):
    """The distance between the centres of the linear state x to first order in r:
    |R_e| + ê·r, ê = R_e / |R_e| (as :func:`cablestation.responses.first_order_separation`; the
    exact |R_e + r| would turn the free rigid turn about z into a spurious stretch)."""
    Rn = math.sqrt(E[E_R] ** 2 + E[E_R + 1] ** 2 + E[E_R + 2] ** 2)
    return Rn + (E[E_R] * x[3] + E[E_R + 1] * x[4] + E[E_R + 2] * x[5]) / Rn


def linear_outputs(t, x, P, E, G, te, out):
    """out = the response quantities of the linear state x = (q, q') (2 dim,) in the layout of
    :func:`cablestation.core.kernel.state_outputs` (OUT_*), as
    :func:`cablestation.responses.linear_outputs` gives them for one state: q, q' (the bodies'
    9 numbers of each), the separation (:func:`separation`), ω1 = Ω_1e + φ̇' + Ω_1e × φ' (eq 74,
    Ω_1e = A_e Ω ẑ, eq 73), ω2 likewise, and the tensions to first order, te_i + k_i g_i·q +
    c_i g_i·q'. If out holds kernel.out_size(N) numbers, also the tensions at body 2's ends and
    the deflections (a massless cable's: its tension again, and 0).

    t [s] is not used (the linear model is time-invariant): the call has the shape of
    state_outputs'. E is the kernel's equilibrium array (:func:`cablestation.core.kernel.
    equilibrium_params`: A_e, B_e, R_e), G and te those of :func:`tension_rows` (massless, G
    (N, 9)) or :func:`heavy_tension_rows` (heavy cables in P, G (2N + 3n, dim)).
    """
    Om = P[P_OM]
    n = int(P[P_NC])
    full = len(out) >= out_size(n)
    heavy = P[chain_offset(P) + CH_NODES] != 0.0
    nq = heavy_dim(P) if heavy else NQ
    for r in range(NQ):
        out[OUT_Q + r] = x[r]
        out[OUT_QDOT + r] = x[nq + r]
    out[OUT_SEP] = separation(E, x)
    for oE, oq, oo in ((E_A, 0, OUT_OMEGA1), (E_B, 6, OUT_OMEGA2)):
        w0, w1, w2 = Om * E[oE + 2], Om * E[oE + 5], Om * E[oE + 8]
        q0, q1, q2 = x[oq], x[oq + 1], x[oq + 2]
        out[oo] = w0 + x[nq + oq] + (w1 * q2 - w2 * q1)
        out[oo + 1] = w1 + x[nq + oq + 1] + (w2 * q0 - w0 * q2)
        out[oo + 2] = w2 + x[nq + oq + 2] + (w0 * q1 - w1 * q0)
    if heavy:
        heavy_outputs(x, P, G, te, out, full)
        return
    for i in range(n):
        o = P_CAB + CAB * i
        dL = 0.0
        dLdot = 0.0
        for r in range(NQ):
            dL += G[i, r] * x[r]
            dLdot += G[i, r] * x[NQ + r]
        # l0 > 0 for every cable tension_rows accepted; the others' rows are 0, and the guard
        # keeps a zero l0 there from raising ZeroDivisionError in compiled code
        k = P[o + C_AE] / P[o + C_L0] if P[o + C_L0] > 0.0 else 0.0
        out[OUT_TENSION + i] = te[i] + k * dL + P[o + C_C] * dLdot
    if full:
        for i in range(n):
            out[OUT_TENSION + n + i] = out[OUT_TENSION + i]
            out[OUT_TENSION + 2 * n + i] = 0.0


def heavy_outputs(x, P, G, te, out, full):
    """The tensions (and with ``full`` those at body 2's ends and the deflections) of the linear
    state x with heavy cables, from :func:`heavy_tension_rows`' G and te: t_s = te + k_s G·q +
    c_s G·q' with k_s = AE_i M_i / l0_i, c_s = c_i M_i (as LinearModel.segment_tensions), the
    deflection max_j |w_j + δw_j| (as LinearModel.deflections)."""
    n = int(P[P_NC])
    dim = G.shape[1]
    oc = chain_offset(P)
    for i in range(n):
        o, oi = P_CAB + CAB * i, oc + CH_CAB + CHC * i
        Mi = int(P[oi + CH_SEG])
        # l0 > 0 where heavy_tension_rows accepted the segment; the guard as in linear_outputs
        k = P[o + C_AE] / P[o + C_L0] * Mi if P[o + C_L0] > 0.0 else 0.0
        cs = P[o + C_C] * Mi
        for row, slot in ((i, OUT_TENSION + i), (n + i, OUT_TENSION + n + i)):
            if row >= n and not full:
                continue
            dL = 0.0
            dLdot = 0.0
            for c in range(dim):
                dL += G[row, c] * x[c]
                dLdot += G[row, c] * x[dim + c]
            out[slot] = te[row] + k * dL + cs * dLdot
        if not full:
            continue
        worst = 0.0
        first = int(P[oi + CH_FIRST])
        for s in range(Mi - 1):
            row = 2 * n + 3 * (first + s)
            acc = 0.0
            for a in range(3):
                wa = te[row + a]
                for c in range(dim):
                    wa += G[row + a, c] * x[c]
                acc += wa * wa
            worst = max(worst, math.sqrt(acc))
        out[OUT_TENSION + 2 * n + i] = worst


# ---------------------------------------------------------------- heavy cables (docs/cables.md)
# Points are numbered as cablestation.chains.points: body 1's attachments 0 .. N-1, body 2's
# N .. 2N-1, the nodes 2N + j; X (3n,) holds the nodes' positions (spin frame about the system's
# centre of mass), node by node in the state's order.
def heavy_dim(P):
    """dim = 9 + 3n of the linear model with P's n heavy-cable nodes."""
    return NQ + 3 * int(P[chain_offset(P) + CH_NODES])


def node_masses(P, mu):
    """mu[j] = μ of node j (the node mass of its cable)."""
    oc = chain_offset(P)
    for i in range(int(P[P_NC])):
        oi = oc + CH_CAB + CHC * i
        first = int(P[oi + CH_FIRST])
        for s in range(int(P[oi + CH_SEG]) - 1):
            mu[first + s] = P[oi + CH_MU]


def segment_ends(P, i, s):
    """(frm, to): the points segment s of cable i joins (body 1 -> its nodes -> body 2)."""
    n = int(P[P_NC])
    oi = chain_offset(P) + CH_CAB + CHC * i
    M, first = int(P[oi + CH_SEG]), int(P[oi + CH_FIRST])
    frm = i if s == 0 else 2 * n + first + s - 1
    to = n + i if s == M - 1 else 2 * n + first + s
    return frm, to


def body_one_centre(P, R, X, mu):
    """r1 = -(m2 R + Σ μ_j x_j) / (m1 + m2) (chains.body_centre)."""
    oc = chain_offset(P)
    Sx = Sy = Sz = 0.0
    for j in range(len(mu)):
        Sx += mu[j] * X[3 * j]
        Sy += mu[j] * X[3 * j + 1]
        Sz += mu[j] * X[3 * j + 2]
    m1, m2 = P[oc + CH_M1], P[oc + CH_M2]
    return -(m2 * R[0] + Sx) / (m1 + m2), -(m2 * R[1] + Sy) / (m1 + m2), -(m2 * R[2] + Sz) / (m1 + m2)


def point_position(P, pt, A, B, R, X, r1):
    """Point pt in the spin frame (chains.points), r1 body 1's centre."""
    n = int(P[P_NC])
    if pt < n:
        o = P_CAB + CAB * pt
        return spin_point(r1[0], r1[1], r1[2], A, P[o], P[o + 1], P[o + 2])
    if pt < 2 * n:
        o = P_CAB + CAB * (pt - n)
        return spin_point(r1[0] + R[0], r1[1] + R[1], r1[2] + R[2], B, P[o + 3], P[o + 4], P[o + 5])
    j = 3 * (pt - 2 * n)
    return X[j], X[j + 1], X[j + 2]


def skew_rows(x, y, z, M, S):
    """S[:] = ṽ M for v = (x, y, z) (3 x 3)."""
    for c in range(3):
        m0, m1, m2 = M[0, c], M[1, c], M[2, c]
        S[0, c] = -z * m1 + y * m2
        S[1, c] = z * m0 - x * m2
        S[2, c] = -y * m0 + x * m1


def add_point_map(P, pt, A, B, mu, sign, g):
    """g (3, dim) += sign ∂P_pt/∂q (chains.point_maps' G): a body's attachment moves with r1
    (∂r1/∂r = -m2/(m1 + m2), ∂r1/∂x_j = -μ_j/(m1 + m2)), body 1's by -Aᵀ ã per unit φ', body 2's
    by r and -Bᵀ b̃ per unit θ'; a node by its own displacement."""
    n = int(P[P_NC])
    oc = chain_offset(P)
    if pt >= 2 * n:
        j = NQ + 3 * (pt - 2 * n)
        for r in range(3):
            g[r, j + r] += sign
        return
    Mb = P[oc + CH_M1] + P[oc + CH_M2]
    for r in range(3):
        g[r, 3 + r] -= sign * P[oc + CH_M2] / Mb
        for j in range(len(mu)):
            g[r, NQ + 3 * j + r] -= sign * mu[j] / Mb
    S = np.empty((3, 3))
    if pt < n:
        o, M, col = P_CAB + CAB * pt, A, 0
    else:
        o, M, col = P_CAB + CAB * (pt - n) + 3, B, 6
        for r in range(3):
            g[r, 3 + r] += sign
    skew_rows(P[o], P[o + 1], P[o + 2], M, S)            # ã A; -Aᵀ ã = (ã A)ᵀ
    for r in range(3):
        for c in range(3):
            g[r, col + c] += sign * S[c, r]


def add_point_rows(P, pt, A, B, sign, w):
    """w (dim, 3) += sign × the rows a unit force at point pt enters (chains.point_maps' W):
    body 1's attachment: ã A in φ' (eq 11), -μ/m1 in r; body 2's: b̃ B in θ', +μ/m2 in r; a
    node: its own rows (μ = m1 m2 / (m1 + m2))."""
    n = int(P[P_NC])
    oc = chain_offset(P)
    if pt >= 2 * n:
        j = NQ + 3 * (pt - 2 * n)
        for r in range(3):
            w[j + r, r] += sign
        return
    m1, m2 = P[oc + CH_M1], P[oc + CH_M2]
    mu_red = m1 * m2 / (m1 + m2)
    S = np.empty((3, 3))
    if pt < n:
        o, M, row, f = P_CAB + CAB * pt, A, 0, -mu_red / m1
    else:
        o, M, row, f = P_CAB + CAB * (pt - n) + 3, B, 6, mu_red / m2
    skew_rows(P[o], P[o + 1], P[o + 2], M, S)
    for r in range(3):
        w[3 + r, r] += sign * f
        for c in range(3):
            w[row + r, c] += sign * S[r, c]


def segment_maps(P, i, s, A, B, R, X, r1, mu, g, w):
    """Segment s of cable i at the equilibrium: g = ∂l_s/∂q (3, dim) and w the rows of a unit
    force pulling its end toward its start (W_to - W_frm, (dim, 3)); returns (lx, ly, lz, L),
    l_s = P_to - P_frm, and whether it touches a body (else g and w are nonzero only in its
    nodes' columns and rows)."""
    frm, to = segment_ends(P, i, s)
    g[:, :] = 0.0
    w[:, :] = 0.0
    add_point_map(P, to, A, B, mu, 1.0, g)
    add_point_map(P, frm, A, B, mu, -1.0, g)
    add_point_rows(P, to, A, B, 1.0, w)
    add_point_rows(P, frm, A, B, -1.0, w)
    px, py, pz = point_position(P, frm, A, B, R, X, r1)
    qx, qy, qz = point_position(P, to, A, B, R, X, r1)
    lx, ly, lz = qx - px, qy - py, qz - pz
    n = int(P[P_NC])
    return lx, ly, lz, math.sqrt(lx * lx + ly * ly + lz * lz), frm < 2 * n or to < 2 * n


def node_columns(P, i, s, cols):
    """cols[:k] = the columns (and rows) of segment s of cable i's nodes, returns k (0, 3 or 6)."""
    n = int(P[P_NC])
    k = 0
    for pt in segment_ends(P, i, s):
        if pt >= 2 * n:
            for r in range(3):
                cols[k] = NQ + 3 * (pt - 2 * n) + r
                k += 1
    return k


def equilibrium_frame(P, p, X, A, B, mu):
    """At the heavy equilibrium (p, X): A, B (eqs 9-10), the nodes' masses mu and body 1's centre
    r1 (chains.body_centre), which :func:`heavy_linear_model` and :func:`heavy_tension_rows` build
    their maps on; returns r1."""
    euler123(p[0], p[1], p[2], A)
    euler123(p[6], p[7], p[8], B)
    node_masses(P, mu)
    return body_one_centre(P, p[3:6], X, mu)


def heavy_linear_model(P, p, X, ts, M, C, K, Bu, Bl):
    """M, C, K (dim, dim), B_u (dim, 6) and B_l (dim, N) of the linear model with heavy cables
    about the equilibrium (p, X, ts), as :func:`cablestation.linear._linearize_heavy` builds them
    (docs/cables.md), dim = 9 + 3n, q = (φ', r, θ', x').

    M = diag(I1, m E, I2, μ_j E) (eq 81 with the nodes); C, K_d the bodies' blocks of eqs 77,
    82-83 and eq 8's Coriolis and centrifugal terms for R (m) and each node (μ_j); K_c and the
    segments' damping Σ_s w_s ∂F_s/∂l_s g_s over the segments (chains.stiffness_partials: w_s the
    rows a force enters, g_s = ∂l_s/∂q, ∂F_s/∂l_s = k_s [(1 - l0_s/L_s) E + (l0_s/L_s) u_s u_sᵀ]
    (eq 54) with k_s = AE_i M_i / l0_i, c_s u_s u_sᵀ with c_s = c_i M_i), every segment counted
    at its equilibrium tension ts_s, plus the turn of the end segments' lever arms
    -ã (A f)~ and -b̃ (B f)~; B_l[:, i] = Σ_s w_s u_s AE_i L_s / (l0_s² M_i). A cut cable's first
    segment (alive 0 in P) carries nothing.

    Parameters
    ----------
    P : ndarray
        The kernel's flat parameters with the chain block (the lumped bodies).
    p : ndarray, shape (9,)
        The equilibrium (φ, R, θ) [rad, m, rad].
    X : ndarray, shape (3n,)
        The nodes' equilibrium positions [m] (``Equilibrium.nodes``, row by row).
    ts : ndarray, shape (S,)
        The segments' equilibrium tensions [N] (``Equilibrium.segment_tensions``).
    M, C, K, Bu, Bl : ndarray, shapes (dim, dim), (dim, dim), (dim, dim), (dim, 6), (dim, N)
        Filled [SI].

    Returns
    -------
    int
        LIN_OK or LIN_ZERO_LENGTH (a segment of zero length or l0 <= 0; the arrays then incomplete).
    """
    Om, m, n = P[P_OM], P[P_M], int(P[P_NC])
    dim = M.shape[0]
    nn = (dim - NQ) // 3
    oc = chain_offset(P)
    A, B, mu = np.empty((3, 3)), np.empty((3, 3)), np.zeros(nn)
    R = p[3:6]
    r1 = equilibrium_frame(P, p, X, A, B, mu)
    M[:, :] = 0.0
    C[:, :] = 0.0
    K[:, :] = 0.0
    Bu[:, :] = 0.0
    Bl[:, :] = 0.0
    g, w, T = np.empty((3, dim)), np.empty((dim, 3)), np.empty((3, dim))
    v = np.empty(dim)                     # u_sᵀ g_s
    wu = np.empty(dim)                    # w_s u_s
    cols, rows = np.empty(dim, np.int64), np.empty(15, np.int64)
    f1, f2 = np.zeros((n, 3)), np.zeros((n, 3))     # the end segments' forces on the attachments
    for i in range(n):
        o, oi = P_CAB + CAB * i, oc + CH_CAB + CHC * i
        Mi = int(P[oi + CH_SEG])
        first = int(P[oi + CH_FIRST])
        AE, l0, cs = P[o + C_AE], P[o + C_L0] / Mi, P[o + C_C] * Mi
        for s in range(Mi):
            if s == 0 and P[o + C_ALIVE] == 0.0:
                continue
            lx, ly, lz, L, body = segment_maps(P, i, s, A, B, R, X, r1, mu, g, w)
            if not (L > 0.0 and l0 > 0.0):
                return LIN_ZERO_LENGTH
            u = (lx / L, ly / L, lz / L)
            k, ratio, sl = AE / l0, 1.0 - l0 / L, l0 / L
            nr = node_columns(P, i, s, rows)
            if body:
                for r in range(NQ):
                    rows[nr + r] = r
                nr += NQ
                nc = dim
                for c in range(dim):
                    cols[c] = c
            else:
                nc = node_columns(P, i, s, cols)
            for jc in range(nc):
                c = cols[jc]
                v[c] = u[0] * g[0, c] + u[1] * g[1, c] + u[2] * g[2, c]
                for a in range(3):
                    T[a, c] = k * (ratio * g[a, c] + sl * u[a] * v[c])         # ∂F_s/∂l_s g_s (eq 54)
            f = AE * L / (l0 * l0 * Mi)
            for jr in range(nr):
                r = rows[jr]
                wu[r] = w[r, 0] * u[0] + w[r, 1] * u[1] + w[r, 2] * u[2]
                Bl[r, i] += f * wu[r]
                for jc in range(nc):
                    c = cols[jc]
                    K[r, c] += w[r, 0] * T[0, c] + w[r, 1] * T[1, c] + w[r, 2] * T[2, c]
                    C[r, c] += cs * wu[r] * v[c]
            t = ts[first + i + s]
            for a in range(3):
                if s == 0:
                    f1[i, a] = t * u[a]                # +F_s on its start
                if s == Mi - 1:
                    f2[i, a] = -t * u[a]               # -F_s on its end
    for i in range(n):
        # the lever arms turn with the bodies: -ã (A f)~ and -b̃ (B f)~, ã g̃ = g aᵀ - (a·g) E
        o = P_CAB + CAB * i
        for Mx, fo, ao, blk in ((A, f1, o, 0), (B, f2, o + 3, 6)):
            gx = Mx[0, 0] * fo[i, 0] + Mx[0, 1] * fo[i, 1] + Mx[0, 2] * fo[i, 2]
            gy = Mx[1, 0] * fo[i, 0] + Mx[1, 1] * fo[i, 1] + Mx[1, 2] * fo[i, 2]
            gz = Mx[2, 0] * fo[i, 0] + Mx[2, 1] * fo[i, 1] + Mx[2, 2] * fo[i, 2]
            gv = (gx, gy, gz)
            ad = P[ao] * gx + P[ao + 1] * gy + P[ao + 2] * gz
            for r in range(3):
                for c in range(3):
                    K[blk + r, blk + c] -= gv[r] * P[ao + c] - (ad if r == c else 0.0)
    body_blocks(P, Om, m, A, B, M, C, K, Bu)
    for j in range(nn):
        x = NQ + 3 * j
        for r in range(3):
            M[x + r, x + r] = mu[j]
        C[x, x + 1] -= 2.0 * mu[j] * Om
        C[x + 1, x] += 2.0 * mu[j] * Om
        K[x, x] -= mu[j] * Om * Om
        K[x + 1, x + 1] -= mu[j] * Om * Om
    return LIN_OK


def heavy_rows_size(n_cables, n_nodes):
    """The number of rows of :func:`heavy_tension_rows`' G (and te's size): 2 N + 3 n."""
    return 2 * n_cables + 3 * n_nodes


def heavy_tension_rows(P, p, X, ts, G, te):
    """What the linear outputs with heavy cables need of the equilibrium (p, X, ts): each output
    to first order is te[r] + G[r]·q (the tensions also + c_s G[r]·q', :func:`linear_outputs`).

    G, shape (heavy_rows_size(N, n), dim), te (heavy_rows_size(N, n),):

    - row i: cable i's segment at body 1's end, G[i] = u_sᵀ g_s (its length per unit q,
      g_s = ∂l_s/∂q), te[i] = ts_s (a cut cable's: zeros, it carries nothing);
    - row N + i: likewise at body 2's end;
    - rows 2N + 3j .. 2N + 3j + 2: node j's offset from its cable's chord, w_j = d_j - (d_j·u) u
      in te (d_j = x_j - p0, u along the chord c = p1 - p0 between the attachments), and its
      change per unit q in G, δw_j = Π δd_j - u (d_j·δu) - (d_j·u) δu with Π = E - u uᵀ,
      δu = Π δc / |c| (as :meth:`cablestation.linear.LinearModel.deflections`): the deflection
      is max_j |w_j + δw_j| over the cable's nodes.

    Returns LIN_OK or LIN_ZERO_LENGTH (a segment or chord of zero length).
    """
    n = int(P[P_NC])
    dim = G.shape[1]
    nn = (dim - NQ) // 3
    oc = chain_offset(P)
    A, B, mu = np.empty((3, 3)), np.empty((3, 3)), np.zeros(nn)
    R = p[3:6]
    r1 = equilibrium_frame(P, p, X, A, B, mu)
    G[:, :] = 0.0
    for r in range(len(te)):
        te[r] = 0.0
    g, w = np.empty((3, dim)), np.empty((dim, 3))
    for i in range(n):
        o, oi = P_CAB + CAB * i, oc + CH_CAB + CHC * i
        Mi = int(P[oi + CH_SEG])
        first = int(P[oi + CH_FIRST])
        for row, s in ((i, 0), (n + i, Mi - 1)):
            if s == 0 and P[o + C_ALIVE] == 0.0:
                continue
            lx, ly, lz, L, _ = segment_maps(P, i, s, A, B, R, X, r1, mu, g, w)
            if not L > 0.0:
                return LIN_ZERO_LENGTH
            for c in range(dim):
                G[row, c] = (lx * g[0, c] + ly * g[1, c] + lz * g[2, c]) / L
            te[row] = ts[first + i + s]
        if Mi < 2:
            continue
        # the chord: gc = ∂c/∂q, du = Π gc / |c|
        g[:, :] = 0.0
        add_point_map(P, n + i, A, B, mu, 1.0, g)
        add_point_map(P, i, A, B, mu, -1.0, g)
        p0 = point_position(P, i, A, B, R, X, r1)
        p1 = point_position(P, n + i, A, B, R, X, r1)
        cx, cy, cz = p1[0] - p0[0], p1[1] - p0[1], p1[2] - p0[2]
        cn = math.sqrt(cx * cx + cy * cy + cz * cz)
        if not cn > 0.0:
            return LIN_ZERO_LENGTH
        u = (cx / cn, cy / cn, cz / cn)
        du = np.empty((3, dim))
        for c in range(dim):
            ug = u[0] * g[0, c] + u[1] * g[1, c] + u[2] * g[2, c]
            for a in range(3):
                du[a, c] = (g[a, c] - ug * u[a]) / cn
        d0 = np.empty((3, dim))                # -∂p0/∂q
        g[:, :] = 0.0
        add_point_map(P, i, A, B, mu, -1.0, g)
        d0[:, :] = g
        for s in range(Mi - 1):
            j = first + s
            d = (X[3 * j] - p0[0], X[3 * j + 1] - p0[1], X[3 * j + 2] - p0[2])
            du_ = d[0] * u[0] + d[1] * u[1] + d[2] * u[2]
            row = 2 * n + 3 * j
            for a in range(3):
                te[row + a] = d[a] - du_ * u[a]
            g[:, :] = d0
            for a in range(3):
                g[a, NQ + 3 * j + a] += 1.0    # δd_j = δx_j - δp0
            for c in range(dim):
                ug = u[0] * g[0, c] + u[1] * g[1, c] + u[2] * g[2, c]
                dd = d[0] * du[0, c] + d[1] * du[1, c] + d[2] * du[2, c]
                for a in range(3):
                    G[row + a, c] = g[a, c] - ug * u[a] - dd * u[a] - du_ * du[a, c]
    return LIN_OK
