"""The invariant outputs of one nonlinear state, for the compiled core: energy, inertial angular
momentum, the winches' power and the unstretched lengths now, as
:meth:`cablestation.nonlinear.Model.energy`, ``.angular_momentum``, ``.winch_power`` and
``.cables_at`` give them (docs/winches.md), heavy cables' nodes and segments included
(docs/cables.md); plain functions on numpy arrays and math, compiled by numba or run as plain
Python (tests/test_core_linear.py and tests/test_core_heavy_linear.py hold them equal to the library).
"""

import math

import numpy as np

from .kernel import (
    C_AE,
    C_ALIVE,
    C_L0,
    C_L0DOT,
    CAB,
    CH_CAB,
    CH_FIRST,
    CH_M1,
    CH_M2,
    CH_MU,
    CH_NODES,
    CH_SEG,
    CHC,
    NSTATE,
    P_CAB,
    P_I1,
    P_I2,
    P_M,
    P_NC,
    P_OM,
    P_TO,
    P_TREF,
    body_centre,
    cable_sums,
    cable_vector,
    chain_offset,
    chain_sums,
    quat_A,
    segments_count,
    spin_point,
)

# layout of invariants()' output
INV_ENERGY = 0              # kinetic (inertial velocities) + strain energy [J]
INV_H = 1                   # angular momentum about the system's centre of mass, inertial axes (3) [kg m²/s]
INV_WINCH_POWER = 4         # the power the winches put in [W]
INV_L0 = 5                  # the cables' unstretched lengths now (N) [m]

# status codes
INV_OK, INV_BAD_LENGTH, INV_BAD_STATE = 0, 1, 2
"""OK; a cable not cut has l0(t) <= 0 (reeled in to nothing) or zero length; a quaternion of y
is zero (no attitude). out is NaN but for INV_OK."""


def inv_size(n):
    """The size of invariants()' output for n cables."""
    return INV_L0 + n


def nan_fill(out, n, status):
    """out[:inv_size(n)] = NaN; returns status."""
    for j in range(inv_size(n)):
        out[j] = math.nan
    return status


def body_momentum(P, oI, M, y, w):
    """(ωᵀ I ω, Mᵀ I ω) of one body: I = P[oI:oI+9] row-major, ω = y[w:w+3] (body axes), M its
    attitude matrix (spin -> body); the second is the body's angular momentum in the spin frame."""
    ke = h0 = h1 = h2 = 0.0
    for r in range(3):
        Iw = P[oI + 3 * r] * y[w] + P[oI + 3 * r + 1] * y[w + 1] + P[oI + 3 * r + 2] * y[w + 2]
        ke += y[w + r] * Iw
        h0 += M[r, 0] * Iw
        h1 += M[r, 1] * Iw
        h2 += M[r, 2] * Iw
    return ke, h0, h1, h2


def bodies_momentum(P, A, B, y, m, Om):
    """(m |v|² + ω1ᵀ I1 ω1 + ω2ᵀ I2 ω2, m R × v + Aᵀ I1 ω1 + Bᵀ I2 ω2) of state y, spin frame,
    v = Ṙ + Ω ẑ × R (eq 8's frame): the bodies' part of the kinetic energy (twice it) and of H."""
    vx, vy, vz = y[10] - Om * y[8], y[11] + Om * y[7], y[12]            # Ṙ + Ω ẑ × R
    ke = m * (vx * vx + vy * vy + vz * vz)
    H0 = m * (y[8] * vz - y[9] * vy)
    H1 = m * (y[9] * vx - y[7] * vz)
    H2 = m * (y[7] * vy - y[8] * vx)
    k1, a0, a1, a2 = body_momentum(P, P_I1, A, y, 4)
    k2, b0, b1, b2 = body_momentum(P, P_I2, B, y, 17)
    return ke + (k1 + k2), H0 + (a0 + b0), H1 + (a1 + b1), H2 + (a2 + b2)


def write_invariants(t, Om, ke, U, H0, H1, H2, power, out):
    """out[INV_ENERGY] = ½ ke + ½ U, out[INV_H] = H turned by Ω t about z into the inertial frame,
    out[INV_WINCH_POWER] = power; returns INV_OK."""
    out[INV_ENERGY] = 0.5 * ke + 0.5 * U
    c, s = math.cos(Om * t), math.sin(Om * t)
    out[INV_H] = c * H0 - s * H1
    out[INV_H + 1] = s * H0 + c * H1
    out[INV_H + 2] = H2
    out[INV_WINCH_POWER] = power
    return INV_OK


def invariants(t, y, P, out):
    """out = the invariants of state y (20,) at time t [s] (layout INV_*), with the winch and cut
    inputs of P (l0_i(t) = l0_i + l0dot_i (t - t_ref)); with heavy cables (y (20 + 6 n_nodes,))
    :func:`heavy_invariants`.

    - energy: ½ (ω1ᵀ I1 ω1 + ω2ᵀ I2 ω2 + m |v|²) + U, v = Ṙ + Ω ẑ × R the inertial relative
      velocity (eq 8's frame), U = Σ AE_i (L_i - l0_i)² / (2 l0_i) over the cables not cut and
      stretched (every one if two-sided);
    - H = Aᵀ I1 ω1 + Bᵀ I2 ω2 + m R × v in the spin frame, turned by Ω t about z into the
      inertial frame (which the spin frame matches at t = 0);
    - the winches' power -Σ (t_i + t_e,i ε_i / 2) l0dot_i, t_i the cable tension (eq 13 with the
      winch and damping), t_e,i = AE_i (L_i - l0_i) / l0_i, ε_i = L_i / l0_i - 1, t_e ε / 2 only
      where the cable holds strain energy (docs/winches.md);
    - l0_i(t).

    Returns INV_OK, INV_BAD_LENGTH or INV_BAD_STATE (out then NaN).
    """
    if P[chain_offset(P) + CH_NODES] != 0.0:
        return heavy_invariants(t, y, P, out)
    Om, m, n = P[P_OM], P[P_M], int(P[P_NC])
    tension_only = P[P_TO] != 0.0
    tau = t - P[P_TREF]
    if not (y[0] * y[0] + y[1] * y[1] + y[2] * y[2] + y[3] * y[3] > 0.0
            and y[13] * y[13] + y[14] * y[14] + y[15] * y[15] + y[16] * y[16] > 0.0):
        return nan_fill(out, n, INV_BAD_STATE)
    A = quat_A(y[0], y[1], y[2], y[3])
    B = quat_A(y[13], y[14], y[15], y[16])
    for i in range(n):
        o = P_CAB + CAB * i
        if P[o + C_ALIVE] != 0.0 and not (P[o + C_L0] + P[o + C_L0DOT] * tau > 0.0
                                          and cable_vector(P, i, A, B, y)[3] > 0.0):
            return nan_fill(out, n, INV_BAD_LENGTH)
    # the tensions, by the kernel's one statement of the cable law, into the l0 slots first
    for i in range(n):
        out[INV_L0 + i] = 0.0
    p1, p2, p3 = y[4] - Om * A[0, 2], y[5] - Om * A[1, 2], y[6] - Om * A[2, 2]         # ω1 - AΩẑ
    r1, r2, r3 = y[17] - Om * B[0, 2], y[18] - Om * B[1, 2], y[19] - Om * B[2, 2]      # ω2 - BΩẑ
    cable_sums(t, y, P, A, B, p1, p2, p3, r1, r2, r3, out, INV_L0)
    U = 0.0
    power = 0.0
    for i in range(n):
        o = P_CAB + CAB * i
        l0dot = P[o + C_L0DOT]
        l0 = P[o + C_L0] + l0dot * tau
        if P[o + C_ALIVE] != 0.0:
            L = cable_vector(P, i, A, B, y)[3]
            stretch = L - l0
            stored = L > l0 or not tension_only
            te = P[o + C_AE] / l0 * stretch
            if stored:
                U += te * stretch
                power -= (out[INV_L0 + i] + 0.5 * te * (L / l0 - 1.0)) * l0dot
            else:
                power -= out[INV_L0 + i] * l0dot
        out[INV_L0 + i] = l0
    ke, H0, H1, H2 = bodies_momentum(P, A, B, y, m, Om)
    return write_invariants(t, Om, ke, U, H0, H1, H2, power, out)


def heavy_invariants(t, y, P, out):
    """:func:`invariants` with heavy cables (docs/cables.md), y (20 + 6 n_nodes,): as
    :meth:`cablestation.nonlinear.Model.energy`, ``.angular_momentum`` and ``.winch_power`` give
    them, the segments in place of the cables.

    - energy: ½ (ω1ᵀ I1 ω1 + ω2ᵀ I2 ω2 + m |v|²) + ½ Σ μ_j |v_j|² + ½ |Σ μ_j v_j|² / (m1 + m2) + U,
      v_j = ẋ_j + Ω ẑ × x_j the nodes' inertial velocities, U = Σ AE_i (L_s - l0_s)² / (2 l0_s)
      over the segments not cut and stretched (every one if two-sided), l0_s = l0_i(t) / M_i;
    - H: the bodies' as in :func:`invariants` plus Σ μ_j x_j × v_j + S × Ṡ / (m1 + m2),
      S = Σ μ_j x_j, Ṡ = Σ μ_j v_j, turned by Ω t about z;
    - the winches' power -Σ_s (t_s + t_e,s ε_s / 2) l0dot_i / M_i over the segments (t_s the
      segment's tension, kernel.chain_sums);
    - l0_i(t).

    Returns INV_OK, INV_BAD_LENGTH (a segment not cut with l0_s <= 0 or of zero length) or
    INV_BAD_STATE (out then NaN).
    """
    Om, m, n = P[P_OM], P[P_M], int(P[P_NC])
    tension_only = P[P_TO] != 0.0
    tau = t - P[P_TREF]
    oc = chain_offset(P)
    nn = int(P[oc + CH_NODES])
    m1, m2 = P[oc + CH_M1], P[oc + CH_M2]
    if not (y[0] * y[0] + y[1] * y[1] + y[2] * y[2] + y[3] * y[3] > 0.0
            and y[13] * y[13] + y[14] * y[14] + y[15] * y[15] + y[16] * y[16] > 0.0):
        return nan_fill(out, n, INV_BAD_STATE)
    A = quat_A(y[0], y[1], y[2], y[3])
    B = quat_A(y[13], y[14], y[15], y[16])
    L = np.empty(segments_count(P))                 # each segment's length
    c1x, c1y, c1z = body_centre(y, P, oc, nn, m1, m2)
    for i in range(n):
        o, oi = P_CAB + CAB * i, oc + CH_CAB + CHC * i
        M = int(P[oi + CH_SEG])
        first = int(P[oi + CH_FIRST])
        l0 = (P[o + C_L0] + P[o + C_L0DOT] * tau) / M
        px, py, pz = spin_point(c1x, c1y, c1z, A, P[o], P[o + 1], P[o + 2])
        for s in range(M):
            if s == M - 1:
                qx, qy, qz = spin_point(c1x + y[7], c1y + y[8], c1z + y[9], B, P[o + 3], P[o + 4], P[o + 5])
            else:
                j = NSTATE + 3 * (first + s)
                qx, qy, qz = y[j], y[j + 1], y[j + 2]
            lx, ly, lz = qx - px, qy - py, qz - pz
            k = first + i + s
            L[k] = math.sqrt(lx * lx + ly * ly + lz * lz)
            if (s > 0 or P[o + C_ALIVE] != 0.0) and not (l0 > 0.0 and L[k] > 0.0):
                return nan_fill(out, n, INV_BAD_LENGTH)
            px, py, pz = qx, qy, qz
    ts = np.empty(len(L))
    p1, p2, p3 = y[4] - Om * A[0, 2], y[5] - Om * A[1, 2], y[6] - Om * A[2, 2]         # ω1 - AΩẑ
    r1, r2, r3 = y[17] - Om * B[0, 2], y[18] - Om * B[1, 2], y[19] - Om * B[2, 2]      # ω2 - BΩẑ
    chain_sums(t, y, P, A, B, p1, p2, p3, r1, r2, r3, False, ts, ts, 0)
    U = 0.0
    power = 0.0
    for i in range(n):
        o, oi = P_CAB + CAB * i, oc + CH_CAB + CHC * i
        M = int(P[oi + CH_SEG])
        first = int(P[oi + CH_FIRST])
        l0dot = P[o + C_L0DOT] / M
        l0 = (P[o + C_L0] + P[o + C_L0DOT] * tau) / M
        for s in range(M):
            if s == 0 and P[o + C_ALIVE] == 0.0:
                continue
            k = first + i + s
            stretch = L[k] - l0
            te = P[o + C_AE] / l0 * stretch
            if L[k] > l0 or not tension_only:
                U += te * stretch
                power -= (ts[k] + 0.5 * te * (L[k] / l0 - 1.0)) * l0dot
            else:
                power -= ts[k] * l0dot
        out[INV_L0 + i] = P[o + C_L0] + P[o + C_L0DOT] * tau
    ke, H0, H1, H2 = bodies_momentum(P, A, B, y, m, Om)
    Sx = Sy = Sz = Dx = Dy = Dz = 0.0            # S = Σ μ_j x_j, its inertial rate Ṡ
    for i in range(n):
        oi = oc + CH_CAB + CHC * i
        mu = P[oi + CH_MU]
        first = int(P[oi + CH_FIRST])
        for s in range(int(P[oi + CH_SEG]) - 1):
            j = NSTATE + 3 * (first + s)
            jv = j + 3 * nn
            x0, x1, x2 = y[j], y[j + 1], y[j + 2]
            w0, w1, w2 = y[jv] - Om * x1, y[jv + 1] + Om * x0, y[jv + 2]       # ẋ_j + Ω ẑ × x_j
            ke += mu * (w0 * w0 + w1 * w1 + w2 * w2)
            H0 += mu * (x1 * w2 - x2 * w1)
            H1 += mu * (x2 * w0 - x0 * w2)
            H2 += mu * (x0 * w1 - x1 * w0)
            Sx += mu * x0
            Sy += mu * x1
            Sz += mu * x2
            Dx += mu * w0
            Dy += mu * w1
            Dz += mu * w2
    Mb = m1 + m2
    ke += (Dx * Dx + Dy * Dy + Dz * Dz) / Mb
    H0 += (Sy * Dz - Sz * Dy) / Mb
    H1 += (Sz * Dx - Sx * Dz) / Mb
    H2 += (Sx * Dy - Sy * Dx) / Mb
    return write_invariants(t, Om, ke, U, H0, H1, H2, power, out)
