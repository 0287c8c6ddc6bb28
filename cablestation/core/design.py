"""The steady-spin part of the compiled core: a design's parameters, their checks, the kernel's
flat parameters, the equilibrium (eqs 26-67) and the initial state about it.

The same contract as :mod:`cablestation.core.kernel`: plain functions on flat float64 arrays,
numpy and math only, failures reported by status codes, runnable as plain Python and compiled
by numba with the same results. The library's statements of the same ideas, which the tests
hold these to, are :func:`cablestation.case.validate`, :func:`cablestation.core.kernel.params`,
:func:`cablestation.equilibrium.solve`, :func:`cablestation.coords.state_from_q` and
:func:`cablestation.propagator.tolerance_scale`.

Design vector ``d`` (what the FMU's parameters set), offsets below: spin rate Ω [rad/s], body 1's
mass [kg] and inertia [kg m²] (3x3 row-major), body 2's likewise, tension_only (0 or 1), then
per cable a (3) [m], b (3) [m], AE [N], l0 [m] and axial damping c [N s/m].

Problems found by :func:`validate` are rows (code, offset in d, v0, v1, v2); ``MESSAGES[code]``
words them as :func:`cablestation.case.validate` does. The equilibrium's status codes (EQ_*)
have their words in ``EQ_MESSAGES``, filled from ``info[0:3]``.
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
    P_DAMPED,
    P_I1,
    P_I1INV,
    P_I2,
    P_I2INV,
    P_M,
    P_NC,
    P_OM,
    P_TO,
)

# ---------------------------------------------------------------- design layout
D_OMEGA, D_M1, D_I1, D_M2, D_I2, D_TENSION_ONLY, D_CAB = 0, 1, 2, 11, 12, 21, 22
DCAB = 9                                   # numbers per cable
DC_A, DC_B, DC_AE, DC_L0, DC_C = 0, 3, 6, 7, 8


def design_size(n_cables):
    """Length of the design vector of ``n_cables`` cables."""
    return D_CAB + DCAB * n_cables


def design_from_case(case):
    """The design vector of a :class:`cablestation.case.Case` (plain Python, not core)."""
    n = case.N
    d = np.zeros(design_size(n))
    d[D_OMEGA] = case.Omega
    d[D_M1], d[D_I1:D_I1 + 9] = case.body1.mass, np.asarray(case.body1.inertia, float).ravel()
    d[D_M2], d[D_I2:D_I2 + 9] = case.body2.mass, np.asarray(case.body2.inertia, float).ravel()
    d[D_TENSION_ONLY] = float(case.tension_only)
    cab = d[D_CAB:].reshape(n, DCAB)
    cab[:, DC_A:DC_A + 3], cab[:, DC_B:DC_B + 3] = case.a, case.b
    cab[:, DC_AE], cab[:, DC_L0], cab[:, DC_C] = case.AE, case.l0, case.damping
    return d


def field_names(n_cables):
    """The name of each entry of the design vector, as the FMU names its parameters (plain Python)."""
    names = ["spin_rate"]
    for body in ("body1", "body2"):
        names.append(f"{body}.mass")
        names += [f"{body}.inertia[{i + 1},{j + 1}]" for i in range(3) for j in range(3)]
    names.append("tension_only")
    for k in range(n_cables):
        c = f"cable[{k + 1}]"
        names += [f"{c}.a[{i + 1}]" for i in range(3)] + [f"{c}.b[{i + 1}]" for i in range(3)]
        names += [f"{c}.AE", f"{c}.l0", f"{c}.damping"]
    return tuple(names)


# ---------------------------------------------------------------- checks (case.validate)
(V_FINITE, V_POSITIVE, V_SYMMETRIC, V_DEFINITE, V_TRIANGLE, V_SPIN_ZERO, V_NO_CABLE, V_NEGATIVE, V_FLAG,
 V_SEPARATION, V_ZERO_LENGTH) = range(11)
PROBLEM_SIZE = 5                           # a problem row: code, offset, v0, v1, v2
SCOPE_ENTRY, SCOPE_ARRAY, SCOPE_CABLE, SCOPE_CABLES = range(4)

MESSAGES = (
    "{field}: must be finite, got {v0}",
    "{field}: must be > 0, got {v0}",
    "{field}: must be symmetric, got entry [{v1},{v2}] minus its transpose = {v0}",
    "{field}: must be positive definite; principal moments [{v0}, {v1}, {v2}]",
    "{field}: principal moments [{v0}, {v1}, {v2}] violate the triangle inequality J1 + J2 >= J3 "
    "(no rigid body has them)",
    "{field}: must be non-zero (the model is about a spinning equilibrium)",
    "{field}: at least one cable is needed",
    "{field}: must be >= 0, got {v0}",
    "{field}: must be 0 or 1, got {v0}",
    "{field}: the unstretched separation along body x is {v0} m; cables must run generally from body 1 "
    "along +x to body 2 (R = (x, 0, 0), x > 0)",
    "{field}: zero length at the unstretched configuration",
)
"""Words of each problem code, indexed by code; {field} is named as MESSAGE_SCOPE says."""
MESSAGE_SCOPE = (SCOPE_ENTRY, SCOPE_ENTRY, SCOPE_ARRAY, SCOPE_ARRAY, SCOPE_ARRAY, SCOPE_ENTRY, SCOPE_CABLES,
                 SCOPE_ENTRY, SCOPE_ENTRY, SCOPE_CABLES, SCOPE_CABLE)
"""What {field} names, by code: the entry at the row's offset ("cable[2].AE"), its array (the name
without its last index: "body1.inertia"), its cable ("cable[2]"), or the cables ("cable")."""


def problem_text(row, names):
    """The message of a problem row, with ``names`` = :func:`field_names` (plain Python)."""
    code, offset = int(row[0]), int(row[1])
    scope = MESSAGE_SCOPE[code]
    if scope == SCOPE_CABLES:
        field = "cable"
    else:
        field = names[offset]
        if scope == SCOPE_ARRAY:
            field = field[:field.rindex("[")]
        elif scope == SCOPE_CABLE:
            field = field[:field.index("]") + 1]
    return MESSAGES[code].format(field=field, v0=_number(row[2]), v1=_number(row[3]), v2=_number(row[4]))


def _number(v):
    """A value as printf's %.15g writes it."""
    return f"{float(v):.15g}"


def add_problem(problems, count, code, offset, v0, v1, v2):
    """Row ``count`` of ``problems`` (if there is room); returns count + 1."""
    if count < problems.shape[0]:
        problems[count, 0], problems[count, 1] = code, offset
        problems[count, 2], problems[count, 3], problems[count, 4] = v0, v1, v2
    return count + 1


def check_finite(d, start, stride, n, width, problems, count):
    """A row for each non-finite entry of the group d[start + stride k + j], k < n, j < width;
    returns (count, all finite)."""
    ok = True
    for k in range(n):
        for j in range(width):
            o = start + stride * k + j
            if not math.isfinite(d[o]):
                count = add_problem(problems, count, V_FINITE, o, d[o], 0.0, 0.0)
                ok = False
    return count, ok


def check_body(d, om, oi, problems, count, J):
    """The checks of :func:`cablestation.case.validate_body`: mass finite and > 0; inertia finite,
    symmetric (to 1e-12), positive definite and obeying the triangle inequality."""
    count, ok = check_finite(d, om, 1, 1, 1, problems, count)
    if ok and not d[om] > 0:
        count = add_problem(problems, count, V_POSITIVE, om, d[om], 0.0, 0.0)
    count, ok = check_finite(d, oi, 1, 1, 9, problems, count)
    if not ok:
        return count
    big = 0.0
    for j in range(9):
        big = max(big, abs(d[oi + j]))
    for i in range(3):                     # np.allclose(I, I.T, rtol=1e-12, atol=1e-12 max|I|)
        for j in range(3):
            x, y = d[oi + 3 * i + j], d[oi + 3 * j + i]
            if not abs(x - y) <= 1e-12 * big + 1e-12 * abs(y):
                return add_problem(problems, count, V_SYMMETRIC, oi, x - y, min(i, j) + 1.0, max(i, j) + 1.0)
    M = np.empty((3, 3))
    for i in range(3):
        for j in range(3):
            M[i, j] = d[oi + 3 * max(i, j) + min(i, j)]    # the lower triangle, as eigvalsh reads it
    sym_eigvals3(M, J)
    if not J[0] > 0:
        count = add_problem(problems, count, V_DEFINITE, oi, J[0], J[1], J[2])
    elif J[0] + J[1] < J[2] * (1 - 1e-12):
        count = add_problem(problems, count, V_TRIANGLE, oi, J[0], J[1], J[2])
    return count


def validate(d, n, problems):
    """Every reason why design d of n cables is invalid, in the order of
    :func:`cablestation.case.validate`, plus "must be finite" for every entry and tension_only
    in {0, 1}. Rows of ``problems`` (shape (max_problems, 5)) get (code, offset, v0, v1, v2),
    as many as fit; returns the number of problems found."""
    count = 0
    J = np.empty(3)
    count = check_body(d, D_M1, D_I1, problems, count, J)
    count = check_body(d, D_M2, D_I2, problems, count, J)
    count, ok = check_finite(d, D_OMEGA, 1, 1, 1, problems, count)
    if ok and d[D_OMEGA] == 0.0:
        count = add_problem(problems, count, V_SPIN_ZERO, D_OMEGA, 0.0, 0.0, 0.0)
    if n == 0:
        return add_problem(problems, count, V_NO_CABLE, D_CAB, 0.0, 0.0, 0.0)
    count, ok_a = check_finite(d, D_CAB + DC_A, DCAB, n, 3, problems, count)
    count, ok_b = check_finite(d, D_CAB + DC_B, DCAB, n, 3, problems, count)
    for oc in (DC_AE, DC_L0):
        count, ok = check_finite(d, D_CAB + oc, DCAB, n, 1, problems, count)
        if ok:
            for i in range(n):
                o = D_CAB + DCAB * i + oc
                if not d[o] > 0:
                    count = add_problem(problems, count, V_POSITIVE, o, d[o], 0.0, 0.0)
    count, ok = check_finite(d, D_CAB + DC_C, DCAB, n, 1, problems, count)
    if ok:
        for i in range(n):
            o = D_CAB + DCAB * i + DC_C
            if d[o] < 0:
                count = add_problem(problems, count, V_NEGATIVE, o, d[o], 0.0, 0.0)
    if not (d[D_TENSION_ONLY] == 0.0 or d[D_TENSION_ONLY] == 1.0):
        count = add_problem(problems, count, V_FLAG, D_TENSION_ONLY, d[D_TENSION_ONLY], 0.0, 0.0)
    if ok_a and ok_b and count == 0:
        x0 = design_unstretched_x(d, n)
        if not x0 > 0:
            count = add_problem(problems, count, V_SEPARATION, D_CAB, x0, 0.0, 0.0)
        else:
            for i in range(n):
                o = D_CAB + DCAB * i
                lx = x0 + d[o + DC_B] - d[o + DC_A]
                ly = d[o + DC_B + 1] - d[o + DC_A + 1]
                lz = d[o + DC_B + 2] - d[o + DC_A + 2]
                if math.sqrt(lx * lx + ly * ly + lz * lz) <= 1e-9 * x0:
                    count = add_problem(problems, count, V_ZERO_LENGTH, o, 0.0, 0.0, 0.0)
    return count


def design_unstretched_x(d, n):
    """x0 of :func:`cablestation.case.unstretched_x` for the cables of design d."""
    acc = 0.0
    for i in range(n):
        o = D_CAB + DCAB * i
        acc += _unstretched_one(d[o + DC_B] - d[o + DC_A], d[o + DC_B + 1] - d[o + DC_A + 1],
                                d[o + DC_B + 2] - d[o + DC_A + 2], d[o + DC_L0])
    return acc / n


def _unstretched_one(dx, dy, dz, l0):
    """x at which one cable a -> b, d = b - a, is unstretched with the bodies untilted."""
    return math.sqrt(max(l0 * l0 - dy * dy - dz * dz, 0.0)) - dx


# ---------------------------------------------------------------- small linear algebra
def gauss_solve(M, X, n, m):
    """Solve M Y = X in place (Gaussian elimination with partial pivoting): M (n, n) is
    overwritten by its factors, X (n, m) by Y. Returns 0, or 1 if M is singular."""
    for k in range(n):
        piv, big = k, abs(M[k, k])
        for r in range(k + 1, n):
            if abs(M[r, k]) > big:
                piv, big = r, abs(M[r, k])
        if big == 0.0:
            return 1
        if piv != k:
            for c in range(n):
                M[k, c], M[piv, c] = M[piv, c], M[k, c]
            for c in range(m):
                X[k, c], X[piv, c] = X[piv, c], X[k, c]
        for r in range(k + 1, n):
            f = M[r, k] / M[k, k]
            if f != 0.0:
                for c in range(k + 1, n):
                    M[r, c] -= f * M[k, c]
                for c in range(m):
                    X[r, c] -= f * X[k, c]
    for k in range(n - 1, -1, -1):
        for c in range(m):
            s = X[k, c]
            for j in range(k + 1, n):
                s -= M[k, j] * X[j, c]
            X[k, c] = s / M[k, k]
    return 0


def inv3(P, src, dst):
    """P[dst:dst + 9] = the inverse of the 3x3 matrix P[src:src + 9] (row-major); returns 0, or 1
    if it is singular."""
    M, X = np.empty((3, 3)), np.zeros((3, 3))
    for i in range(3):
        X[i, i] = 1.0
        for j in range(3):
            M[i, j] = P[src + 3 * i + j]
    status = gauss_solve(M, X, 3, 3)
    for i in range(3):
        for j in range(3):
            P[dst + 3 * i + j] = X[i, j]
    return status


def sym_eigvals3(M, w):
    """w = the eigenvalues of the symmetric 3x3 matrix M, ascending (cyclic Jacobi; M is
    overwritten)."""
    for _ in range(50):
        off = M[0, 1] * M[0, 1] + M[0, 2] * M[0, 2] + M[1, 2] * M[1, 2]
        diag = M[0, 0] * M[0, 0] + M[1, 1] * M[1, 1] + M[2, 2] * M[2, 2]
        if off <= 1e-36 * diag or off == 0.0:
            break
        for p in range(2):
            for q in range(p + 1, 3):
                if M[p, q] == 0.0:
                    continue
                theta = (M[q, q] - M[p, p]) / (2.0 * M[p, q])
                t = math.copysign(1.0, theta) / (abs(theta) + math.sqrt(theta * theta + 1.0))
                c = 1.0 / math.sqrt(t * t + 1.0)
                s = t * c
                for k in range(3):         # M <- Jᵀ M J, J the rotation in the (p, q) plane
                    mkp, mkq = M[k, p], M[k, q]
                    M[k, p], M[k, q] = c * mkp - s * mkq, s * mkp + c * mkq
                for k in range(3):
                    mpk, mqk = M[p, k], M[q, k]
                    M[p, k], M[q, k] = c * mpk - s * mqk, s * mpk + c * mqk
    w[0], w[1], w[2] = M[0, 0], M[1, 1], M[2, 2]
    for i in range(2):                     # sort three numbers
        for j in range(2 - i):
            if w[j] > w[j + 1]:
                w[j], w[j + 1] = w[j + 1], w[j]


def lstsq(M, g, rows, cols, x):
    """x = the least-squares solution of M x = g (Householder QR; M (rows, cols), rows >= cols,
    full column rank); M and g are overwritten. Returns 0, or 1 if a column is dependent."""
    for k in range(cols):
        s = 0.0
        for r in range(k, rows):
            s += M[r, k] * M[r, k]
        norm = math.sqrt(s)
        if norm == 0.0:
            return 1
        alpha = -norm if M[k, k] >= 0.0 else norm
        M[k, k] -= alpha                   # v = column k below the diagonal - alpha e_k
        vv = s - 2.0 * alpha * (M[k, k] + alpha) + alpha * alpha
        for c in range(k + 1, cols):
            dot = 0.0
            for r in range(k, rows):
                dot += M[r, k] * M[r, c]
            f = 2.0 * dot / vv
            for r in range(k, rows):
                M[r, c] -= f * M[r, k]
        dot = 0.0
        for r in range(k, rows):
            dot += M[r, k] * g[r]
        f = 2.0 * dot / vv
        for r in range(k, rows):
            g[r] -= f * M[r, k]
        M[k, k] = alpha                    # R's diagonal
    big = 0.0
    for k in range(cols):
        big = max(big, abs(M[k, k]))
    for k in range(cols - 1, -1, -1):
        if abs(M[k, k]) <= EPS * rows * big:
            return 1
        s = g[k]
        for j in range(k + 1, cols):
            s -= M[k, j] * x[j]
        x[k] = s / M[k, k]
    return 0


# ---------------------------------------------------------------- the kernel's parameters
def to_params(d, n, P):
    """Fill the kernel's flat parameters P (size kernel.P_CAB + kernel.CAB n) from design d, as
    :func:`cablestation.core.kernel.params` fills them for the case with no external torques,
    winches at rest from t_ref = 0 and every cable alive: reduced mass m = m1 m2 / (m1 + m2)
    (eq 8), I and I⁻¹ of each body. Fields not named here are 0. Returns 0, or 1 if an inertia
    is singular."""
    for j in range(P.shape[0]):
        P[j] = 0.0
    m1, m2 = d[D_M1], d[D_M2]
    P[P_OM], P[P_M], P[P_TO], P[P_NC] = d[D_OMEGA], m1 * m2 / (m1 + m2), d[D_TENSION_ONLY], n
    damped = 0.0
    for j in range(9):
        P[P_I1 + j], P[P_I2 + j] = d[D_I1 + j], d[D_I2 + j]
    for i in range(n):
        o, od = P_CAB + CAB * i, D_CAB + DCAB * i
        for j in range(3):
            P[o + j], P[o + 3 + j] = d[od + DC_A + j], d[od + DC_B + j]
        P[o + C_AE], P[o + C_L0], P[o + C_C], P[o + C_ALIVE] = d[od + DC_AE], d[od + DC_L0], d[od + DC_C], 1.0
        if d[od + DC_C] > 0:
            damped = 1.0
    P[P_DAMPED] = damped
    return inv3(P, P_I1, P_I1INV) + inv3(P, P_I2, P_I2INV)


# ---------------------------------------------------------------- rotations (rotations.py)
def euler123(phi1, phi2, phi3, A):
    """A = A3(φ3) A2(φ2) A1(φ1), the (1,2,3) sequence (eq 9), into A (3, 3)."""
    c1, c2, c3 = math.cos(phi1), math.cos(phi2), math.cos(phi3)
    s1, s2, s3 = math.sin(phi1), math.sin(phi2), math.sin(phi3)
    A[0, 0], A[0, 1], A[0, 2] = c2 * c3, c1 * s3 + s1 * s2 * c3, s1 * s3 - c1 * s2 * c3
    A[1, 0], A[1, 1], A[1, 2] = -c2 * s3, c1 * c3 - s1 * s2 * s3, s1 * c3 + c1 * s2 * s3
    A[2, 0], A[2, 1], A[2, 2] = s2, -s1 * c2, c1 * c2


def euler123_partials(phi1, phi2, phi3, D):
    """D[i, j, k] = ∂A_ij/∂φ_k for the (1,2,3) sequence (eq 42), into D (3, 3, 3)."""
    c1, c2, c3 = math.cos(phi1), math.cos(phi2), math.cos(phi3)
    s1, s2, s3 = math.sin(phi1), math.sin(phi2), math.sin(phi3)
    D[0, 0, 0], D[0, 1, 0], D[0, 2, 0] = 0.0, -s1 * s3 + c1 * s2 * c3, c1 * s3 + s1 * s2 * c3
    D[1, 0, 0], D[1, 1, 0], D[1, 2, 0] = 0.0, -s1 * c3 - c1 * s2 * s3, c1 * c3 - s1 * s2 * s3
    D[2, 0, 0], D[2, 1, 0], D[2, 2, 0] = 0.0, -c1 * c2, -s1 * c2
    D[0, 0, 1], D[0, 1, 1], D[0, 2, 1] = -s2 * c3, s1 * c2 * c3, -c1 * c2 * c3
    D[1, 0, 1], D[1, 1, 1], D[1, 2, 1] = s2 * s3, -s1 * c2 * s3, c1 * c2 * s3
    D[2, 0, 1], D[2, 1, 1], D[2, 2, 1] = c2, s1 * s2, -c1 * s2
    D[0, 0, 2], D[0, 1, 2], D[0, 2, 2] = -c2 * s3, c1 * c3 - s1 * s2 * s3, s1 * c3 + c1 * s2 * s3
    D[1, 0, 2], D[1, 1, 2], D[1, 2, 2] = -c2 * c3, -c1 * s3 - s1 * s2 * c3, -s1 * s3 + c1 * s2 * c3
    D[2, 0, 2], D[2, 1, 2], D[2, 2, 2] = 0.0, 0.0, 0.0


def expm_skew(v0, v1, v2, E):
    """E = exp(ṽ) (Rodrigues' formula), as rotations.expm_skew."""
    angle = math.sqrt(v0 * v0 + v1 * v1 + v2 * v2)
    V = np.zeros((3, 3))
    V[0, 1], V[0, 2], V[1, 2] = -v2, v1, -v0
    V[1, 0], V[2, 0], V[2, 1] = v2, -v1, v0
    if angle < 1e-8:
        f, g = 1.0, 0.5
    else:
        f, g = math.sin(angle) / angle, (1.0 - math.cos(angle)) / angle ** 2
    for i in range(3):
        for j in range(3):
            vv = V[i, 0] * V[0, j] + V[i, 1] * V[1, j] + V[i, 2] * V[2, j]
            E[i, j] = (1.0 if i == j else 0.0) + f * V[i, j] + g * vv


def quat_of(A, y, o):
    """y[o:o+4] = the unit quaternion (w ≥ 0) of transformation A, as rotations.A_to_quat."""
    C00, C11, C22 = A[0, 0], A[1, 1], A[2, 2]
    C21, C12, C02, C20, C10, C01 = A[1, 2], A[2, 1], A[2, 0], A[0, 2], A[0, 1], A[1, 0]     # C = Aᵀ
    tr = C00 + C11 + C22
    cands = (1.0 + tr, 1.0 + 2 * C00 - tr, 1.0 + 2 * C11 - tr, 1.0 + 2 * C22 - tr)
    k = 0
    for j in range(1, 4):
        if cands[j] > cands[k]:
            k = j
    r = 0.5 * math.sqrt(cands[k])
    if k == 0:
        q0, q1, q2, q3 = r, (C21 - C12) / (4 * r), (C02 - C20) / (4 * r), (C10 - C01) / (4 * r)
    elif k == 1:
        q0, q1, q2, q3 = (C21 - C12) / (4 * r), r, (C01 + C10) / (4 * r), (C02 + C20) / (4 * r)
    elif k == 2:
        q0, q1, q2, q3 = (C02 - C20) / (4 * r), (C01 + C10) / (4 * r), r, (C12 + C21) / (4 * r)
    else:
        q0, q1, q2, q3 = (C10 - C01) / (4 * r), (C02 + C20) / (4 * r), (C12 + C21) / (4 * r), r
    sign = 1.0 if q0 >= 0 else -1.0
    y[o], y[o + 1], y[o + 2], y[o + 3] = sign * q0, sign * q1, sign * q2, sign * q3


# ---------------------------------------------------------------- initial state (coords.py)
Y_Q1, Y_W1, Y_R, Y_RDOT, Y_Q2, Y_W2, Y_SIZE = 0, 4, 7, 10, 13, 17, 20
"""Offsets of the nonlinear state's blocks (nonlinear.SLICES): quaternion and ω of body 1, R, Ṙ,
quaternion and ω of body 2."""


def initial_state(P, p, dq0, dqdot0, y):
    """y (20,) = the nonlinear state at deviation dq0 (9,) and rates dqdot0 (9,) from the
    equilibrium p = (φ, R, θ) (eq 28), as :func:`cablestation.coords.state_from_q`:
    A = exp(-φ̃') A_e, B = exp(-θ̃') B_e (eq 71), ω = Ω A ẑ + φ̇', R = R_e + r."""
    Om = P[P_OM]
    Ae, E, A = np.empty((3, 3)), np.empty((3, 3)), np.empty((3, 3))
    for op, oq, ow in ((0, Y_Q1, Y_W1), (6, Y_Q2, Y_W2)):
        euler123(p[op], p[op + 1], p[op + 2], Ae)
        expm_skew(-dq0[op], -dq0[op + 1], -dq0[op + 2], E)
        for i in range(3):
            for j in range(3):
                A[i, j] = E[i, 0] * Ae[0, j] + E[i, 1] * Ae[1, j] + E[i, 2] * Ae[2, j]
        quat_of(A, y, oq)
        for i in range(3):
            y[ow + i] = Om * A[i, 2] + dqdot0[op + i]
    for i in range(3):
        y[Y_R + i] = p[3 + i] + dq0[3 + i]
        y[Y_RDOT + i] = dqdot0[3 + i]


AMPLITUDE_FLOOR = 1e-3
"""Smallest excursion tolerance_scale assumes, relative to 1 rad and to |R_e| (propagator's)."""


def tolerance_scale(P, p, y0, scale):
    """scale (20,) = the size of each state component's excursion about the equilibrium p, for
    atol = rtol scale, as :func:`cablestation.propagator.tolerance_scale` (see there): rotation
    and translation amplitudes from y0's deviation, rates by Ω and by the axial frequency
    ω_a = sqrt(Σ k_i cos² / m) of the taut cables (eqs 8, 13), each floored at AMPLITUDE_FLOOR.
    A cable counts as taut unless tension-only and shorter than l0 at p (the solver's slack set)."""
    ye = np.empty(Y_SIZE)
    zero = np.zeros(9)
    initial_state(P, p, zero, zero, ye)
    A, B = np.empty((3, 3)), np.empty((3, 3))
    euler123(p[0], p[1], p[2], A)
    euler123(p[6], p[7], p[8], B)
    Rn = math.sqrt(p[3] * p[3] + p[4] * p[4] + p[5] * p[5])
    Om = max(abs(P[P_OM]), 1e-12)
    n = int(P[P_NC])
    ks = 0.0
    for i in range(n):
        lx, ly, lz, L = _cable(P, i, A, B, p[3], p[4], p[5])
        if P[P_TO] != 0.0 and L < P[P_CAB + CAB * i + C_L0]:
            continue
        along = (lx * (p[3] / Rn) + ly * (p[4] / Rn) + lz * (p[5] / Rn)) / L
        ks += P[P_CAB + CAB * i + C_AE] / P[P_CAB + CAB * i + C_L0] * along ** 2
    w_a = math.sqrt(max(ks, 1e-300) / P[P_M])
    rot = max(_quat_angle(y0, ye, Y_Q1), _quat_angle(y0, ye, Y_Q2), _dist(y0, ye, Y_W1) / Om,
              _dist(y0, ye, Y_W2) / Om, AMPLITUDE_FLOOR)
    trans = max(_dist(y0, ye, Y_R), _dist(y0, ye, Y_RDOT) / w_a, AMPLITUDE_FLOOR * Rn)
    for j in range(4):
        scale[Y_Q1 + j] = scale[Y_Q2 + j] = rot / 2          # a quaternion moves by half the angle
    for j in range(3):
        scale[Y_W1 + j] = scale[Y_W2 + j] = rot * Om
        scale[Y_R + j] = trans
        scale[Y_RDOT + j] = trans * w_a


def _dist(y, z, o):
    return math.sqrt((y[o] - z[o]) ** 2 + (y[o + 1] - z[o + 1]) ** 2 + (y[o + 2] - z[o + 2]) ** 2)


def _quat_angle(y, z, o):
    """2 min(|q - q_e|, |q + q_e|): the rotation angle between two quaternions to first order."""
    minus, plus = 0.0, 0.0
    for j in range(4):
        minus += (y[o + j] - z[o + j]) ** 2
        plus += (y[o + j] + z[o + j]) ** 2
    return 2.0 * min(math.sqrt(minus), math.sqrt(plus))


def _cable(P, i, A, B, Rx, Ry, Rz):
    """l_i = R + Bᵀ b_i - Aᵀ a_i (eq 15) and its length."""
    o = P_CAB + CAB * i
    ax, ay, az, bx, by, bz = P[o], P[o + 1], P[o + 2], P[o + 3], P[o + 4], P[o + 5]
    lx = Rx + (B[0, 0] * bx + B[1, 0] * by + B[2, 0] * bz) - (A[0, 0] * ax + A[1, 0] * ay + A[2, 0] * az)
    ly = Ry + (B[0, 1] * bx + B[1, 1] * by + B[2, 1] * bz) - (A[0, 1] * ax + A[1, 1] * ay + A[2, 1] * az)
    lz = Rz + (B[0, 2] * bx + B[1, 2] * by + B[2, 2] * bz) - (A[0, 2] * ax + A[1, 2] * ay + A[2, 2] * az)
    return lx, ly, lz, math.sqrt(lx * lx + ly * ly + lz * lz)



# ---------------------------------------------------------------- equilibrium (equilibrium.py)
Y_INDEX = 4
"""Index of y in p, held at 0: a rigid turn of the whole system about z changes (φ3, y, θ3)
together with no physical effect."""
FLOOR_FACTOR = 16.0
"""Rounding errors of the cable forces allowed for, in units of eps k_i (|R| + |a_i| + |b_i| + L_i)."""
MAX_ANGLE_STEP = 0.3
"""Largest change of any Euler angle in one Newton step [rad]."""
DESIGN_ANGLE = 0.5
"""A solution from the design orientation with every angle below this [rad] and no compressed
cable is the design branch."""
CRAWL_FIRST, CRAWL_SPAN, CRAWL_FACTOR = 12, 6, 0.5
"""Newton is given up as crawling when, after 12 iterations, the last 6 have not halved the residual."""
CONTINUATION_STRAIN = 0.03
"""m Ω² / Σk at which the homotopy runs for slower designs, before continuing along Ω."""
EPS = 2.220446049250313e-16


PYTHON_ONLY = ("design_from_case", "field_names", "problem_text", "_number")
"""The module's plain-Python helpers (strings, Case objects): not part of the compiled core."""
