"""The integration algorithm of :class:`cablestation.propagator.Propagator`, in one source that
runs two ways: as plain Python on numpy (the numpy path) and compiled by numba (the compiled
path, :mod:`cablestation.compiled`).

- DOP853, a port of scipy's ``scipy.integrate.DOP853`` (Hairer's 8(5,3) pair with its 7th order
  dense output): the same tableau, error norm, step-size control, first-step selection and
  interpolant, so both paths take the steps scipy's solver takes.
- Slack kinks of tension-only cables (l = l0), where the right-hand side is not smooth: a step
  is bounded at the kink predicted on the last step's interpolant (continued past its end when
  the kink is within a quarter step, else by the quadratic through the gaps l - l0 on it), and
  the integration restarts, reusing the step's last stage, where a step so bounded ends with a
  cable at l0 (within rtol l0, either side). The last short approach to a kink (under 5 % of the
  step size) is one Dormand-Prince 5(4) step (6 evaluations instead of DOP853's 15 with its
  interpolant), which the continued interpolant's prediction makes land on it. A trial step
  rejected while straddling a kink is retried to just past the kink located on the trial (just
  short of it if it is in the trial's last tenth), instead of shrinking by the error control (a
  cascade of rejections); a step that crosses anyway is re-integrated from its start to the
  kink located on its interpolant, and the integration restarts there.
- Sampling: each requested time is read off the dense output of the step that covers it.

The module needs only numpy, math and its sibling :mod:`cablestation.core.orbit` (the gravity
gradient), so that the compiled path can load a copy of the core from a stable path, where
numba's cache finds it again. The physics enters through the
module-level primitives ``rhs(t, y, P)`` and ``gaps(t, y, P)``: on the numpy path ``P.rhs`` is
:meth:`cablestation.nonlinear.Model.rhs` (nonlinear.py stays the statement of the physics);
the compiled path binds them to :func:`rhs_numba` and :func:`gaps_numba`, a second
implementation of eqs 1-15 on the flat parameter array of :func:`params`, which the tests hold
equal to the model. The gaps l - l0 (eq 15), which only locate kinks, are :func:`gaps_numba`'s
on both paths, so that both decide on the same numbers.

Integrator state lives in small float arrays owned by the propagator (indices below), so that a
call can stop anywhere and the next call continue.
"""

import json
import math
import os

import numpy as np

from .orbit import (
    body_potential,
    body_torque,
    jacobi,
    relative_force,
    relative_potential,
    vertical_spin,
)

# ---------------------------------------------------------------- DOP853 tableau
# scipy's coefficients (scipy/integrate/_ivp/dop853_coefficients.py, BSD-3-Clause), kept as
# data beside this file with scipy's digits.

N_STAGES = 12
N_STAGES_EXTENDED = 16
INTERPOLATOR_POWER = 7


def _tableau():
    """C, A, B, E3, E5 and D_COEF (the dense output's rows 4-7) from dop853.json."""
    with open(os.path.join(os.path.dirname(os.path.abspath(__file__)), "dop853.json")) as f:
        data = json.load(f)
    a = np.zeros((N_STAGES_EXTENDED, N_STAGES_EXTENDED))
    d = np.zeros((INTERPOLATOR_POWER - 3, N_STAGES_EXTENDED))
    e3, e5 = np.zeros(N_STAGES + 1), np.zeros(N_STAGES + 1)
    for r, c, v in data["A"]:
        a[r, c] = v
    for r, c, v in data["D"]:
        d[r, c] = v
    e3[:-1] = a[N_STAGES, :N_STAGES]
    for i, v in data["E3_from_B"]:
        e3[i] -= v
    for i, v in data["E5"]:
        e5[i] = v
    return np.array(data["C"]), a, a[N_STAGES, :N_STAGES], e3, e5, d


C, A, B, E3, E5, D_COEF = _tableau()

# Dormand-Prince 5(4), scipy's RK45 tableau (scipy/integrate/_ivp/rk.py), for the last short step
# to a kink (see short_step).
DP_STAGES = 6
DP_C = np.array([0.0, 1 / 5, 3 / 10, 4 / 5, 8 / 9, 1.0])
DP_A = np.zeros((DP_STAGES, DP_STAGES))
DP_A[1, :1] = [1 / 5]
DP_A[2, :2] = [3 / 40, 9 / 40]
DP_A[3, :3] = [44 / 45, -56 / 15, 32 / 9]
DP_A[4, :4] = [19372 / 6561, -25360 / 2187, 64448 / 6561, -212 / 729]
DP_A[5, :5] = [9017 / 3168, -355 / 33, 46732 / 5247, 49 / 176, -5103 / 18656]
DP_B = np.array([35 / 384, 0.0, 500 / 1113, 125 / 192, -2187 / 6784, 11 / 84])
DP_E = np.array([-71 / 57600, 0.0, 71 / 16695, -71 / 1920, 17253 / 339200, -22 / 525, 1 / 40])

A_EXTRA = A[N_STAGES + 1:]
C_EXTRA = C[N_STAGES + 1:]
SAFETY = 0.9                     # scipy's step-size control (scipy/integrate/_ivp/rk.py)
MIN_FACTOR = 0.2
MAX_FACTOR = 10.0
ERROR_EXPONENT = -1.0 / 8.0      # -1 / (error estimator order 7 + 1)
RELOCATE_PAST = 1.0001           # a rejected trial is retried to just past the kink on it ...
RELOCATE_BELOW = 0.9             # ... if the kink is between 1 % and 90 % of it (beyond: just short of it)
EXTRAPOLATE = 0.25               # kinks are predicted on the interpolant continued by 1/4 step ...
EXTRAPOLATION_SAMPLES = 4        # ... checked for a sign change at 4 points
SHORT = 0.05                     # a bounded step under SHORT x the step size is a short_step ...
SHORT_ERROR = 0.1                # ... kept if its error norm is under 0.1 (with 1, generated ring
                                 # designs lost 3-10x accuracy at rtol 1e-10; with 0.1 none seen)
N = NSTATE = 20                  # state size without nodes (layout of cablestation.nonlinear)

# solver scalars `sol`: time, |h| proposed, bound, last h, last step's start, finished
S_T, S_HABS, S_TBOUND, S_HPREV, S_TOLD, S_DONE = range(6)
SOL_SIZE = 6
# solver vectors `sv` rows: y, f = rhs(t, y), y at the last step's start
V_Y, V_F, V_YOLD = range(3)
# propagator scalars `st`
(ST_T, ST_H, ST_ALIVE, ST_SPAN, ST_SPAN_T0, ST_SPAN_H, ST_SPAN_T1, ST_EVENTS, ST_NBOUNDS, ST_GVALID,
 ST_GPREV, ST_TPREV, ST_NFEV, ST_FAIL_T) = range(14)
ST_SIZE = 14
# status codes of sample()
OK, FAIL_STEP, FAIL_NONFINITE = 0, 1, 2


# ---------------------------------------------------------------- primitives (numpy path)
def rhs(t, y, P):
    """dy/dt by the model's RHS P.rhs (numpy path)."""
    return P.rhs(t, y)


def gaps(t, y, P):
    """l_i - l0_i(t) of every cable at time t and state y (numpy path): :func:`gaps_numba` on
    the flat parameters P.flat, so that both paths locate kinks on the same numbers."""
    return gaps_numba(t, y, P.flat)


def combo(K, a, s):
    """Σ_{j<s} a_j K_j, summed in order j = 0, 1, ... (as :func:`combo_loop`; BLAS's np.dot,
    which scipy uses, sums in another order, and the error estimate, a small difference of
    large stage sums, would show it)."""
    return np.einsum("ij,i->j", K[:s], a[:s])


def sumsq(x):
    """Σ x_i², summed in order (as :func:`sumsq_loop`; numpy's pairwise sum differs)."""
    acc = 0.0
    for v in (x * x).tolist():
        acc += v
    return acc


def dense_fill(out, i, j, t_eval, t_old, h, D):
    """out[i:j] = the interpolant D = (y_old, F) of a step (t_old, t_old + h) at t_eval[i:j]."""
    x = ((t_eval[i:j] - t_old) / h)[:, None]
    y = np.zeros((j - i, D.shape[1]))
    for k in range(7):
        y += D[7 - k]
        if k % 2 == 0:
            y *= x
        else:
            y *= 1 - x
    out[i:j] = y + D[0]


# ---------------------------------------------------------------- primitives (compiled path)
def combo_loop(K, a, s):
    n = K.shape[1]
    out = np.zeros(n)
    for j in range(s):
        aj = a[j]
        if aj != 0.0:
            for i in range(n):
                out[i] += aj * K[j, i]
    return out


def sumsq_loop(x):
    acc = 0.0
    for v in x:
        acc += v * v
    return acc


def dense_fill_loop(out, i, j, t_eval, t_old, h, D):
    n = D.shape[1]
    for r in range(i, j):
        x = (t_eval[r] - t_old) / h
        for c in range(n):
            y = 0.0
            for k in range(7):
                y += D[7 - k, c]
                if k % 2 == 0:
                    y *= x
                else:
                    y *= 1 - x
            out[r, c] = y + D[0, c]


# P layout: Omega, m, tension_only, damped, n_cables, I1, I1^-1, I2, I2^-1 (row-major), T1, T2,
# t_ref, the orbit (rate n, tilt β, anomaly u0; n = 0: no orbit, see orbit.py), then for each
# cable a_i (3), b_i (3), AE_i, l0_i at t_ref, its payout rate l0dot_i, c_i and alive_i (1, or 0
# once cut): l0_i(t) = l0_i + l0dot_i (t - t_ref) (the winches). Then the chain block (heavy
# cables, docs/cables.md, cablestation/chains.py) at chain_offset(P): the bodies' masses m1, m2
# (with their lumped cable ends), the interior node count n and for each cable its segment
# count M_i (1: massless), node mass μ_i and the index of its first node (its nodes are
# first_i .. first_i + M_i - 2, in the state's order). With n = 0 the RHS is the paper's.
(P_OM, P_M, P_TO, P_DAMPED, P_NC, P_I1, P_I1INV, P_I2, P_I2INV, P_T1, P_T2, P_TREF, P_ORBIT_RATE, P_ORBIT_TILT,
 P_ORBIT_ANOMALY, P_CAB) = (0, 1, 2, 3, 4, 5, 14, 23, 32, 41, 44, 47, 48, 49, 50, 51)
CAB = 11                          # numbers per cable
C_AE, C_L0, C_L0DOT, C_C, C_ALIVE = 6, 7, 8, 9, 10
CH_M1, CH_M2, CH_NODES, CH_CAB = 0, 1, 2, 3          # the chain block
CHC = 3                           # numbers per cable in the chain block
CH_SEG, CH_MU, CH_FIRST = 0, 1, 2


def params_size(n):
    """The size of the flat parameter array P for n cables (the chain block included: its
    size does not depend on the node count, which the state carries)."""
    return P_CAB + CAB * n + CH_CAB + CHC * n


def chain_offset(P):
    """Where the chain block starts in P."""
    return P_CAB + CAB * int(P[P_NC])


def params(Omega, m, tension_only, damped, I1, I2, T_ext, a, b, AE, l0, c, l0dot, alive, t_ref, orbit=(0.0, 0.0, 0.0),
           chain=None):
    """The flat parameter array of :func:`rhs_numba`; ``orbit`` = (n [rad/s], β [rad], u0 [rad]);
    ``chain`` = (m1, m2, M, μ): the bodies' masses, M (N,) the segments and μ (N,) the node mass
    of each cable (docs/cables.md; None: every cable one segment, no nodes, m1 = m2 = 0, which
    only the heavy-cable RHS reads)."""
    n = len(AE)
    P = np.zeros(params_size(n))
    P[P_OM], P[P_M], P[P_TO], P[P_DAMPED], P[P_NC] = Omega, m, float(tension_only), float(damped), n
    P[P_I1:P_I1 + 9] = np.asarray(I1, float).ravel()
    P[P_I1INV:P_I1INV + 9] = np.linalg.inv(I1).ravel()
    P[P_I2:P_I2 + 9] = np.asarray(I2, float).ravel()
    P[P_I2INV:P_I2INV + 9] = np.linalg.inv(I2).ravel()
    P[P_T1:P_T1 + 6] = np.asarray(T_ext, float).ravel()
    P[P_ORBIT_RATE], P[P_ORBIT_TILT], P[P_ORBIT_ANOMALY] = orbit
    cab = P[P_CAB:P_CAB + CAB * n].reshape(n, CAB)
    cab[:, 0:3], cab[:, 3:6], cab[:, C_AE], cab[:, C_C] = a, b, AE, c
    oc = P_CAB + CAB * n
    ch = P[oc + CH_CAB:].reshape(n, CHC)
    ch[:, CH_SEG] = 1.0
    if chain is not None:
        m1, m2, M, mu = chain
        M = np.asarray(M, int)
        P[oc + CH_M1], P[oc + CH_M2], P[oc + CH_NODES] = m1, m2, int(np.sum(M - 1))
        ch[:, CH_SEG], ch[:, CH_MU], ch[:, CH_FIRST] = M, np.where(M > 1, mu, 0.0), np.r_[0, np.cumsum(M - 1)[:-1]]
    set_cables(P, t_ref, l0, l0dot, alive)
    return P


def segments_count(P):
    """Σ M_i: the number of segments (of gaps l - l0), N without heavy cables."""
    oc = chain_offset(P)
    total = 0
    for i in range(int(P[P_NC])):
        total += int(P[oc + CH_CAB + CHC * i + CH_SEG])
    return total


def set_cables(P, t_ref, l0, l0dot, alive):
    """Set the winch inputs in P: l0 (N,) at t_ref, payout rates l0dot (N,), alive (N,) flags."""
    n = int(P[P_NC])
    cab = P[P_CAB:P_CAB + CAB * n].reshape(n, CAB)
    P[P_TREF] = t_ref
    cab[:, C_L0], cab[:, C_L0DOT], cab[:, C_ALIVE] = l0, l0dot, np.asarray(alive, float)


def quat_A(q0, q1, q2, q3):
    """A (spin -> body) of quaternion (q0, q1, q2, q3), as rotations.quat_rows."""
    A = np.empty((3, 3))
    quat_fill(q0, q1, q2, q3, A)
    return A


def quat_fill(q0, q1, q2, q3, A):
    """A[:] = :func:`quat_A` (q0, q1, q2, q3), into an array of the caller's."""
    s = 2.0 / (q0 * q0 + q1 * q1 + q2 * q2 + q3 * q3)
    wx, wy, wz = s * q0 * q1, s * q0 * q2, s * q0 * q3
    xx, xy, xz = s * q1 * q1, s * q1 * q2, s * q1 * q3
    yy, yz, zz = s * q2 * q2, s * q2 * q3, s * q3 * q3
    A[0, 0], A[0, 1], A[0, 2] = 1.0 - yy - zz, xy + wz, xz - wy
    A[1, 0], A[1, 1], A[1, 2] = xy - wz, 1.0 - xx - zz, yz + wx
    A[2, 0], A[2, 1], A[2, 2] = xz + wy, yz - wx, 1.0 - xx - yy


def cable_vector(P, i, A, B, y):
    """l_i = R + Bᵀ b_i - Aᵀ a_i (eq 15) and |l_i|."""
    o = P_CAB + CAB * i
    ax, ay, az, bx, by, bz = P[o], P[o + 1], P[o + 2], P[o + 3], P[o + 4], P[o + 5]
    lx = y[7] + B[0, 0] * bx + B[1, 0] * by + B[2, 0] * bz - (A[0, 0] * ax + A[1, 0] * ay + A[2, 0] * az)
    ly = y[8] + B[0, 1] * bx + B[1, 1] * by + B[2, 1] * bz - (A[0, 1] * ax + A[1, 1] * ay + A[2, 1] * az)
    lz = y[9] + B[0, 2] * bx + B[1, 2] * by + B[2, 2] * bz - (A[0, 2] * ax + A[1, 2] * ay + A[2, 2] * az)
    return lx, ly, lz, math.sqrt(lx * lx + ly * ly + lz * lz)


def euler_rate(P, oI, oIinv, w0, w1, w2, T0, T1, T2, out, o):
    """out[o:o+3] = I⁻¹ (T - ω × I ω) (eqs 1, 2)."""
    h0 = P[oI] * w0 + P[oI + 1] * w1 + P[oI + 2] * w2
    h1 = P[oI + 3] * w0 + P[oI + 4] * w1 + P[oI + 5] * w2
    h2 = P[oI + 6] * w0 + P[oI + 7] * w1 + P[oI + 8] * w2
    g0 = T0 - (w1 * h2 - w2 * h1)
    g1 = T1 - (w2 * h0 - w0 * h2)
    g2 = T2 - (w0 * h1 - w1 * h0)
    for r in range(3):
        out[o + r] = P[oIinv + 3 * r] * g0 + P[oIinv + 3 * r + 1] * g1 + P[oIinv + 3 * r + 2] * g2


def quat_rate(y, o, w0, w1, w2, out):
    """out[o:o+4] = ½ q ⊗ (0, w) for the quaternion y[o:o+4]."""
    q0, q1, q2, q3 = y[o], y[o + 1], y[o + 2], y[o + 3]
    out[o] = 0.5 * (-q1 * w0 - q2 * w1 - q3 * w2)
    out[o + 1] = 0.5 * (q0 * w0 + q2 * w2 - q3 * w1)
    out[o + 2] = 0.5 * (q0 * w1 + q3 * w0 - q1 * w2)
    out[o + 3] = 0.5 * (q0 * w2 + q1 * w1 - q2 * w0)


def cable_sums(t, y, P, A, B, p1, p2, p3, r1, r2, r3, tensions, k0):
    """The cables' total force F (spin axes) and torques on body 1 and body 2 (body axes) at
    (t, y) (eqs 11-15, the unstretched lengths following their winches, cut cables carrying
    nothing); (p1, p2, p3) = ω1 - AΩẑ, (r1, r2, r3) = ω2 - BΩẑ. If k0 >= 0 the tensions are
    written to tensions[k0:k0 + N] (those set to 0 beforehand stay 0 for slack and cut cables).
    Returns (Fx, Fy, Fz, T1x, T1y, T1z, T2x, T2y, T2z)."""
    tension_only, damped = P[P_TO] != 0.0, P[P_DAMPED] != 0.0
    vx, vy, vz = y[10], y[11], y[12]
    Fx = Fy = Fz = T1x = T1y = T1z = T2x = T2y = T2z = 0.0
    tau = t - P[P_TREF]
    for i in range(int(P[P_NC])):
        o = P_CAB + CAB * i
        if P[o + C_ALIVE] == 0.0:                                # cut: no force from then on
            continue
        ax, ay, az, bx, by, bz = P[o], P[o + 1], P[o + 2], P[o + 3], P[o + 4], P[o + 5]
        AE, l0dot, c = P[o + C_AE], P[o + C_L0DOT], P[o + C_C]
        l0 = P[o + C_L0] + l0dot * tau                           # the winch
        lx, ly, lz, L = cable_vector(P, i, A, B, y)
        tn = AE / l0 * (L - l0)                                  # eq 13, l0 = l0(t)
        if damped and c != 0.0:
            ux, uy, uz = r2 * bz - r3 * by, r3 * bx - r1 * bz, r1 * by - r2 * bx
            sx, sy, sz = p2 * az - p3 * ay, p3 * ax - p1 * az, p1 * ay - p2 * ax
            dx = vx + B[0, 0] * ux + B[1, 0] * uy + B[2, 0] * uz - (A[0, 0] * sx + A[1, 0] * sy + A[2, 0] * sz)
            dy = vy + B[0, 1] * ux + B[1, 1] * uy + B[2, 1] * uz - (A[0, 1] * sx + A[1, 1] * sy + A[2, 1] * sz)
            dz = vz + B[0, 2] * ux + B[1, 2] * uy + B[2, 2] * uz - (A[0, 2] * sx + A[1, 2] * sy + A[2, 2] * sz)
            tn += c * ((lx * dx + ly * dy + lz * dz) / L - l0dot)
        if tension_only and (tn <= 0.0 or L <= l0):
            continue
        if k0 >= 0:
            tensions[k0 + i] = tn
        f = tn / L
        fx, fy, fz = f * lx, f * ly, f * lz
        Fx += fx
        Fy += fy
        Fz += fz
        t1x, t1y, t1z, t2x, t2y, t2z = cable_torques(A, B, ax, ay, az, bx, by, bz, fx, fy, fz)
        T1x += t1x
        T1y += t1y
        T1z += t1z
        T2x += t2x
        T2y += t2y
        T2z += t2z
    return Fx, Fy, Fz, T1x, T1y, T1z, T2x, T2y, T2z


def cable_torques(A, B, ax, ay, az, bx, by, bz, fx, fy, fz):
    """The torques of a cable force F (spin axes) on body 1, a × A F (eq 11), and on body 2,
    -b × B F (eq 12), each in its body's axes."""
    gx = A[0, 0] * fx + A[0, 1] * fy + A[0, 2] * fz
    gy = A[1, 0] * fx + A[1, 1] * fy + A[1, 2] * fz
    gz = A[2, 0] * fx + A[2, 1] * fy + A[2, 2] * fz
    hx = B[0, 0] * fx + B[0, 1] * fy + B[0, 2] * fz
    hy = B[1, 0] * fx + B[1, 1] * fy + B[1, 2] * fz
    hz = B[2, 0] * fx + B[2, 1] * fy + B[2, 2] * fz
    return (ay * gz - az * gy, az * gx - ax * gz, ax * gy - ay * gx,
            -(by * hz - bz * hy), -(bz * hx - bx * hz), -(bx * hy - by * hx))


def spin_point(cx, cy, cz, M, x, y, z):
    """c + Mᵀ v: a body-axes vector v (a body of attitude M, spin -> body) in the spin frame,
    added to the spin-frame point c (summed from c on, as the chains' points are)."""
    return (cx + M[0, 0] * x + M[1, 0] * y + M[2, 0] * z, cy + M[0, 1] * x + M[1, 1] * y + M[2, 1] * z,
            cz + M[0, 2] * x + M[1, 2] * y + M[2, 2] * z)


def body_axes(M, x, y, z):
    """M v: a spin-frame vector in the axes of a body of attitude M (A or B, spin -> body)."""
    return (M[0, 0] * x + M[0, 1] * y + M[0, 2] * z, M[1, 0] * x + M[1, 1] * y + M[1, 2] * z,
            M[2, 0] * x + M[2, 1] * y + M[2, 2] * z)


def gravity_gradient(t, y, P, A, B):
    """The gravity gradient at (t, y) (docs/orbit.md): the force on R (spin axes) and the
    torques on body 1 and body 2 (body axes), as (Fx, Fy, Fz, T1x, T1y, T1z, T2x, T2y, T2z)."""
    n = P[P_ORBIT_RATE]
    ox, oy, oz = vertical_spin(t, n, P[P_ORBIT_TILT], P[P_ORBIT_ANOMALY], P[P_OM])
    Fx, Fy, Fz = relative_force(P[P_M], n, ox, oy, oz, y[7], y[8], y[9])
    ax, ay, az = body_axes(A, ox, oy, oz)
    T1x, T1y, T1z = body_torque(n, P, P_I1, ax, ay, az)
    bx, by, bz = body_axes(B, ox, oy, oz)
    T2x, T2y, T2z = body_torque(n, P, P_I2, bx, by, bz)
    return Fx, Fy, Fz, T1x, T1y, T1z, T2x, T2y, T2z


def rhs_numba(t, y, P):
    """dy/dt (eqs 1, 2, 8, 11-15 and the quaternion kinematics, with the gravity gradient of
    :func:`gravity_gradient` on an orbit) on the flat parameters P: the compiled path's
    statement of the physics of :meth:`cablestation.nonlinear.Model.rhs`; with heavy cables
    :func:`rhs_chains`."""
    if P[chain_offset(P) + CH_NODES] != 0.0:
        return rhs_chains(t, y, P)
    Om, m = P[P_OM], P[P_M]
    A = quat_A(y[0], y[1], y[2], y[3])
    B = quat_A(y[13], y[14], y[15], y[16])
    p1, p2, p3 = y[4] - Om * A[0, 2], y[5] - Om * A[1, 2], y[6] - Om * A[2, 2]         # ω1 - AΩẑ
    r1, r2, r3 = y[17] - Om * B[0, 2], y[18] - Om * B[1, 2], y[19] - Om * B[2, 2]      # ω2 - BΩẑ
    vx, vy, vz = y[10], y[11], y[12]
    Fx, Fy, Fz, T1x, T1y, T1z, T2x, T2y, T2z = cable_sums(t, y, P, A, B, p1, p2, p3, r1, r2, r3, y, -1)
    if P[P_ORBIT_RATE] != 0.0:                           # on an orbit: the gravity gradient (orbit.py)
        gx, gy, gz, g1x, g1y, g1z, g2x, g2y, g2z = gravity_gradient(t, y, P, A, B)
        Fx, Fy, Fz = Fx - gx, Fy - gy, Fz - gz
        T1x, T1y, T1z, T2x, T2y, T2z = T1x + g1x, T1y + g1y, T1z + g1z, T2x + g2x, T2y + g2y, T2z + g2z
    out = np.empty(N)
    quat_rate(y, 0, p1, p2, p3, out)
    euler_rate(P, P_I1, P_I1INV, y[4], y[5], y[6], T1x + P[P_T1], T1y + P[P_T1 + 1], T1z + P[P_T1 + 2], out, 4)
    out[7], out[8], out[9] = vx, vy, vz
    out[10] = 2.0 * Om * vy + Om * Om * y[7] - Fx / m                                  # eq 8
    out[11] = -2.0 * Om * vx + Om * Om * y[8] - Fy / m
    out[12] = -Fz / m
    quat_rate(y, 13, r1, r2, r3, out)
    euler_rate(P, P_I2, P_I2INV, y[17], y[18], y[19], T2x + P[P_T2], T2y + P[P_T2 + 1], T2z + P[P_T2 + 2],
               out, 17)
    return out


def gaps_numba(t, y, P):
    """l_s - l0_s(t) of every segment at time t, shape (Σ M_i,) (one per cable without heavy
    cables), on the flat parameters P; a cut segment has no kink and its gap is held at 1 m."""
    A = quat_A(y[0], y[1], y[2], y[3])
    B = quat_A(y[13], y[14], y[15], y[16])
    n = int(P[P_NC])
    oc = chain_offset(P)
    tau = t - P[P_TREF]
    if P[oc + CH_NODES] == 0.0:
        g = np.empty(n)
        for i in range(n):
            o = P_CAB + CAB * i
            if P[o + C_ALIVE] == 0.0:
                g[i] = 1.0
            else:
                g[i] = cable_vector(P, i, A, B, y)[3] - (P[o + C_L0] + P[o + C_L0DOT] * tau)
        return g
    g = np.empty(segments_count(P))
    nn = int(P[oc + CH_NODES])
    m1, m2 = P[oc + CH_M1], P[oc + CH_M2]
    r1x, r1y, r1z = body_centre(y, P, oc, nn, m1, m2)
    k = 0
    for i in range(n):
        o, oi = P_CAB + CAB * i, oc + CH_CAB + CHC * i
        M = int(P[oi + CH_SEG])
        first = int(P[oi + CH_FIRST])
        l0 = (P[o + C_L0] + P[o + C_L0DOT] * tau) / M
        ax, ay, az, bx, by, bz = P[o], P[o + 1], P[o + 2], P[o + 3], P[o + 4], P[o + 5]
        px, py, pz = spin_point(r1x, r1y, r1z, A, ax, ay, az)
        for s in range(M):
            if s == M - 1:
                qx, qy, qz = spin_point(r1x + y[7], r1y + y[8], r1z + y[9], B, bx, by, bz)
            else:
                j = NSTATE + 3 * (first + s)
                qx, qy, qz = y[j], y[j + 1], y[j + 2]
            if s == 0 and P[o + C_ALIVE] == 0.0:
                g[k] = 1.0
            else:
                lx, ly, lz = qx - px, qy - py, qz - pz
                g[k] = math.sqrt(lx * lx + ly * ly + lz * lz) - l0
            px, py, pz = qx, qy, qz
            k += 1
    return g


def body_centre(y, P, oc, nn, m1, m2):
    """r1 = -(m2 R + Σ μ_j x_j) / (m1 + m2): body 1's centre with the system's at the origin
    (chains.body_centre)."""
    Sx = Sy = Sz = 0.0
    for i in range(int(P[P_NC])):
        oi = oc + CH_CAB + CHC * i
        mu = P[oi + CH_MU]
        first = int(P[oi + CH_FIRST])
        for k in range(int(P[oi + CH_SEG]) - 1):
            j = NSTATE + 3 * (first + k)
            Sx += mu * y[j]
            Sy += mu * y[j + 1]
            Sz += mu * y[j + 2]
    Mb = m1 + m2
    return -(m2 * y[7] + Sx) / Mb, -(m2 * y[8] + Sy) / Mb, -(m2 * y[9] + Sz) / Mb


def chain_sums(t, y, P, A, B, p1, p2, p3, r1, r2, r3, nodes, acc, tensions, k0):
    """The heavy cables' sums at (t, y) (docs/cables.md, cablestation/chains.py): each segment
    a cable of eq 13 with l0_s(t) = (l0_i + l0dot_i τ) / M_i, damping c_i M_i on its strain rate
    dL_s/dt - l0dot_i / M_i, tension-only if the case is; a cut cable's first segment carries
    nothing. Segment s of cable i runs from body 1's attachment through its nodes to body 2's;
    its force F_s = t_s l_s / L_s pulls its start by +F_s and its end by -F_s. Returns the
    forces on body 1 and body 2 (spin axes) and their torques (body axes, eqs 11-12): (F1x,
    F1y, F1z, F2x, F2y, F2z, T1x, T1y, T1z, T2x, T2y, T2z); with ``nodes`` the forces
    on the nodes are added to acc[3j:3j + 3] (node j); if k0 >= 0, each segment's tension is
    written to tensions[k0 + k] (0 for a slack or cut one), k = first_i + i + s the segment's
    index, cable by cable as in gaps_numba (so cable i's at body 1's end is k = first_i + i, at
    body 2's k = first_i + i + M_i - 1). (p1, p2, p3) = ω1 - AΩẑ, (r1, r2, r3) = ω2 - BΩẑ."""
    tension_only, damped = P[P_TO] != 0.0, P[P_DAMPED] != 0.0
    oc = chain_offset(P)
    nn = int(P[oc + CH_NODES])
    m1, m2 = P[oc + CH_M1], P[oc + CH_M2]
    Mb = m1 + m2
    c1x, c1y, c1z = body_centre(y, P, oc, nn, m1, m2)
    v1x = v1y = v1z = 0.0
    if damped:
        Sx = Sy = Sz = 0.0
        for i in range(int(P[P_NC])):
            oi = oc + CH_CAB + CHC * i
            mu = P[oi + CH_MU]
            first = int(P[oi + CH_FIRST])
            for k in range(int(P[oi + CH_SEG]) - 1):
                j = NSTATE + 3 * (nn + first + k)
                Sx += mu * y[j]
                Sy += mu * y[j + 1]
                Sz += mu * y[j + 2]
        v1x, v1y, v1z = -(m2 * y[10] + Sx) / Mb, -(m2 * y[11] + Sy) / Mb, -(m2 * y[12] + Sz) / Mb
    F1x = F1y = F1z = F2x = F2y = F2z = T1x = T1y = T1z = T2x = T2y = T2z = 0.0
    tau = t - P[P_TREF]
    for i in range(int(P[P_NC])):
        o, oi = P_CAB + CAB * i, oc + CH_CAB + CHC * i
        M = int(P[oi + CH_SEG])
        first = int(P[oi + CH_FIRST])
        ax, ay, az, bx, by, bz = P[o], P[o + 1], P[o + 2], P[o + 3], P[o + 4], P[o + 5]
        AE, l0dot, c = P[o + C_AE], P[o + C_L0DOT] / M, P[o + C_C] * M
        l0 = (P[o + C_L0] + P[o + C_L0DOT] * tau) / M
        k_seg = AE / l0
        px, py, pz = spin_point(c1x, c1y, c1z, A, ax, ay, az)        # body 1's attachment
        ux = uy = uz = 0.0
        if damped:
            sx, sy, sz = p2 * az - p3 * ay, p3 * ax - p1 * az, p1 * ay - p2 * ax
            ux, uy, uz = spin_point(v1x, v1y, v1z, A, sx, sy, sz)
        for s in range(M):
            wx = wy = wz = 0.0
            if s == M - 1:                                            # body 2's attachment
                qx, qy, qz = spin_point(c1x + y[7], c1y + y[8], c1z + y[9], B, bx, by, bz)
                if damped:
                    sx, sy, sz = r2 * bz - r3 * by, r3 * bx - r1 * bz, r1 * by - r2 * bx
                    wx, wy, wz = spin_point(v1x + y[10], v1y + y[11], v1z + y[12], B, sx, sy, sz)
            else:
                j = NSTATE + 3 * (first + s)
                qx, qy, qz = y[j], y[j + 1], y[j + 2]
                if damped:
                    jv = j + 3 * nn
                    wx, wy, wz = y[jv], y[jv + 1], y[jv + 2]
            lx, ly, lz = qx - px, qy - py, qz - pz
            L = math.sqrt(lx * lx + ly * ly + lz * lz)
            tn = k_seg * (L - l0)                                     # eq 13, per segment
            if damped and c != 0.0:
                tn += c * ((lx * (wx - ux) + ly * (wy - uy) + lz * (wz - uz)) / L - l0dot)
            carries = not (s == 0 and P[o + C_ALIVE] == 0.0) and not (tension_only and (tn <= 0.0 or L <= l0))
            if k0 >= 0:
                tensions[k0 + first + i + s] = tn if carries else 0.0
            if carries:
                f = tn / L
                fx, fy, fz = f * lx, f * ly, f * lz
                if s == 0:
                    F1x += fx
                    F1y += fy
                    F1z += fz
                    gx, gy, gz = body_axes(A, fx, fy, fz)
                    T1x += ay * gz - az * gy                          # eq 11: a × A F
                    T1y += az * gx - ax * gz
                    T1z += ax * gy - ay * gx
                elif nodes:
                    j = 3 * (first + s - 1)
                    acc[j] += fx
                    acc[j + 1] += fy
                    acc[j + 2] += fz
                if s == M - 1:
                    F2x -= fx
                    F2y -= fy
                    F2z -= fz
                    hx, hy, hz = body_axes(B, fx, fy, fz)
                    T2x -= by * hz - bz * hy                          # eq 12: b × B (-F)
                    T2y -= bz * hx - bx * hz
                    T2z -= bx * hy - by * hx
                elif nodes:
                    j = 3 * (first + s)
                    acc[j] -= fx
                    acc[j + 1] -= fy
                    acc[j + 2] -= fz
            px, py, pz, ux, uy, uz = qx, qy, qz, wx, wy, wz
    return F1x, F1y, F1z, F2x, F2y, F2z, T1x, T1y, T1z, T2x, T2y, T2z


def rhs_chains(t, y, P):
    """dy/dt with heavy cables (docs/cables.md): eqs 1, 2 with the end segments' torques,
    R̈ = Ω-terms + F2/m2 - F1/m1 (eq 8 extended) and ẍ_j = Ω-terms + f_j/μ_j, the gravity gradient
    on R, on each node (per unit mass) and on the bodies on an orbit: the statement of
    :meth:`cablestation.nonlinear.Model._rhs_chains` on the flat parameters P."""
    Om = P[P_OM]
    oc = chain_offset(P)
    nn = int(P[oc + CH_NODES])
    m1, m2 = P[oc + CH_M1], P[oc + CH_M2]
    A = quat_A(y[0], y[1], y[2], y[3])
    B = quat_A(y[13], y[14], y[15], y[16])
    p1, p2, p3 = y[4] - Om * A[0, 2], y[5] - Om * A[1, 2], y[6] - Om * A[2, 2]         # ω1 - AΩẑ
    r1, r2, r3 = y[17] - Om * B[0, 2], y[18] - Om * B[1, 2], y[19] - Om * B[2, 2]      # ω2 - BΩẑ
    out = np.empty(len(y))
    acc = out[NSTATE + 3 * nn:]
    for j in range(3 * nn):
        acc[j] = 0.0
    F1x, F1y, F1z, F2x, F2y, F2z, T1x, T1y, T1z, T2x, T2y, T2z = chain_sums(t, y, P, A, B, p1, p2, p3, r1, r2, r3,
                                                                             True, acc, y, -1)
    ax_, ay_, az_ = F2x / m2 - F1x / m1, F2y / m2 - F1y / m1, F2z / m2 - F1z / m1
    n = P[P_ORBIT_RATE]
    ox = oy = oz = 0.0
    if n != 0.0:                           # on an orbit: the gravity gradient (orbit.py)
        gx, gy, gz, g1x, g1y, g1z, g2x, g2y, g2z = gravity_gradient(t, y, P, A, B)
        m = P[P_M]
        ax_, ay_, az_ = ax_ + gx / m, ay_ + gy / m, az_ + gz / m
        T1x, T1y, T1z, T2x, T2y, T2z = T1x + g1x, T1y + g1y, T1z + g1z, T2x + g2x, T2y + g2y, T2z + g2z
        ox, oy, oz = vertical_spin(t, n, P[P_ORBIT_TILT], P[P_ORBIT_ANOMALY], Om)
    quat_rate(y, 0, p1, p2, p3, out)
    euler_rate(P, P_I1, P_I1INV, y[4], y[5], y[6], T1x + P[P_T1], T1y + P[P_T1 + 1], T1z + P[P_T1 + 2], out, 4)
    vx, vy, vz = y[10], y[11], y[12]
    out[7], out[8], out[9] = vx, vy, vz
    out[10] = 2.0 * Om * vy + Om * Om * y[7] + ax_                                     # eq 8
    out[11] = -2.0 * Om * vx + Om * Om * y[8] + ay_
    out[12] = az_
    quat_rate(y, 13, r1, r2, r3, out)
    euler_rate(P, P_I2, P_I2INV, y[17], y[18], y[19], T2x + P[P_T2], T2y + P[P_T2 + 1], T2z + P[P_T2 + 2],
               out, 17)
    for i in range(int(P[P_NC])):
        oi = oc + CH_CAB + CHC * i
        mu = P[oi + CH_MU]
        first = int(P[oi + CH_FIRST])
        for k in range(int(P[oi + CH_SEG]) - 1):
            j = 3 * (first + k)
            x, v = NSTATE + j, NSTATE + 3 * nn + j
            out[x], out[x + 1], out[x + 2] = y[v], y[v + 1], y[v + 2]
            acc[j] = 2.0 * Om * y[v + 1] + Om * Om * y[x] + acc[j] / mu
            acc[j + 1] = -2.0 * Om * y[v] + Om * Om * y[x + 1] + acc[j + 1] / mu
            acc[j + 2] = acc[j + 2] / mu
            if n != 0.0:                                 # the gravity gradient per unit mass
                hx, hy, hz = relative_force(1.0, n, ox, oy, oz, y[x], y[x + 1], y[x + 2])
                acc[j] += hx
                acc[j + 1] += hy
                acc[j + 2] += hz
    return out


# Response quantities of one state (state_outputs): q = (φ', r, θ') (9), q' (9), |R|, ω1 (3), ω2 (3),
# the cables' tensions (n; at body 1's ends), then those at body 2's ends (n) and each cable's
# deflection (n); and the equilibrium they refer to, E: A_e, B_e (row-major), R_e.
OUT_Q, OUT_QDOT, OUT_SEP, OUT_OMEGA1, OUT_OMEGA2, OUT_TENSION = 0, 9, 18, 19, 22, 25
E_A, E_B, E_R, E_SIZE = 0, 9, 18, 21


def OUT_TENSION_B(n):
    """Where the tensions at body 2's ends start, for n cables."""
    return OUT_TENSION + n


def OUT_DEFLECTION(n):
    """Where the cables' deflections start, for n cables."""
    return OUT_TENSION + 2 * n


def out_size(n):
    """The size of state_outputs' full output for n cables (OUT_TENSION + n: without the body-2
    tensions and deflections)."""
    return OUT_TENSION + 3 * n


def equilibrium_params(A_e, B_e, R_e):
    """The flat equilibrium array E of :func:`state_outputs`."""
    return np.concatenate([np.asarray(A_e, float).ravel(), np.asarray(B_e, float).ravel(), np.asarray(R_e, float)])


def relative_rotation(M, E, o, out, k):
    """out[k:k+3] = -v with exp(ṽ) = M M_eᵀ, M_e = E[o:o+9] row-major: the rotation vector of
    :func:`cablestation.coords.q_from_states` (as rotations._log_one)."""
    m00 = M[0, 0] * E[o] + M[0, 1] * E[o + 1] + M[0, 2] * E[o + 2]
    m11 = M[1, 0] * E[o + 3] + M[1, 1] * E[o + 4] + M[1, 2] * E[o + 5]
    m22 = M[2, 0] * E[o + 6] + M[2, 1] * E[o + 7] + M[2, 2] * E[o + 8]
    m01 = M[0, 0] * E[o + 3] + M[0, 1] * E[o + 4] + M[0, 2] * E[o + 5]
    m10 = M[1, 0] * E[o] + M[1, 1] * E[o + 1] + M[1, 2] * E[o + 2]
    m02 = M[0, 0] * E[o + 6] + M[0, 1] * E[o + 7] + M[0, 2] * E[o + 8]
    m20 = M[2, 0] * E[o] + M[2, 1] * E[o + 1] + M[2, 2] * E[o + 2]
    m12 = M[1, 0] * E[o + 6] + M[1, 1] * E[o + 7] + M[1, 2] * E[o + 8]
    m21 = M[2, 0] * E[o + 3] + M[2, 1] * E[o + 4] + M[2, 2] * E[o + 5]
    x, y, z = 0.5 * (m21 - m12), 0.5 * (m02 - m20), 0.5 * (m10 - m01)
    s = math.sqrt(x * x + y * y + z * z)
    angle = math.atan2(s, 0.5 * (m00 + m11 + m22 - 1.0))
    f = angle / s if s > 1e-12 else 1.0 + angle * angle / 6.0
    out[k], out[k + 1], out[k + 2] = -f * x, -f * y, -f * z


def state_outputs(t, y, P, E, out, AB):
    """out = the response quantities of state y at time t (layout OUT_*), as
    :func:`cablestation.responses.nonlinear_outputs` gives them for one state (which the tests
    hold equal): the FMU's outputs, one state at a time, on both paths. The tension
    OUT_TENSION + i is cable i's at body 1's end; if out holds :func:`out_size` (n) numbers,
    OUT_TENSION_B(n) + i is its tension at body 2's end (``tensions_b``; a massless cable's
    tension again) and OUT_DEFLECTION(n) + i the largest distance of one of its nodes from the
    chord between its attachments (``deflection``, :func:`cablestation.chains.deflection`; 0 for
    a massless cable). An out of OUT_TENSION + n numbers gets the tensions at body 1's ends only.
    AB, shape (2, 3, 3), is room for A and B."""
    Om = P[P_OM]
    n = int(P[P_NC])
    full = len(out) >= out_size(n)
    A, B = AB[0], AB[1]
    quat_fill(y[0], y[1], y[2], y[3], A)
    quat_fill(y[13], y[14], y[15], y[16], B)
    relative_rotation(A, E, E_A, out, OUT_Q)
    relative_rotation(B, E, E_B, out, OUT_Q + 6)
    for r in range(3):
        out[OUT_Q + 3 + r] = y[7 + r] - E[E_R + r]
        out[OUT_QDOT + r] = y[4 + r] - Om * A[r, 2]
        out[OUT_QDOT + 3 + r] = y[10 + r]
        out[OUT_QDOT + 6 + r] = y[17 + r] - Om * B[r, 2]
        out[OUT_OMEGA1 + r] = y[4 + r]
        out[OUT_OMEGA2 + r] = y[17 + r]
    out[OUT_SEP] = math.sqrt(y[7] * y[7] + y[8] * y[8] + y[9] * y[9])
    oc = chain_offset(P)
    if P[oc + CH_NODES] != 0.0:                       # heavy cables: each segment's tension
        ts = np.empty(segments_count(P))
        chain_sums(t, y, P, A, B, out[OUT_QDOT], out[OUT_QDOT + 1], out[OUT_QDOT + 2], out[OUT_QDOT + 6],
                   out[OUT_QDOT + 7], out[OUT_QDOT + 8], False, ts, ts, 0)
        for i in range(n):
            oi = oc + CH_CAB + CHC * i
            k = int(P[oi + CH_FIRST]) + i
            out[OUT_TENSION + i] = ts[k]
            if full:
                out[OUT_TENSION + n + i] = ts[k + int(P[oi + CH_SEG]) - 1]
        if full:
            chain_deflections(y, P, A, B, out, OUT_TENSION + 2 * n)
        return
    for i in range(n):
        out[OUT_TENSION + i] = 0.0
    cable_sums(t, y, P, A, B, out[OUT_QDOT], out[OUT_QDOT + 1], out[OUT_QDOT + 2], out[OUT_QDOT + 6],
               out[OUT_QDOT + 7], out[OUT_QDOT + 8], out, OUT_TENSION)
    if full:
        for i in range(n):
            out[OUT_TENSION + n + i] = out[OUT_TENSION + i]
            out[OUT_TENSION + 2 * n + i] = 0.0


def chain_deflections(y, P, A, B, out, k0):
    """out[k0 + i] = cable i's largest distance of a node from the chord between its attachments
    at state y [m] (:func:`cablestation.chains.deflection`; 0 for a cable without nodes)."""
    oc = chain_offset(P)
    nn = int(P[oc + CH_NODES])
    c1x, c1y, c1z = body_centre(y, P, oc, nn, P[oc + CH_M1], P[oc + CH_M2])
    for i in range(int(P[P_NC])):
        o, oi = P_CAB + CAB * i, oc + CH_CAB + CHC * i
        out[k0 + i] = 0.0
        M = int(P[oi + CH_SEG])
        if M < 2:
            continue
        first = int(P[oi + CH_FIRST])
        px, py, pz = spin_point(c1x, c1y, c1z, A, P[o], P[o + 1], P[o + 2])
        qx, qy, qz = spin_point(c1x + y[7], c1y + y[8], c1z + y[9], B, P[o + 3], P[o + 4], P[o + 5])
        ux, uy, uz = qx - px, qy - py, qz - pz
        c = math.sqrt(ux * ux + uy * uy + uz * uz)
        ux, uy, uz = ux / c, uy / c, uz / c
        worst = 0.0
        for s in range(M - 1):
            j = NSTATE + 3 * (first + s)
            dx, dy, dz = y[j] - px, y[j + 1] - py, y[j + 2] - pz
            a = dx * ux + dy * uy + dz * uz
            wx, wy, wz = dx - a * ux, dy - a * uy, dz - a * uz
            worst = max(worst, math.sqrt(wx * wx + wy * wy + wz * wz))
        out[k0 + i] = worst


def orbit_potential(t, y, P, A, B):
    """The gravity-gradient potential V of state y at time t with attitudes A, B [J]
    (docs/orbit.md): ½ m n² (R² - 3 (ô·R)²) + Σ_i (3/2) n² ô_i·I_i ô_i; 0 without an orbit."""
    n = P[P_ORBIT_RATE]
    if n == 0.0:
        return 0.0
    ox, oy, oz = vertical_spin(t, n, P[P_ORBIT_TILT], P[P_ORBIT_ANOMALY], P[P_OM])
    ax, ay, az = body_axes(A, ox, oy, oz)
    bx, by, bz = body_axes(B, ox, oy, oz)
    return (relative_potential(P[P_M], n, ox, oy, oz, y[7], y[8], y[9]) + body_potential(n, P, P_I1, ax, ay, az)
            + body_potential(n, P, P_I2, bx, by, bz))


def state_jacobi(t, y, P, E, Hx, Hy, Hz):
    """The Jacobi integral J = E + V - n ĥ·H of state y at time t [J] (docs/orbit.md), from its
    energy E and inertial angular momentum H (:func:`cablestation.core.invariants.invariants`'
    INV_ENERGY and INV_H); J = E without an orbit. As :meth:`cablestation.nonlinear.Model.jacobi`
    for one state."""
    n = P[P_ORBIT_RATE]
    if n == 0.0:
        return E
    A = quat_A(y[0], y[1], y[2], y[3])
    B = quat_A(y[13], y[14], y[15], y[16])
    return jacobi(E, orbit_potential(t, y, P, A, B), n, P[P_ORBIT_TILT], Hx, Hy, Hz)


# ---------------------------------------------------------------- DOP853 (scipy's, step by step)
def rms(x):
    return math.sqrt(sumsq(x)) / math.sqrt(x.size)


def select_initial_step(st, t0, y0, f0, t_bound, rtol, atol, P):
    """scipy.integrate._ivp.common.select_initial_step (Hairer, Nørsett, Wanner, II.4), order 7."""
    interval_length = abs(t_bound - t0)
    if interval_length == 0.0:
        return 0.0
    scale = atol + np.abs(y0) * rtol
    d0 = rms(y0 / scale)
    d1 = rms(f0 / scale)
    if d0 < 1e-5 or d1 < 1e-5:
        h0 = 1e-6
    else:
        h0 = 0.01 * d0 / d1
    h0 = min(h0, interval_length)
    f1 = rhs(t0 + h0, y0 + h0 * f0, P)
    st[ST_NFEV] += 1
    d2 = rms((f1 - f0) / scale) / h0
    if d1 <= 1e-15 and d2 <= 1e-15:
        h1 = max(1e-6, h0 * 1e-3)
    else:
        h1 = (0.01 / max(d1, d2)) ** (1.0 / 8.0)
    return min(100 * h0, h1, interval_length)


def init_solver(st, sol, sv, t, y, t_bound, first, rtol, atol, P):
    """A fresh solver at (t, y) (scipy's DOP853(..., first_step=first or None))."""
    f = rhs(t, y, P)
    st[ST_NFEV] += 1
    start_solver(st, sol, sv, t, y, f, t_bound, first, rtol, atol, P)


def start_solver(st, sol, sv, t, y, f, t_bound, first, rtol, atol, P):
    """:func:`init_solver` with f = rhs(t, y) already known (the last stage of the step that
    ended at t: DOP853's first-same-as-last)."""
    sv[V_Y] = y
    sv[V_F] = f
    sol[S_T], sol[S_TBOUND], sol[S_DONE], sol[S_HPREV] = t, t_bound, 0.0, np.nan
    sol[S_HABS] = first if first > 0.0 else select_initial_step(st, t, sv[V_Y], sv[V_F], t_bound, rtol, atol, P)


def rk_step(st, t, y, f, h, K, P):
    """scipy's rk_step: the 12 stages; K[0:13] = stage derivatives, returns y_new."""
    K[0] = f
    for s in range(1, N_STAGES):
        K[s] = rhs(t + C[s] * h, y + combo(K, A[s], s) * h, P)
    y_new = y + h * combo(K, B, N_STAGES)
    K[N_STAGES] = rhs(t + h, y_new, P)
    st[ST_NFEV] += N_STAGES
    return y_new


def error_norm(K, h, scale):
    """DOP853's error estimate (scipy's _estimate_error_norm)."""
    err5 = combo(K, E5, N_STAGES + 1) / scale
    err3 = combo(K, E3, N_STAGES + 1) / scale
    e5 = sumsq(err5)
    e3 = sumsq(err3)
    if e5 == 0.0 and e3 == 0.0:
        return 0.0
    return abs(h) * e5 / math.sqrt((e5 + 0.01 * e3) * scale.size)


def step(st, sol, sv, K, rtol, atol, P, g, G1, kinks):
    """One accepted step (scipy's OdeSolver.step and RungeKutta._step_impl, forward in time).

    With ``kinks``, ``g`` holds the gaps l - l0 at the step's start (0 at a kink) and ``G1``
    those at the previous step's start: a trial rejected while a cable's gap changes sign over
    it is retried to RELOCATE_PAST times the distance to the crossing (the quadratic through
    the gaps at the two starts and the trial's end, or their secant), or to that distance over
    RELOCATE_PAST if the crossing is in the trial's last tenth (just short of the kink, which a
    short step then reaches), rather than shrunk by the error control (once a step: after that
    the error control decides).
    Returns False if the step size fell below scipy's minimum.
    """
    t, t_bound = sol[S_T], sol[S_TBOUND]
    if t == t_bound:
        sol[S_TOLD], sol[S_DONE] = t, 1.0
        return True
    sol[S_DONE] = 0.0
    y = sv[V_Y].copy()
    min_step = 10 * abs(np.nextafter(t, np.inf) - t)
    h_abs = max(sol[S_HABS], min_step)
    rejected = relocated = False
    while True:
        if h_abs < min_step:
            return False
        t_new = min(t + h_abs, t_bound)
        h = t_new - t
        h_abs = abs(h)
        y_new = rk_step(st, t, y, sv[V_F], h, K, P)
        scale = atol + np.maximum(np.abs(y), np.abs(y_new)) * rtol
        err = error_norm(K, h, scale)
        if err < 1:
            factor = MAX_FACTOR if err == 0 else min(MAX_FACTOR, SAFETY * err ** ERROR_EXPONENT)
            if rejected:
                factor = min(1.0, factor)
            h_abs *= factor
            break
        factor = max(MIN_FACTOR, SAFETY * err ** ERROR_EXPONENT) if np.isfinite(err) else MIN_FACTOR
        if kinks and not relocated:
            g_new = gaps(t_new, y_new, P)
            cross = (g * g_new < 0.0)
            if np.any(cross):
                if st[ST_GPREV] != 0.0:
                    gs = np.empty((3, len(g)))
                    gs[0], gs[1], gs[2] = G1, g, g_new
                    t_c = first_root(np.array([st[ST_TPREV], t, t_new]), gs, t, t_new, g)
                else:
                    t_c = t + np.min(h * g[cross] / (g[cross] - g_new[cross]))
                frac = RELOCATE_PAST * (t_c - t) / h
                if 0.01 < frac < RELOCATE_BELOW:
                    factor, relocated = frac, True
                elif RELOCATE_BELOW <= frac < RELOCATE_PAST:          # near the trial's end: stop short
                    factor, relocated = frac / (RELOCATE_PAST * RELOCATE_PAST), True
        h_abs *= factor
        rejected = True
    sol[S_HPREV], sol[S_TOLD], sol[S_T], sol[S_HABS] = h, t, t_new, h_abs
    sv[V_YOLD] = y
    sv[V_Y] = y_new
    sv[V_F] = K[N_STAGES]
    if t_new - t_bound >= 0:
        sol[S_DONE] = 1.0
    return True


def dense(st, sol, sv, K, P, D):
    """The last step's interpolant (scipy's DOP853._dense_output_impl): D = (y_old, F0..F6)."""
    h, t_old, y_old = sol[S_HPREV], sol[S_TOLD], sv[V_YOLD]
    for s in range(N_STAGES + 1, N_STAGES_EXTENDED):
        K[s] = rhs(t_old + C_EXTRA[s - N_STAGES - 1] * h, y_old + combo(K, A_EXTRA[s - N_STAGES - 1], s) * h, P)
    st[ST_NFEV] += N_STAGES_EXTENDED - N_STAGES - 1
    f_old = K[0]
    delta_y = sv[V_Y] - y_old
    D[0] = y_old
    D[1] = delta_y
    D[2] = h * f_old - delta_y
    D[3] = 2 * delta_y - h * (sv[V_F] + f_old)
    for r in range(INTERPOLATOR_POWER - 3):
        D[4 + r] = h * combo(K, D_COEF[r], N_STAGES_EXTENDED)
    st[ST_SPAN], st[ST_SPAN_T0], st[ST_SPAN_H], st[ST_SPAN_T1] = 1.0, t_old, h, sol[S_T]


def short_step(st, sol, sv, K, D, rtol, atol, P):
    """The step to the solver's bound, if it is under SHORT times the step size carried, by one
    Dormand-Prince 5(4) step (6 evaluations with the first stage known, against DOP853's 12 and
    3 for its interpolant) with DOP853's error tolerance, and a cubic Hermite interpolant
    (D[4:] = 0; error ~ h^4, a few 1e-13 of a 5 % step here). Such steps are the last short
    approach to a kink predicted on the previous step's interpolant; their local error is the
    embedded 4th order estimate (scipy's RK45 norm), held to SHORT_ERROR of the tolerance, and
    a step that fails it is left to :func:`step` (returns False, the solver unchanged)."""
    t, h = sol[S_T], sol[S_TBOUND] - sol[S_T]
    if not (0.0 < h <= SHORT * st[ST_H]):
        return False
    y = sv[V_Y]
    K[0] = sv[V_F]
    for s in range(1, DP_STAGES):
        K[s] = rhs(t + DP_C[s] * h, y + combo(K, DP_A[s], s) * h, P)
    y_new = y + h * combo(K, DP_B, DP_STAGES)
    K[DP_STAGES] = rhs(t + h, y_new, P)
    st[ST_NFEV] += DP_STAGES
    scale = atol + np.maximum(np.abs(y), np.abs(y_new)) * rtol
    if rms(h * combo(K, DP_E, DP_STAGES + 1) / scale) >= SHORT_ERROR:
        return False
    delta_y = y_new - y
    D[0] = y
    D[1] = delta_y
    D[2] = h * K[0] - delta_y
    D[3] = 2 * delta_y - h * (K[DP_STAGES] + K[0])
    D[4:] = 0.0
    st[ST_SPAN], st[ST_SPAN_T0], st[ST_SPAN_H], st[ST_SPAN_T1] = 1.0, t, h, sol[S_TBOUND]
    sol[S_HPREV], sol[S_TOLD], sol[S_T], sol[S_DONE] = h, t, sol[S_TBOUND], 1.0
    sv[V_YOLD] = y
    sv[V_Y] = y_new
    sv[V_F] = K[DP_STAGES]
    return True


def brentq_gap(i, a, b, D, t_old, h, P, work):
    """The root in [a, b] of cable i's gap on the interpolant D (scipy's brentq, Brent 1973,
    xtol 1e-14, rtol 1e-15, 100 iterations)."""
    xtol, rtol = 1e-14, 1e-15
    xpre, xcur = a, b
    xblk = fblk = spre = scur = 0.0
    fpre = gap_on(i, xpre, D, t_old, h, P, work)
    fcur = gap_on(i, xcur, D, t_old, h, P, work)
    if fpre == 0.0:
        return xpre
    if fcur == 0.0:
        return xcur
    for _ in range(100):
        if fpre != 0.0 and fcur != 0.0 and (fpre < 0.0) != (fcur < 0.0):
            xblk, fblk = xpre, fpre
            spre = scur = xcur - xpre
        if abs(fblk) < abs(fcur):
            xpre, xcur, xblk = xcur, xblk, xcur
            fpre, fcur, fblk = fcur, fblk, fcur
        delta = (xtol + rtol * abs(xcur)) / 2
        sbis = (xblk - xcur) / 2
        if fcur == 0.0 or abs(sbis) < delta:
            return xcur
        if abs(spre) > delta and abs(fcur) < abs(fpre):
            if xpre == xblk:
                stry = -fcur * (xcur - xpre) / (fcur - fpre)               # interpolate
            else:
                dpre = (fpre - fcur) / (xpre - xcur)                      # extrapolate
                dblk = (fblk - fcur) / (xblk - xcur)
                stry = -fcur * (fblk * dblk - fpre * dpre) / (dblk * dpre * (fblk - fpre))
            if 2 * abs(stry) < min(abs(spre), 3 * abs(sbis) - delta):
                spre, scur = scur, stry
            else:
                spre = scur = sbis
        else:
            spre = scur = sbis
        xpre, fpre = xcur, fcur
        xcur += scur if abs(scur) > delta else (delta if sbis > 0 else -delta)
        fcur = gap_on(i, xcur, D, t_old, h, P, work)
    return xcur


def gap_on(i, t, D, t_old, h, P, work):
    times = np.full(1, t)
    dense_fill(work, 0, 1, times, t_old, h, D)
    return gaps(t, work[0], P)[i]


# ---------------------------------------------------------------- the propagator's loop
def new_solver(st, sol, sv, G, t, y, t_bound, rtol, atol, P, tension_only):
    """A fresh solver from (t, y) with the step size kept (Propagator semantics)."""
    first = min(st[ST_H], t_bound - t) if st[ST_H] > 0.0 else 0.0
    init_solver(st, sol, sv, t, y, t_bound, first, rtol, atol, P)
    st[ST_ALIVE] = 1.0
    if tension_only and st[ST_GVALID] == 0.0:
        G[0] = gaps(t, sv[V_Y], P)
        st[ST_GVALID], st[ST_GPREV] = 1.0, 0.0


def first_root(xs, gs, lo, hi, g_lo):
    """The first time in (lo, hi] at which a cable's gap reaches 0, over the cables not at
    their kink at lo (g_lo != 0); hi if none is found.

    Each gap is the quadratic through the last three points (xs[j], gs[j]) (gs[j] over cables);
    points not at three distinct times (steps below the spacing of floating-point times, late in
    a long run) define none, and predict nothing.
    """
    npts = len(xs)
    best = hi
    x0, x1, x2 = xs[npts - 3], xs[npts - 2], xs[npts - 1]
    if not (x0 != x1 and x1 != x2 and x0 != x2):
        return best
    for i in range(gs.shape[1]):
        if g_lo[i] == 0.0:
            continue
        g0, g1, g2 = gs[npts - 3, i], gs[npts - 2, i], gs[npts - 1, i]
        d01 = (g1 - g0) / (x1 - x0)
        d12 = (g2 - g1) / (x2 - x1)
        a = (d12 - d01) / (x2 - x0)
        c = g0 + d01 * (lo - x0) + a * (lo - x0) * (lo - x1)      # p(lo + s) = c + b s + a s²
        b = d01 + a * ((lo - x0) + (lo - x1))
        disc = b * b - 4 * a * c
        if disc < 0.0:
            continue
        if a == 0.0:
            r1 = r2 = -c / b if b != 0.0 else -1.0
        else:
            q = -0.5 * (b + math.copysign(math.sqrt(disc), b))
            r1, r2 = q / a, (c / q if q != 0.0 else -1.0)
        r = min(r1, r2) if min(r1, r2) > 0.0 else max(r1, r2)
        if r <= 0.0:
            continue
        t = lo + r
        if lo < t < best:
            best = t
    return best


def predict_kink(st, sol, D, G, work, P, t0, t1):
    """Bound the solver (now at t1) at the predicted kink, if within 1.5 steps; else leave it
    unbounded. Not more than 6 bounded steps in a row.

    Within EXTRAPOLATE (t1 - t0) of t1 the kink is the first root of the gaps on the
    interpolant D continued past t1 (order 7, so that the last short step to a kink lands on
    it); farther out it is that of the quadratic through the gaps on D at a third and two
    thirds of (t0, t1) and G[0] at t1 (the interpolant continued farther predicts no better on
    this case and costs accuracy: more steps cross the kink and are re-integrated)."""
    horizon = t1 + 1.5 * st[ST_H]
    t_c = np.inf
    # no cable within three times its last rate's reach of its kink: nothing to predict
    reach = 3.0 * np.abs(G[0] - G[1]) * (horizon - t1) / max(t1 - t0, 1e-300)
    if st[ST_NBOUNDS] < 6 and t1 > t0 and np.any(np.abs(G[0]) <= reach):
        near = min(horizon, t1 + EXTRAPOLATE * (t1 - t0))
        t_c = extrapolated_root(D, G[0], work, P, st[ST_SPAN_T0], st[ST_SPAN_H], t1, near)
        if t_c >= near and near < horizon:
            xs = np.array([t0 + (t1 - t0) / 3, t0 + 2 * (t1 - t0) / 3, t1])
            gs = np.empty((3, G.shape[1]))
            dense_fill(work, 0, 2, xs, st[ST_SPAN_T0], st[ST_SPAN_H], D)
            gs[0], gs[1], gs[2] = gaps(xs[0], work[0], P), gaps(xs[1], work[1], P), G[0]
            t_c = first_root(xs, gs, near, horizon, G[0])
        if t_c >= horizon:
            t_c = np.inf
    if sol[S_DONE] != 0.0 or np.isfinite(sol[S_TBOUND]):
        sol[S_HABS] = st[ST_H]            # a step clipped at a bound says little of h
    sol[S_TBOUND] = t_c
    st[ST_NBOUNDS] = st[ST_NBOUNDS] + 1 if np.isfinite(t_c) else 0.0


def extrapolated_root(D, g1, work, P, t_old, h, t1, t2):
    """The first time in (t1, t2) at which a cable not at its kink at t1 (g1 != 0) has its gap
    on the interpolant D of the step (t_old, t_old + h) reach 0, located by brentq in the first
    of EXTRAPOLATION_SAMPLES equal parts of (t1, t2) where one changes sign; t2 if none does."""
    g_a = g1
    a = t1
    for j in range(1, EXTRAPOLATION_SAMPLES + 1):
        b = t1 + (t2 - t1) * j / EXTRAPOLATION_SAMPLES
        times = np.full(1, b)
        dense_fill(work, 0, 1, times, t_old, h, D)
        g_b = gaps(b, work[0], P)
        best = t2
        for i in range(len(g1)):
            if g1[i] != 0.0 and g_a[i] * g_b[i] <= 0.0 and g_a[i] != 0.0:
                best = min(best, brentq_gap(i, a, b, D, t_old, h, P, work))
        if best < t2:
            return best
        a, g_a = b, g_b
    return t2


def at_kink(st, sol, sv, G, t_k, y_k, f_k, g, kink_tol, rtol, atol, P):
    """Restart at a kink (t_k, y_k), f_k = rhs(t_k, y_k) (the step that ended there has it), with
    the step size kept; the cables at l0 count as sign 0 from now on."""
    g[np.abs(g) <= kink_tol] = 0.0
    st[ST_EVENTS] += 1
    G[0] = g
    st[ST_GVALID] = 1.0
    start_solver(st, sol, sv, t_k, y_k, f_k, np.inf, st[ST_H] if st[ST_H] > 0.0 else 0.0, rtol, atol, P)
    st[ST_ALIVE] = 1.0
    st[ST_GPREV] = st[ST_NBOUNDS] = 0.0


def cross(st, sol, sv, K, D, G, sub, subv, K2, work, t_old, y_old, crossed, kink_tol, rtol, atol, P):
    """A cable went slack or taut inside the last step: locate the first kink on the
    interpolant, integrate from the step's start to exactly there and restart there.
    D holds the step's interpolant. Returns a status code."""
    t_new = sol[S_T]
    t_k = np.inf
    for i in np.nonzero(crossed)[0]:
        t_k = min(t_k, brentq_gap(i, t_old, t_new, D, t_old, st[ST_SPAN_H], P, work))
    y_k, f_k = y_old, K[0].copy()      # K[0] = rhs(t_old, y_old), the step's first stage
    if t_k > t_old:
        start_solver(st, sub, subv, t_old, y_old, f_k, t_k, t_k - t_old, rtol, atol, P)
        while sub[S_DONE] == 0.0:
            if not step(st, sub, subv, K2, rtol, atol, P, G[0], G[1], False):
                st[ST_FAIL_T] = sub[S_T]
                return FAIL_STEP
            if not np.all(np.isfinite(subv[V_Y])):
                st[ST_FAIL_T] = sub[S_T]
                return FAIL_NONFINITE
        y_k, f_k = subv[V_Y].copy(), subv[V_F].copy()
    g_old = G[0].copy()
    at_kink(st, sol, sv, G, t_k, y_k, f_k, gaps(t_k, y_k, P), kink_tol, rtol, atol, P)
    st[ST_SPAN_T1] = t_k              # (t_old, t_k] is smooth: sampled on the interpolant
    if t_k > t_old:                   # the other cables' next kinks, from (t_old, t_k]
        G[1] = g_old
        predict_kink(st, sol, D, G, work, P, t_old, t_k)
    return OK


def advance_step(st, sol, sv, K, D, G, sub, subv, K2, work, kink_tol, rtol, atol, P, tension_only):
    """One accepted step of the propagator, leaving its interpolant in D; returns a status."""
    if sol[S_DONE] != 0.0 and np.any(np.abs(G[0]) <= kink_tol) and np.any(G[0] != 0.0):
        at_kink(st, sol, sv, G, sol[S_T], sv[V_Y].copy(), sv[V_F].copy(), G[0].copy(), kink_tol, rtol, atol, P)
        predict_kink(st, sol, D, G, work, P, st[ST_SPAN_T0], sol[S_T])
    t_old, y_old = sol[S_T], sv[V_Y].copy()
    short = tension_only and short_step(st, sol, sv, K, D, rtol, atol, P)
    ok = short or step(st, sol, sv, K, rtol, atol, P, G[0], G[1], tension_only)
    if not ok or not np.all(np.isfinite(sv[V_Y])):
        st[ST_FAIL_T] = t_old
        return FAIL_STEP if not ok else FAIL_NONFINITE
    if sol[S_DONE] == 0.0:                     # a step clipped at a bound says little of h
        st[ST_H] = sol[S_HABS]
    if not short:
        dense(st, sol, sv, K, P, D)
    if not tension_only:
        return OK
    g_new = gaps(sol[S_T], sv[V_Y], P)
    # a cable past its kink by no more than kink_tol has landed on it (as one short of it)
    crossed = (np.sign(g_new) * np.sign(G[0]) < 0.0) & (np.abs(g_new) > kink_tol)
    if np.any(crossed):
        return cross(st, sol, sv, K, D, G, sub, subv, K2, work, t_old, y_old, crossed, kink_tol, rtol, atol, P)
    G[1] = G[0]
    G[0] = g_new
    st[ST_TPREV], st[ST_GPREV] = t_old, 1.0
    predict_kink(st, sol, D, G, work, P, t_old, sol[S_T])
    return OK


def sample(t_eval, i, out, y0, st, sol, sv, K, D, G, sub, subv, K2, work, kink_tol, rtol, atol, P, tension_only):
    """Fill out[i:] with the states at t_eval[i:] (> the current point st[ST_T], y0), stepping
    as far as needed. Returns (index reached, status)."""
    n = len(t_eval)
    if st[ST_ALIVE] == 0.0:
        new_solver(st, sol, sv, G, st[ST_T], y0, np.inf, rtol, atol, P, tension_only)
    while i < n:
        if st[ST_SPAN] != 0.0 and st[ST_SPAN_T0] < t_eval[i] <= st[ST_SPAN_T1]:
            j = i
            while j < n and t_eval[j] <= st[ST_SPAN_T1]:
                j += 1
            dense_fill(out, i, j, t_eval, st[ST_SPAN_T0], st[ST_SPAN_H], D)
            i = j
        else:
            status = advance_step(st, sol, sv, K, D, G, sub, subv, K2, work, kink_tol, rtol, atol, P, tension_only)
            if status != OK:
                return i, status
    return i, OK


INLINE = ("quat_fill", "relative_rotation", "cable_sums", "cable_torques", "spin_point")
"""The functions the compiled path inlines where they are called."""
