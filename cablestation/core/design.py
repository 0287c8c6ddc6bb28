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
per cable a (3) [m], b (3) [m], AE [N], l0 [m], axial damping c [N s/m], its mass [kg] and its
segment count M (a whole number; structural: the FMU's build fixes it). The bodies and
attachments are the declared ones (``Case.declared``, before the cables' end halves are lumped
into the bodies; :func:`to_params` lumps them as :func:`cablestation.case.lump` does).

Heavy cables (docs/cables.md): :func:`heavy_equilibrium` finds the interior nodes' steady spin
after :func:`equilibrium` has found the lumped bodies' massless one, as
:func:`cablestation.equilibrium._solve_heavy` does; :func:`initial_state` and
:func:`tolerance_scale` take the nodes' positions X (3 n_nodes,).

Problems found by :func:`validate` are rows (code, offset in d, v0, v1, v2); ``MESSAGES[code]``
words them as :func:`cablestation.case.validate` does. The equilibrium's status codes (EQ_*)
have their words in ``EQ_MESSAGES``, filled from ``info[0:3]``.

:func:`validate` takes any design; the other functions take the parameters of a design that
passed it (a mass, l0 or spin rate of 0 would divide by zero, which numba's default error model
turns into an exception path). ``max_iter`` is an integer; everything else is float64.
"""

import math

import numpy as np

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
    cable_torques,
)

# ---------------------------------------------------------------- design layout
D_OMEGA, D_M1, D_I1, D_M2, D_I2, D_TENSION_ONLY, D_CAB = 0, 1, 2, 11, 12, 21, 22
DCAB = 11                                  # numbers per cable
DC_A, DC_B, DC_AE, DC_L0, DC_C, DC_MASS, DC_SEG = 0, 3, 6, 7, 8, 9, 10
MAX_SEGMENTS = 1000
"""The most segments a cable may have (cablestation.case.MAX_SEGMENTS)."""


def design_size(n_cables):
    """Length of the design vector of ``n_cables`` cables."""
    return D_CAB + DCAB * n_cables


def design_from_case(case):
    """The design vector of a :class:`cablestation.case.Case` (plain Python, not core): the
    declared bodies and attachments (``case.declared`` where the case lumped its cables' ends),
    each cable's mass and its segments (1 for a massless cable)."""
    n = case.N
    declared = case.declared if case.declared is not None else case
    d = np.zeros(design_size(n))
    d[D_OMEGA] = case.Omega
    d[D_M1], d[D_I1:D_I1 + 9] = declared.body1.mass, np.asarray(declared.body1.inertia, float).ravel()
    d[D_M2], d[D_I2:D_I2 + 9] = declared.body2.mass, np.asarray(declared.body2.inertia, float).ravel()
    d[D_TENSION_ONLY] = float(case.tension_only)
    cab = d[D_CAB:].reshape(n, DCAB)
    cab[:, DC_A:DC_A + 3], cab[:, DC_B:DC_B + 3] = declared.a, declared.b
    cab[:, DC_AE], cab[:, DC_L0], cab[:, DC_C] = case.AE, case.l0, case.damping
    cab[:, DC_MASS] = case.cable_mass
    cab[:, DC_SEG] = np.where(case.cable_mass > 0, case.segments, 1)
    return d


def node_count(d, n):
    """The interior nodes of design d's cables, Σ (M_i - 1) (the FMU's state has 6 numbers each)."""
    count = 0
    for i in range(n):
        count += int(d[D_CAB + DCAB * i + DC_SEG]) - 1
    return count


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
        names += [f"{c}.AE", f"{c}.l0", f"{c}.damping", f"{c}.mass", f"{c}.segments"]
    return tuple(names)


# ---------------------------------------------------------------- checks (case.validate)
(V_FINITE, V_POSITIVE, V_SYMMETRIC, V_DEFINITE, V_TRIANGLE, V_SPIN_ZERO, V_NO_CABLE, V_NEGATIVE, V_FLAG,
 V_SEPARATION, V_ZERO_LENGTH, V_SEGMENTS, V_NODE_MASS) = range(13)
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
    "{field}: must be a whole number from 1 to {v1}, got {v0}",
    "{field}: must be > 0: the FMU was built with {v0} segments for this cable, whose nodes need mass (build it "
    "from a case with mass 0 for a massless cable)",
)
"""Words of each problem code, indexed by code; {field} is named as MESSAGE_SCOPE says."""
MESSAGE_SCOPE = (SCOPE_ENTRY, SCOPE_ENTRY, SCOPE_ARRAY, SCOPE_ARRAY, SCOPE_ARRAY, SCOPE_ENTRY, SCOPE_CABLES,
                 SCOPE_ENTRY, SCOPE_ENTRY, SCOPE_CABLES, SCOPE_CABLE, SCOPE_ENTRY, SCOPE_ENTRY)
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
    :func:`cablestation.case.validate` (cable mass >= 0, segments a whole number from 1 to
    MAX_SEGMENTS among them), plus "must be finite" for every entry, tension_only in {0, 1}, and
    a cable of more than one segment without mass (its nodes would have none: the FMU's build
    fixed the segments for a heavy cable). Rows of ``problems`` (shape (max_problems, 5)) get
    (code, offset, v0, v1, v2), as many as fit; returns the number of problems found."""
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
    for oc in (DC_C, DC_MASS):
        count, ok = check_finite(d, D_CAB + oc, DCAB, n, 1, problems, count)
        if ok:
            for i in range(n):
                o = D_CAB + DCAB * i + oc
                if d[o] < 0:
                    count = add_problem(problems, count, V_NEGATIVE, o, d[o], 0.0, 0.0)
    count, ok_seg = check_finite(d, D_CAB + DC_SEG, DCAB, n, 1, problems, count)
    if ok_seg:
        for i in range(n):
            o = D_CAB + DCAB * i + DC_SEG
            if not (d[o] >= 1 and d[o] == math.floor(d[o]) and d[o] <= MAX_SEGMENTS):
                count = add_problem(problems, count, V_SEGMENTS, o, d[o], float(MAX_SEGMENTS), 0.0)
            elif d[o] > 1 and d[o - DC_SEG + DC_MASS] == 0.0:
                count = add_problem(problems, count, V_NODE_MASS, o - DC_SEG + DC_MASS, d[o], 0.0, 0.0)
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
    """Solve M Y = X in place (Gaussian elimination with partial pivoting): M[:n, :n] is
    overwritten by its factors, X[:n, :m] by Y. Returns 0, or 1 if M is singular (a pivot 0 or
    not finite)."""
    for k in range(n):
        piv, big = k, abs(M[k, k])
        for r in range(k + 1, n):
            if abs(M[r, k]) > big:
                piv, big = r, abs(M[r, k])
        if not (big > 0.0 and big < math.inf):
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
                if abs(theta) > 1e150:     # theta² would overflow; t ~ 1 / (2 theta)
                    t = 0.5 / theta
                else:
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
    """Fill the kernel's flat parameters P (size kernel.params_size(n)) from design d, as
    :func:`cablestation.core.kernel.params` fills them for the case with no external torques,
    winches at rest from t_ref = 0 and every cable alive: the bodies with the cables' end halves
    lumped in (:func:`lump`), reduced mass m = m1 m2 / (m1 + m2) (eq 8) of the lumped bodies, I
    and I⁻¹ of each, the attachments about the lumped centres, and the chain block (segments
    M_i, node mass μ_i = m_i / M_i where M_i > 1, the first node of each cable). Fields not named
    here are 0. Returns 0, or 1 if an inertia is singular."""
    for j in range(P.shape[0]):
        P[j] = 0.0
    c1, c2 = np.zeros(3), np.zeros(3)
    m1, m2 = lump(d, n, P, c1, c2)
    P[P_OM], P[P_M], P[P_TO], P[P_NC] = d[D_OMEGA], m1 * m2 / (m1 + m2), d[D_TENSION_ONLY], n
    damped = 0.0
    for i in range(n):
        o, od = P_CAB + CAB * i, D_CAB + DCAB * i
        for j in range(3):
            P[o + j], P[o + 3 + j] = d[od + DC_A + j] - c1[j], d[od + DC_B + j] - c2[j]
        P[o + C_AE], P[o + C_L0], P[o + C_C], P[o + C_ALIVE] = d[od + DC_AE], d[od + DC_L0], d[od + DC_C], 1.0
        if d[od + DC_C] > 0:
            damped = 1.0
    P[P_DAMPED] = damped
    oc = P_CAB + CAB * n                    # the chain block (kernel.params' chain = (m1, m2, M, μ))
    P[oc + CH_M1], P[oc + CH_M2] = m1, m2
    first = 0
    for i in range(n):
        od, oi = D_CAB + DCAB * i, oc + CH_CAB + CHC * i
        M = d[od + DC_SEG]
        P[oi + CH_SEG], P[oi + CH_FIRST] = M, first
        P[oi + CH_MU] = d[od + DC_MASS] / M if M > 1 else 0.0
        first += int(M) - 1
    P[oc + CH_NODES] = first
    return inv3(P, P_I1, P_I1INV) + inv3(P, P_I2, P_I2INV)


def lump(d, n, P, c1, c2):
    """The bodies with the cables' end halves, μ_i / 2 = m_i / (2 M_i) each, added as point
    masses at the attachments (as :func:`cablestation.case.lump`): returns (m1, m2), puts the
    inertias about the new centres (parallel-axis theorem) into P's I1, I2 and the new centres,
    in body axes relative to the declared ones, into c1, c2 (3,). Without cable mass the
    declared bodies, unchanged."""
    total = 0.0
    for i in range(n):
        total += d[D_CAB + DCAB * i + DC_MASS]
    ends = (D_M1, D_I1, DC_A, P_I1, c1), (D_M2, D_I2, DC_B, P_I2, c2)
    masses = np.empty(2)
    for k in range(2):
        om, oi, oa, oI, c = ends[k]
        mass = d[om]
        for j in range(9):
            P[oI + j] = d[oi + j]
        if total == 0.0:
            masses[k] = mass
            continue
        end_sum = 0.0
        for i in range(n):
            od = D_CAB + DCAB * i
            if d[od + DC_MASS] > 0:
                end_sum += d[od + DC_MASS] / (2.0 * d[od + DC_SEG])
        m = mass + end_sum
        for j in range(3):
            s = 0.0
            for i in range(n):
                od = D_CAB + DCAB * i
                if d[od + DC_MASS] > 0:
                    s += d[od + DC_MASS] / (2.0 * d[od + DC_SEG]) * d[od + oa + j]
            c[j] = s / m
        _point_inertia(P, oI, mass, -c[0], -c[1], -c[2])
        for i in range(n):
            od = D_CAB + DCAB * i
            if d[od + DC_MASS] > 0:
                _point_inertia(P, oI, d[od + DC_MASS] / (2.0 * d[od + DC_SEG]), d[od + oa] - c[0],
                               d[od + oa + 1] - c[1], d[od + oa + 2] - c[2])
        masses[k] = m
    return masses[0], masses[1]


def _point_inertia(P, oI, m, x, y, z):
    """P[oI:oI + 9] += the inertia of a point mass m at (x, y, z), m (|r|² E - r rᵀ), about the origin."""
    r = (x, y, z)
    rr = x * x + y * y + z * z
    for i in range(3):
        for j in range(3):
            P[oI + 3 * i + j] += m * ((rr if i == j else 0.0) - r[i] * r[j])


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


def initial_state(P, p, dq0, dqdot0, y, X=None):
    """y (20 + 6n,) = the nonlinear state at deviation dq0 (9,) and rates dqdot0 (9,) from the
    equilibrium p = (φ, R, θ) (eq 28), as :func:`cablestation.coords.state_from_q`:
    A = exp(-φ̃') A_e, B = exp(-θ̃') B_e (eq 71), ω = Ω A ẑ + φ̇', R = R_e + r; with heavy cables
    the nodes at X (3n,) (:func:`heavy_equilibrium`), at rest in the spin frame (nonlinear.node_slices:
    positions y[20:20 + 3n], velocities y[20 + 3n:]). Without X, or with n = 0, y is (20,)."""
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
    if X is not None:
        m = X.shape[0]
        for j in range(m):
            y[Y_SIZE + j] = X[j] + 0.0
            y[Y_SIZE + m + j] = 0.0


AMPLITUDE_FLOOR = 1e-3
"""Smallest excursion tolerance_scale assumes, relative to 1 rad and to |R_e| (propagator's)."""


def tolerance_scale(P, p, y0, scale, X=None):
    """scale (20 + 6n,) = the size of each state component's excursion about the equilibrium p, for
    atol = rtol scale, as :func:`cablestation.propagator.tolerance_scale` (see there): rotation
    and translation amplitudes from y0's deviation, rates by Ω and by the axial frequency
    ω_a = sqrt(Σ k_i cos² / m) of the taut cables (eqs 8, 13), each floored at AMPLITUDE_FLOOR.
    A cable counts as taut unless tension-only and shorter than l0 at p (the solver's slack set;
    with heavy cables every cable is taut, :func:`heavy_equilibrium`). With the nodes at X (3n,):
    each node's the largest of the translation, the rotation on the longest lever arm and the
    nodes' own deviations, its rate by ω_a."""
    ye = np.empty(Y_SIZE)
    zero = np.zeros(9)
    initial_state(P, p, zero, zero, ye)
    A, B = np.empty((3, 3)), np.empty((3, 3))
    euler123(p[0], p[1], p[2], A)
    euler123(p[6], p[7], p[8], B)
    Rn = math.sqrt(p[3] * p[3] + p[4] * p[4] + p[5] * p[5])
    Om = max(abs(P[P_OM]), 1e-12)
    n = int(P[P_NC])
    heavy = X is not None and X.shape[0] > 0
    ks = 0.0
    for i in range(n):
        lx, ly, lz, L = _cable(P, i, A, B, p[3], p[4], p[5])
        if P[P_TO] != 0.0 and L < P[P_CAB + CAB * i + C_L0] and not heavy:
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
    if heavy:
        m = X.shape[0]
        arm = 0.0
        for i in range(n):
            o = P_CAB + CAB * i
            arm = max(arm, math.sqrt(P[o] ** 2 + P[o + 1] ** 2 + P[o + 2] ** 2),
                      math.sqrt(P[o + 3] ** 2 + P[o + 4] ** 2 + P[o + 5] ** 2))
        dx = dv = 0.0
        for j in range(0, m, 3):
            x0, x1, x2 = y0[Y_SIZE + j] - X[j], y0[Y_SIZE + j + 1] - X[j + 1], y0[Y_SIZE + j + 2] - X[j + 2]
            v0, v1, v2 = y0[Y_SIZE + m + j], y0[Y_SIZE + m + j + 1], y0[Y_SIZE + m + j + 2]
            dx = max(dx, math.sqrt(x0 * x0 + x1 * x1 + x2 * x2))
            dv = max(dv, math.sqrt(v0 * v0 + v1 * v1 + v2 * v2))
        node = max(trans, rot * arm, dx, dv / w_a)
        for j in range(m):
            scale[Y_SIZE + j] = node
            scale[Y_SIZE + m + j] = node * w_a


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


EQ_OK, EQ_OK_NOT_DESIGN_BRANCH, EQ_NO_EQUILIBRIUM, EQ_NOT_CONVERGED, EQ_BAD_TOL, EQ_BAD_MAX_ITER = range(6)
"""Status codes of :func:`equilibrium` (and EQ_HEAVY_SLACK = 6 of :func:`heavy_equilibrium`)."""
EQ_MESSAGES = (
    "equilibrium found",
    "continuation from the symmetric relative failed, so this equilibrium (reached by Newton from the design "
    "orientation) may not be the design branch",
    "no equilibrium: spin_rate {v1} rad/s is at or beyond the centrifugal limit {v0} rad/s = sqrt(sum k_i / m): "
    "the centripetal force m Omega^2 |R| grows faster with the stretch than the cable tensions can",
    "equilibrium not found: globalised Newton from the design orientation and continuation from the symmetric "
    "relative of the design (and along the spin rate) stalled (best scaled residual {v0} at the design's spin "
    "rate, continuation stopped at spin rate {v1} rad/s, tol {v2}); try a larger max_iter, a looser tol",
    "tol: must be a number in (0, 1e-3], got {v0}",
    "max_iter: must be an integer >= 1, got {v0}",
    "cable {v0} is slack at the massless equilibrium; a slack heavy cable's hanging shape is not modelled "
    "(docs/cables.md)",
)
"""Words of each status, indexed by status, filled from info[0:3] ({v0}.. {v2})."""
EQ_I_ITERATIONS, EQ_I_STRETCH, EQ_I_STEPS, EQ_I_RESIDUAL, EQ_I_FLAGS, INFO_SIZE = 3, 4, 5, 6, 7, 8
"""info beyond the message's values: Newton iterations over all stages, steps of the axial
pre-stretch, accepted continuation steps, the scaled residual max_j |f_j| / ref_j, and flags."""
EQ_FLAG_NOT_DESIGN, EQ_FLAG_OTHER_FIRST, EQ_FLAG_COMPRESSED, EQ_FLAG_TURNED = 1, 2, 4, 8
"""Flags (the notes of equilibrium.solve): continuation failed and the answer may not be the
design branch; Newton from the design orientation reached another equilibrium first; two-sided
cables in compression; a body turned by more than 90 degrees."""
LG_ENTRIES, LG_NEWTON, LG_BEST, LG_BEST_OWN, LOG_SIZE = 0, 1, 2, 3, 4
"""The solver's log: iterates seen, Newton iterations, best scaled residual, best at the design's
own spin rate (Newton's iterates on the design itself, not the pre-stretch's f_x alone)."""


def eq_text(status, info):
    """The words of an equilibrium status (plain Python)."""
    return EQ_MESSAGES[status].format(v0=_number(info[0]), v1=_number(info[1]), v2=_number(info[2]))


def log_add(lg, norm, own, newton):
    """Record an iterate's scaled residual (NaN never counts as best)."""
    lg[LG_ENTRIES] += 1.0
    if newton:
        lg[LG_NEWTON] += 1.0
    if norm < lg[LG_BEST]:
        lg[LG_BEST] = norm
    if own and norm < lg[LG_BEST_OWN]:
        lg[LG_BEST_OWN] = norm


def stiffness_sum(P):
    """Σ k_i, k_i = AE_i / l0_i (eq 13)."""
    s = 0.0
    for i in range(int(P[P_NC])):
        o = P_CAB + CAB * i
        s += P[o + C_AE] / P[o + C_L0]
    return s


def cable_geometry(P, p, A, B, l, L):
    """A, B at p's angles (eq 9), cable vectors l (n, 3) and lengths L (n,) (eq 15)."""
    euler123(p[0], p[1], p[2], A)
    euler123(p[6], p[7], p[8], B)
    for i in range(int(P[P_NC])):
        l[i, 0], l[i, 1], l[i, 2], L[i] = _cable(P, i, A, B, p[3], p[4], p[5])


def spring_tensions(P, L, active, t):
    """t_i = k_i (L_i - l0_i) (eq 13, two-sided), 0 for a cable not active."""
    for i in range(int(P[P_NC])):
        o = P_CAB + CAB * i
        AE = P[o + C_AE] if active[i] != 0.0 else 0.0
        t[i] = AE / P[o + C_L0] * (L[i] - P[o + C_L0])


def dynamic_torque(Om, P, oI, A, f, o):
    """f[o:o+3] = T_d = Ω_b × I Ω_b, Ω_b = A (0, 0, Ω) (eqs 18, 33, 37)."""
    w0, w1, w2 = Om * A[0, 2], Om * A[1, 2], Om * A[2, 2]
    h0 = P[oI] * w0 + P[oI + 1] * w1 + P[oI + 2] * w2
    h1 = P[oI + 3] * w0 + P[oI + 4] * w1 + P[oI + 5] * w2
    h2 = P[oI + 6] * w0 + P[oI + 7] * w1 + P[oI + 8] * w2
    f[o], f[o + 1], f[o + 2] = w1 * h2 - w2 * h1, w2 * h0 - w0 * h2, w0 * h1 - w1 * h0


def balances(P, p, t, A, B, l, L, f):
    """f[0:9] = the balances of eq 26 with cable tensions t (n,): T_d1 - T1, F - m Ω² (x, y, 0),
    T_d2 - T2, the forces F_i = t_i l_i / L_i (eq 13) and torques of eqs 11-12."""
    Om = P[P_OM]
    Fx = Fy = Fz = T1x = T1y = T1z = T2x = T2y = T2z = 0.0
    for i in range(int(P[P_NC])):
        o = P_CAB + CAB * i
        ax, ay, az, bx, by, bz = P[o], P[o + 1], P[o + 2], P[o + 3], P[o + 4], P[o + 5]
        s = t[i] / L[i]
        fx, fy, fz = l[i, 0] * s, l[i, 1] * s, l[i, 2] * s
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
    dynamic_torque(Om, P, P_I1, A, f, 0)
    dynamic_torque(Om, P, P_I2, B, f, 6)
    mW2 = P[P_M] * Om ** 2
    f[0], f[1], f[2] = f[0] - T1x, f[1] - T1y, f[2] - T1z
    f[3], f[4], f[5] = Fx - mW2 * p[3], Fy - mW2 * p[4], Fz
    f[6], f[7], f[8] = f[6] - T2x, f[7] - T2y, f[8] - T2z


def residual(P, p, active, f, A, B, l, L, t):
    """f(p) of eq 26 into f (9,), the cables two-sided springs (eq 13), those not active left
    out; A, B, l, L and the tensions t (n,) at p are left in the arrays given."""
    cable_geometry(P, p, A, B, l, L)
    spring_tensions(P, L, active, t)
    balances(P, p, t, A, B, l, L, f)


def tolerances(P, p, L, t, ref, floor):
    """Reference size ref (9,) and rounding floor (9,) of each balance at p (L, t: the lengths
    and tensions there), as equilibrium.tolerances: forces ref = m Ω² |R| + Σ |t_i|, floor =
    FLOOR_FACTOR eps Σ k_i (|R| + |a_i| + |b_i| + L_i); torques of body 1 ref = Ω² |I1| + Σ |t_i|
    |a_i| with the floor's lever arms |a_i|; body 2 likewise with b. Converged: |f_j| <= tol ref_j + floor_j."""
    Rn = math.sqrt(p[3] * p[3] + p[4] * p[4] + p[5] * p[5])
    W2 = P[P_OM] ** 2
    s_a = s_b = s_t = r_a = r_b = r_t = 0.0
    for i in range(int(P[P_NC])):
        o = P_CAB + CAB * i
        na = math.sqrt(P[o] * P[o] + P[o + 1] * P[o + 1] + P[o + 2] * P[o + 2])
        nb = math.sqrt(P[o + 3] * P[o + 3] + P[o + 4] * P[o + 4] + P[o + 5] * P[o + 5])
        rounding = FLOOR_FACTOR * EPS * (P[o + C_AE] / P[o + C_L0]) * (Rn + na + nb + L[i])
        at = abs(t[i])
        s_a += at * na
        s_b += at * nb
        s_t += at
        r_a += rounding * na
        r_b += rounding * nb
        r_t += rounding
    size1 = size2 = 0.0
    for j in range(9):
        size1 += P[P_I1 + j] * P[P_I1 + j]
        size2 += P[P_I2 + j] * P[P_I2 + j]
    for j in range(3):
        ref[j], ref[3 + j] = W2 * math.sqrt(size1) + s_a, P[P_M] * W2 * Rn + s_t
        ref[6 + j] = W2 * math.sqrt(size2) + s_b
        floor[j], floor[3 + j], floor[6 + j] = r_a, r_t, r_b


def torque_partial(Om, P, oI, A, D, J, o):
    """J[o:o+3, o:o+3] += ∂T_d/∂φ_m = Ω² ε_ijk I_kl (P_j3m A_l3 + A_j3 P_l3m) (eqs 41, 43): column m
    is Ω² (∂w × I w + w × I ∂w) with w = A ẑ, ∂w = ∂(A ẑ)/∂φ_m."""
    w0, w1, w2 = A[0, 2], A[1, 2], A[2, 2]
    h0 = P[oI] * w0 + P[oI + 1] * w1 + P[oI + 2] * w2
    h1 = P[oI + 3] * w0 + P[oI + 4] * w1 + P[oI + 5] * w2
    h2 = P[oI + 6] * w0 + P[oI + 7] * w1 + P[oI + 8] * w2
    W2 = Om ** 2
    for m in range(3):
        d0, d1, d2 = D[0, 2, m], D[1, 2, m], D[2, 2, m]
        e0 = P[oI] * d0 + P[oI + 1] * d1 + P[oI + 2] * d2
        e1 = P[oI + 3] * d0 + P[oI + 4] * d1 + P[oI + 5] * d2
        e2 = P[oI + 6] * d0 + P[oI + 7] * d1 + P[oI + 8] * d2
        J[o, o + m] += W2 * ((d1 * h2 - d2 * h1) + (w1 * e2 - w2 * e1))
        J[o + 1, o + m] += W2 * ((d2 * h0 - d0 * h2) + (w2 * e0 - w0 * e2))
        J[o + 2, o + m] += W2 * ((d0 * h1 - d1 * h0) + (w0 * e1 - w1 * e0))


def _product(X, M, out):
    """out = X M (3x3)."""
    for r in range(3):
        for c in range(3):
            out[r, c] = X[r, 0] * M[0, c] + X[r, 1] * M[1, c] + X[r, 2] * M[2, c]


def _cross_rows(v0, v1, v2, M, J, r, c, sign):
    """J[r:r+3, c:c+3] += sign ṽ M (columnwise v × M[:, j])."""
    for j in range(3):
        J[r, c + j] += sign * (v1 * M[2, j] - v2 * M[1, j])
        J[r + 1, c + j] += sign * (v2 * M[0, j] - v0 * M[2, j])
        J[r + 2, c + j] += sign * (v0 * M[1, j] - v1 * M[0, j])


def mixed(P, p, tt, idx, na, g, J, jac, A, B, Dp, Dq, l, L, tall, W):
    """The mixed form of :func:`newton`: g (9 + na,) = (f(p, t), L_i - l0_i - t_i / k_i) for the
    na active cables idx[:na] with tensions tt (na,), and if ``jac`` its Jacobian J (9 + na,
    9 + na) in (p, t): ∇ = ∇c + ∇d of eqs 30-67 at fixed tension (∂F_i/∂l_i = t_i (δ - u uᵀ) / L_i,
    then eqs 56-59 and 62-67), the unit tensions' forces and torques (eqs 11-13), the lengths'
    partials (eqs 15, 48, 56) and -1/k_i. W (8, 3, 3) is room for 3x3 blocks."""
    n = int(P[P_NC])
    cable_geometry(P, p, A, B, l, L)
    for i in range(n):
        tall[i] = 0.0
    for jj in range(na):
        tall[idx[jj]] = tt[jj]
    balances(P, p, tall, A, B, l, L, g)
    for jj in range(na):
        o = P_CAB + CAB * idx[jj]
        g[9 + jj] = L[idx[jj]] - P[o + C_L0] - tt[jj] / (P[o + C_AE] / P[o + C_L0])
    if not jac:
        return
    euler123_partials(p[0], p[1], p[2], Dp)
    euler123_partials(p[6], p[7], p[8], Dq)
    size = 9 + na
    for r in range(size):
        for c in range(size):
            J[r, c] = 0.0
    Dl, dlp, dlt, dFp, dFt, Ga, Gb = W[0], W[1], W[2], W[3], W[4], W[5], W[6]
    for jj in range(na):
        i = idx[jj]
        o = P_CAB + CAB * i
        ax, ay, az, bx, by, bz = P[o], P[o + 1], P[o + 2], P[o + 3], P[o + 4], P[o + 5]
        s = tall[i] / L[i]
        u0, u1, u2 = l[i, 0] / L[i], l[i, 1] / L[i], l[i, 2] / L[i]
        F0, F1, F2 = s * l[i, 0], s * l[i, 1], s * l[i, 2]
        u = (u0, u1, u2)
        for r in range(3):
            for c in range(3):
                Dl[r, c] = s * ((1.0 if r == c else 0.0) - u[r] * u[c])
                dlp[r, c] = -(Dp[0, r, c] * ax + Dp[1, r, c] * ay + Dp[2, r, c] * az)     # eq 56
                dlt[r, c] = Dq[0, r, c] * bx + Dq[1, r, c] * by + Dq[2, r, c] * bz       # from eq 48
        for r in range(3):
            for c in range(3):
                dFp[r, c] = Dl[r, 0] * dlp[0, c] + Dl[r, 1] * dlp[1, c] + Dl[r, 2] * dlp[2, c]    # eq 58
                dFt[r, c] = Dl[r, 0] * dlt[0, c] + Dl[r, 1] * dlt[1, c] + Dl[r, 2] * dlt[2, c]    # eq 59
                Ga[r, c] = Dp[r, 0, c] * F0 + Dp[r, 1, c] * F1 + Dp[r, 2, c] * F2                 # P_klm F_l
                Gb[r, c] = Dq[r, 0, c] * F0 + Dq[r, 1, c] * F1 + Dq[r, 2, c] * F2
        for r in range(3):
            for c in range(3):
                J[3 + r, c] += dFp[r, c]
                J[3 + r, 3 + c] += Dl[r, c]
                J[3 + r, 6 + c] += dFt[r, c]
        # -∂T1 = -ã A ∂F (eqs 62, 64, 66) - ã P F (eq 66); -∂T2 = b̃ B ∂F (eqs 63, 65, 67) + b̃ Q F (eq 67)
        XM = W[7]
        for blk in range(3):
            M = dFp if blk == 0 else Dl if blk == 1 else dFt
            _product(A, M, XM)
            _cross_rows(ax, ay, az, XM, J, 0, 3 * blk, -1.0)
            _product(B, M, XM)
            _cross_rows(bx, by, bz, XM, J, 6, 3 * blk, 1.0)
        _cross_rows(ax, ay, az, Ga, J, 0, 0, -1.0)
        _cross_rows(bx, by, bz, Gb, J, 6, 6, 1.0)
        # a unit tension's force u and torques a × A u (eq 11), -b × B u (eq 12)
        c = 9 + jj
        g0, g1, g2 = A[0, 0] * u0 + A[0, 1] * u1 + A[0, 2] * u2, A[1, 0] * u0 + A[1, 1] * u1 + A[1, 2] * u2, \
            A[2, 0] * u0 + A[2, 1] * u1 + A[2, 2] * u2
        h0, h1, h2 = B[0, 0] * u0 + B[0, 1] * u1 + B[0, 2] * u2, B[1, 0] * u0 + B[1, 1] * u1 + B[1, 2] * u2, \
            B[2, 0] * u0 + B[2, 1] * u1 + B[2, 2] * u2
        J[0, c], J[1, c], J[2, c] = -(ay * g2 - az * g1), -(az * g0 - ax * g2), -(ax * g1 - ay * g0)
        J[3, c], J[4, c], J[5, c] = u0, u1, u2
        J[6, c], J[7, c], J[8, c] = by * h2 - bz * h1, bz * h0 - bx * h2, bx * h1 - by * h0
        for m in range(3):                 # ∂L/∂p = uᵀ ∂l/∂p
            J[c, m] = u0 * dlp[0, m] + u1 * dlp[1, m] + u2 * dlp[2, m]
            J[c, 6 + m] = u0 * dlt[0, m] + u1 * dlt[1, m] + u2 * dlt[2, m]
        J[c, 3], J[c, 4], J[c, 5] = u0, u1, u2
        J[c, c] = -1.0 / (P[o + C_AE] / P[o + C_L0])
    torque_partial(P[P_OM], P, P_I1, A, Dp, J, 0)
    torque_partial(P[P_OM], P, P_I2, B, Dq, J, 6)
    mW2 = P[P_M] * P[P_OM] ** 2
    J[3, 3] -= mW2
    J[4, 4] -= mW2


def scaled_step(g, J, row, col, size, gs, Js, x, step):
    """The Newton step of the row- and column-scaled system (the residual g, its Jacobian J, the
    first ``size`` rows and columns): gs = row g, Js = row J col without the column of y
    (Y_INDEX, held at 0), least squares Js x = gs, step = -col x (0 for y). Returns the merit
    |gs|², or -1.0 if the least squares is singular. :func:`newton` and :func:`heavy_newton`
    share it."""
    merit = 0.0
    for r in range(size):
        gs[r] = g[r] * row[r]
        merit += gs[r] * gs[r]
        cc = 0
        for c in range(size):
            if c != Y_INDEX:
                Js[r, cc] = J[r, c] * row[r] * col[c]
                cc += 1
    if lstsq(Js, gs, size, size - 1, x) != 0:
        return -1.0
    cc = 0
    for c in range(size):
        if c == Y_INDEX:
            step[c] = 0.0
        else:
            step[c] = -x[cc] * col[c]
            cc += 1
    return merit


def newton(P, p, active, tol, max_iter, lg, own):
    """Globalised Newton from p (changed in place) with the cables ``active`` (n,) (1.0/0.0);
    True when f(p) passes the test of :func:`tolerances`.

    As equilibrium._newton: Newton on the mixed form, tensions t of the active cables unknowns
    beside p with the balances f(p, t) = 0 and the cable laws L_i - l0_i - t_i / k_i = 0; rows
    scaled by the tolerance (forces and torques by tol ref + floor, lengths by tol L), columns
    by |R| and the force scale; y held at 0 (the least-squares step of the 9 + na balances in
    8 + na unknowns); each step bounded (MAX_ANGLE_STEP, a quarter of |R|) and cut back until
    the scaled residual falls (Armijo). Given up after max_iter iterations, at a step with no
    descent, or when crawling (after CRAWL_FIRST iterations the last CRAWL_SPAN have not cut the
    residual by CRAWL_FACTOR)."""
    n = int(P[P_NC])
    p[Y_INDEX] = 0.0
    idx = np.empty(n, np.int64)
    na = 0
    for i in range(n):
        if active[i] != 0.0:
            idx[na] = i
            na += 1
    size = 9 + na
    A, B, l, L, t = np.empty((3, 3)), np.empty((3, 3)), np.empty((n, 3)), np.empty(n), np.empty(n)
    Dp, Dq, W = np.empty((3, 3, 3)), np.empty((3, 3, 3)), np.empty((8, 3, 3))
    f, ref, floor = np.empty(9), np.empty(9), np.empty(9)
    tall, tt, ttt = np.empty(n), np.empty(na), np.empty(na)
    g, gt, row, col, step = np.empty(size), np.empty(size), np.empty(size), np.empty(size), np.empty(size)
    J, Js, gs, x = np.empty((size, size)), np.empty((size, size - 1)), np.empty(size), np.empty(size - 1)
    pt = np.empty(9)
    hist = np.empty(CRAWL_SPAN + 1)        # the last residuals, a ring
    residual(P, p, active, f, A, B, l, L, t)
    for jj in range(na):
        tt[jj] = t[idx[jj]]
    for it in range(max_iter + 1):
        residual(P, p, active, f, A, B, l, L, t)
        tolerances(P, p, L, t, ref, floor)
        finite, norm = True, 0.0
        for j in range(9):
            if not math.isfinite(f[j]):
                finite = False
            else:
                norm = max(norm, abs(f[j]) / ref[j])
        if not finite:
            norm = math.nan
        log_add(lg, norm, own, it > 0)
        hist[it % (CRAWL_SPAN + 1)] = norm
        if not finite:
            return False
        done = True
        for j in range(9):
            if not abs(f[j]) <= tol * ref[j] + floor[j]:
                done = False
        if done:
            return True
        if it == max_iter or (it >= CRAWL_FIRST and norm > CRAWL_FACTOR * hist[(it - CRAWL_SPAN) % (CRAWL_SPAN + 1)]):
            return False
        Lc = max(math.sqrt(p[3] * p[3] + p[4] * p[4] + p[5] * p[5]), 1e-300)
        for j in range(9):
            row[j] = 1.0 / (tol * ref[j] + floor[j])
            col[j] = Lc if 3 <= j < 6 else 1.0
        for jj in range(na):
            Li = L[idx[jj]]
            row[9 + jj] = 1.0 / (tol * Li + FLOOR_FACTOR * EPS * (Lc + Li))
            col[9 + jj] = ref[3]
        mixed(P, p, tt, idx, na, g, J, True, A, B, Dp, Dq, l, L, tall, W)
        merit = scaled_step(g, J, row, col, size, gs, Js, x, step)
        if merit < 0.0:
            return False
        big = max(math.sqrt(step[3] ** 2 + step[4] ** 2 + step[5] ** 2) / (0.25 * Lc), 1.0)
        for j in (0, 1, 2, 6, 7, 8):
            big = max(big, abs(step[j]) / MAX_ANGLE_STEP)
        for c in range(size):
            step[c] /= big
        alpha, descent = 1.0, False
        for _ in range(30):                # Armijo backtracking on the scaled |g|²
            for j in range(9):
                pt[j] = p[j] + alpha * step[j]
            for jj in range(na):
                ttt[jj] = tt[jj] + alpha * step[9 + jj]
            mixed(P, pt, ttt, idx, na, gt, J, False, A, B, Dp, Dq, l, L, tall, W)
            mt = 0.0
            for r in range(size):
                mt += (gt[r] * row[r]) ** 2
            if math.isfinite(mt) and mt <= (1 - 1e-4 * alpha) * merit:
                descent = True
                break
            alpha *= 0.5
        if not descent:
            return False                   # no descent: Newton has stalled here
        for j in range(9):
            p[j] = pt[j]
        for jj in range(na):
            tt[jj] = ttt[jj]
    return False


def taut_set(P, p, active):
    """active_i = 1.0 where cable i is at least l0 long at p, else 0.0; returns how many are."""
    n = int(P[P_NC])
    A, B, l, L = np.empty((3, 3)), np.empty((3, 3)), np.empty((n, 3)), np.empty(n)
    cable_geometry(P, p, A, B, l, L)
    count = 0
    for i in range(n):
        active[i] = 1.0 if L[i] >= P[P_CAB + CAB * i + C_L0] else 0.0
        count += int(active[i])
    return count


def solve_active(P, p, active, tol, max_iter, lg, own):
    """Newton, then for tension-only cables the slack set made consistent (a cable is active
    exactly when L >= l0); p and active are changed in place; True on success."""
    n = int(P[P_NC])
    taut = np.empty(n)
    for _ in range(n + 2):
        if not newton(P, p, active, tol, max_iter, lg, own):
            return False
        if P[P_TO] == 0.0:
            return True
        count = taut_set(P, p, taut)
        same = True
        for i in range(n):
            if taut[i] != active[i]:
                same = False
        if same:
            return True
        if count == 0:
            return False
        for i in range(n):
            active[i] = taut[i]
    return False


def max_angle(p):
    return max(abs(p[0]), abs(p[1]), abs(p[2]), abs(p[6]), abs(p[7]), abs(p[8]))


def angle_change(p, q):
    return max(abs(p[0] - q[0]), abs(p[1] - q[1]), abs(p[2] - q[2]), abs(p[6] - q[6]), abs(p[7] - q[7]),
               abs(p[8] - q[8]))


def compressed(P, p, active):
    """How many active cables are compressed (two-sided tension < 0) at p."""
    n = int(P[P_NC])
    A, B, l, L, t = np.empty((3, 3)), np.empty((3, 3)), np.empty((n, 3)), np.empty(n), np.empty(n)
    cable_geometry(P, p, A, B, l, L)
    spring_tensions(P, L, active, t)
    count = 0
    for i in range(n):
        if active[i] != 0.0 and t[i] < 0:
            count += 1
    return count


def on_design_branch(P, p, active):
    """Near the design orientation with no compressed cable: Newton's answer stands."""
    return max_angle(p) <= DESIGN_ANGLE and compressed(P, p, active) == 0


def same_point(p, q):
    return angle_change(p, q) < 1e-6 and abs(p[3] - q[3]) < 1e-6 * abs(q[3]) + 1e-9


def copy_params(P, Q):
    for j in range(P.shape[0]):
        Q[j] = P[j]


def symmetric_relative(P, Ps, ps):
    """Ps = the design's symmetric relative (each inertia's diagonal, n parallel cables on body 1's
    pattern, centred, the mean AE and l0), ps its exact equilibrium: φ = θ = 0, R = (x, 0, 0) with
    n k (x + d - l0) = m Ω² x, d = b_x - a_x (as equilibrium.symmetric_relative)."""
    n = int(P[P_NC])
    copy_params(P, Ps)
    for j in (1, 2, 3, 5, 6, 7):
        Ps[P_I1 + j], Ps[P_I2 + j] = 0.0, 0.0
    ax = ay = az = bx = AE = l0 = 0.0
    for i in range(n):
        o = P_CAB + CAB * i
        ax += P[o]
        ay += P[o + 1]
        az += P[o + 2]
        bx += P[o + 3]
        AE += P[o + C_AE]
        l0 += P[o + C_L0]
    ax, ay, az, bx, AE, l0 = ax / n, ay / n, az / n, bx / n, AE / n, l0 / n
    Nk = 0.0
    for i in range(n):
        o = P_CAB + CAB * i
        Ps[o], Ps[o + 1], Ps[o + 2] = ax, P[o + 1] - ay, P[o + 2] - az
        Ps[o + 3], Ps[o + 4], Ps[o + 5] = bx, P[o + 1] - ay, P[o + 2] - az
        Ps[o + C_AE], Ps[o + C_L0] = AE, l0
        Nk += AE / l0
    for j in range(9):
        ps[j] = 0.0
    ps[3] = Nk * (l0 - (bx - ax)) / (Nk - P[P_M] * P[P_OM] ** 2)


def blend(Ps, Pd, lam, Ph):
    """Ph = every property of Ps and Pd blended, (1 - λ) Ps + λ Pd (the homotopy's design)."""
    copy_params(Pd, Ph)
    for j in range(9):
        Ph[P_I1 + j] = (1 - lam) * Ps[P_I1 + j] + lam * Pd[P_I1 + j]
        Ph[P_I2 + j] = (1 - lam) * Ps[P_I2 + j] + lam * Pd[P_I2 + j]
    for i in range(int(Pd[P_NC])):
        o = P_CAB + CAB * i
        for j in (0, 1, 2, 3, 4, 5, C_AE, C_L0):
            Ph[o + j] = (1 - lam) * Ps[o + j] + lam * Pd[o + j]


def homotopy(P, tol, max_iter, lg, own, p, active):
    """Continuation in λ from the symmetric relative (λ = 0) to the design P (λ = 1), each step
    predicted from the last two and corrected by Newton, halved where the corrector fails or
    jumps (as equilibrium._homotopy). The answer into p, active; returns the accepted steps, or
    -1. ``own``: P is the design itself (its last step then counts for the best residual)."""
    n = int(P[P_NC])
    Ps, Ph = np.empty(P.shape[0]), np.empty(P.shape[0])
    cur, prev, guess, pw = np.empty(9), np.empty(9), np.empty(9), np.empty(9)
    act, aw = np.empty(n), np.empty(n)
    symmetric_relative(P, Ps, cur)
    if not cur[3] > 0:
        return -1
    lam, dlam, steps, prev_lam, has_prev = 0.0, 0.25, 0, 0.0, False
    for i in range(n):
        act[i] = 1.0
    cap = min(max_iter, 12)
    while lam < 1.0:
        if dlam < 1e-4:
            return -1
        new = min(1.0, lam + dlam)
        for j in range(9):
            guess[j] = cur[j] if not has_prev else cur[j] + (cur[j] - prev[j]) * (new - lam) / (lam - prev_lam)
            pw[j] = guess[j]
        for i in range(n):
            aw[i] = act[i]
        entries = lg[LG_ENTRIES]
        blend(Ps, P, new, Ph)
        ok = solve_active(Ph, pw, aw, tol, cap, lg, own and new == 1.0)
        if not ok or angle_change(pw, guess) > 2 * MAX_ANGLE_STEP:
            dlam *= 0.5
            continue
        for j in range(9):
            prev[j], cur[j] = cur[j], pw[j]
        for i in range(n):
            act[i] = aw[i]
        prev_lam, has_prev, lam, steps = lam, True, new, steps + 1
        if lg[LG_ENTRIES] - entries <= 4:
            dlam *= 2.0
    for j in range(9):
        p[j] = cur[j]
    for i in range(n):
        active[i] = act[i]
    return steps


def along_spin(P, p, active, Omega_from, tol, max_iter, lg, info):
    """Continuation in log Ω² from Omega_from to P's spin rate, p and active carried along (in
    place); returns the accepted steps, or -1 with info[1] = the spin rate reached (as
    equilibrium._along_spin)."""
    n = int(P[P_NC])
    Om_d = P[P_OM]
    Pw = np.empty(P.shape[0])
    pw, aw = np.empty(9), np.empty(n)
    u, u_end = math.log(Omega_from ** 2), math.log(Om_d ** 2)
    du, steps, Om_at = (u_end - u) / 4, 0, Omega_from
    while u > u_end:
        if abs(du) < math.log(1.01):
            info[1] = Om_at
            return -1
        new = max(u_end, u + du)
        Om = math.copysign(1.0, Om_d) * math.exp(new / 2)
        copy_params(P, Pw)
        Pw[P_OM] = Om
        for j in range(9):
            pw[j] = p[j]
        for i in range(n):
            aw[i] = active[i]
        ok = solve_active(Pw, pw, aw, tol, min(max_iter, 12), lg, new == u_end)
        if not ok or angle_change(pw, p) > 2 * MAX_ANGLE_STEP:
            du *= 0.5
            continue
        for j in range(9):
            p[j] = pw[j]
        for i in range(n):
            active[i] = aw[i]
        u, steps, Om_at = new, steps + 1, Om
        du *= 1.5
    return steps


def continuation(P, tol, max_iter, lg, p, active, info):
    """The design branch by continuation (as equilibrium._continuation): the homotopy at the
    design's spin rate, or for slow designs (strain m Ω² / Σk below CONTINUATION_STRAIN) at the
    spin rate of that strain, then along Ω to the design's. Returns the accepted steps, or -1
    with info[1] = the spin rate where continuation stopped."""
    Om, k_sum = P[P_OM], stiffness_sum(P)
    if P[P_M] * Om ** 2 / k_sum >= CONTINUATION_STRAIN:
        steps = homotopy(P, tol, max_iter, lg, True, p, active)
        if steps < 0:
            info[1] = Om
        return steps
    Omega_hi = math.copysign(1.0, Om) * math.sqrt(CONTINUATION_STRAIN * k_sum / P[P_M])
    Pw = np.empty(P.shape[0])
    copy_params(P, Pw)
    Pw[P_OM] = Omega_hi
    steps = homotopy(Pw, tol, max_iter, lg, False, p, active)
    if steps < 0:
        info[1] = Omega_hi
        return -1
    more = along_spin(P, p, active, Omega_hi, tol, max_iter, lg, info)
    return -1 if more < 0 else steps + more


def unstretched_x(P):
    """x0 of :func:`cablestation.case.unstretched_x` for the cables of P."""
    n = int(P[P_NC])
    acc = 0.0
    for i in range(n):
        o = P_CAB + CAB * i
        acc += _unstretched_one(P[o + 3] - P[o], P[o + 4] - P[o + 1], P[o + 5] - P[o + 2], P[o + C_L0])
    return acc / n


def stretch_x(P, p, lg, tol):
    """x at which the cables' resultant balances m Ω² x with the bodies untilted (scalar Newton on
    f_x, ∂f_x/∂x from eq 54), p[3] set to it; returns the iterations (as equilibrium._stretch_x)."""
    n = int(P[P_NC])
    A, B, l, L, t = np.empty((3, 3)), np.empty((3, 3)), np.empty((n, 3)), np.empty(n), np.empty(n)
    f, ref, floor, ones = np.empty(9), np.empty(9), np.empty(9), np.ones(n)
    x0 = p[3]
    mW2 = P[P_M] * P[P_OM] ** 2
    for it in range(1, 51):
        residual(P, p, ones, f, A, B, l, L, t)
        tolerances(P, p, L, t, ref, floor)
        log_add(lg, abs(f[3]) / ref[3], False, False)     # f_x alone: not a best residual of f
        if abs(f[3]) <= tol * ref[3] + floor[3]:
            return it - 1
        dfdx = 0.0
        for i in range(n):
            o = P_CAB + CAB * i
            l0 = P[o + C_L0]
            dfdx += P[o + C_AE] / l0 * ((1 - l0 / L[i]) + l0 * l[i, 0] ** 2 / L[i] ** 3)
        dfdx -= mW2
        dx = -f[3] / dfdx if dfdx != 0 else math.nan
        if not math.isfinite(dx):
            p[3] = x0
            return it
        p[3] = max(p[3] + dx, 0.5 * p[3])   # never through the origin
    return 50


def equilibrium(P, tol, max_iter, p, tensions, active, info):
    """The steady-spin equilibrium f(p) = 0 (eqs 26-29) on the design branch of the design in the
    kernel's parameters P, by the algorithm of :func:`cablestation.equilibrium.solve` (see its
    module): the axial pre-stretch from the unstretched coordinates, globalised Newton with the
    analytic ∇ (eqs 30-67), the slack set of tension-only cables, the design-branch check, and
    continuation by homotopy from the symmetric relative and along the spin rate.

    Returns a status EQ_*; fills p (9,) = (φ, R, θ) (eq 28) with y = 0, tensions (n,) [N] (0 for
    slack cables), active (n,) 1.0 for cables that carry load, and info (INFO_SIZE,): the
    message's values info[0:3] (EQ_MESSAGES) and the counters EQ_I_*. Beyond the centrifugal
    limit sqrt(Σk / m) info[0] = the limit; when not converged info[0] = the best scaled
    residual at the design's own spin rate and info[1] = the spin rate where continuation stopped."""
    n = int(P[P_NC])
    for j in range(info.shape[0]):
        info[j] = 0.0
    if not (0 < tol <= 1e-3):
        info[0] = tol
        return EQ_BAD_TOL
    if max_iter < 1:
        info[0] = max_iter
        return EQ_BAD_MAX_ITER
    limit = math.sqrt(stiffness_sum(P) / P[P_M])
    if abs(P[P_OM]) >= limit:
        info[0], info[1] = limit, abs(P[P_OM])
        return EQ_NO_EQUILIBRIUM
    lg = np.zeros(LOG_SIZE)
    lg[LG_BEST] = lg[LG_BEST_OWN] = math.inf
    pd, pc = np.zeros(9), np.zeros(9)
    ad, ac = np.ones(n), np.ones(n)
    pd[3] = unstretched_x(P)
    stretch = stretch_x(P, pd, lg, tol)
    direct = solve_active(P, pd, ad, tol, max_iter, lg, True)
    if direct and on_design_branch(P, pd, ad):
        return finish(P, pd, ad, lg, stretch, 0, 0, p, tensions, active, info)
    steps = continuation(P, tol, max_iter, lg, pc, ac, info)
    if steps < 0:
        if direct:
            return finish(P, pd, ad, lg, stretch, 0, EQ_FLAG_NOT_DESIGN, p, tensions, active, info)
        info[0], info[2] = lg[LG_BEST_OWN], tol
        info[EQ_I_ITERATIONS] = lg[LG_NEWTON]
        return EQ_NOT_CONVERGED
    flags = EQ_FLAG_OTHER_FIRST if direct and not same_point(pd, pc) else 0
    return finish(P, pc, ac, lg, stretch, steps, flags, p, tensions, active, info)


def finish(P, ps, act, lg, stretch, steps, flags, p, tensions, active, info):
    """The outputs of :func:`equilibrium` at the solution ps, act; returns its status."""
    n = int(P[P_NC])
    A, B, l, L, t = np.empty((3, 3)), np.empty((3, 3)), np.empty((n, 3)), np.empty(n), np.empty(n)
    f, ref, floor = np.empty(9), np.empty(9), np.empty(9)
    residual(P, ps, act, f, A, B, l, L, t)
    tolerances(P, ps, L, t, ref, floor)
    norm = 0.0
    for j in range(9):
        norm = max(norm, abs(f[j]) / ref[j])
    for j in range(9):
        p[j] = ps[j]
    for i in range(n):
        active[i] = act[i]
        tensions[i] = t[i] if act[i] != 0.0 else 0.0
        if act[i] != 0.0 and t[i] < 0:
            flags |= EQ_FLAG_COMPRESSED
    if max(abs(ps[0]), abs(ps[1]), abs(ps[2])) > math.pi / 2 or max(abs(ps[6]), abs(ps[7]), abs(ps[8])) > math.pi / 2:
        flags |= EQ_FLAG_TURNED
    info[0] = info[1] = info[2] = 0.0
    info[EQ_I_ITERATIONS], info[EQ_I_STRETCH], info[EQ_I_STEPS] = lg[LG_NEWTON], stretch, steps
    info[EQ_I_RESIDUAL], info[EQ_I_FLAGS] = norm, flags
    return EQ_OK_NOT_DESIGN_BRANCH if flags & EQ_FLAG_NOT_DESIGN else EQ_OK


# ---------------------------------------------------------------- heavy cables (equilibrium._solve_heavy)
EQ_HEAVY_SLACK = 6
"""Status of :func:`heavy_equilibrium`: a cable is slack at the massless equilibrium."""
MASS_STEP_MIN = 1e-3
"""The smallest step of the continuation in the nodes' mass before it gives up (equilibrium._solve_heavy)."""


def heavy_sizes(P):
    """(N, n, S, nz): cables, interior nodes, segments (N + n) and unknowns 9 + 3n of z = (p, X)."""
    N = int(P[P_NC])
    n = int(P[P_CAB + CAB * N + CH_NODES])
    return N, n, N + n, 9 + 3 * n


def heavy_work_size(n_cables, n_nodes):
    """The size of :func:`heavy_equilibrium`'s work array: the mixed form's dense Jacobian and
    its scaled copy, (9 + 3n + S)² and (9 + 3n + S)(8 + 3n + S), S = N + n, and room for the vectors."""
    S = n_cables + n_nodes
    size = 9 + 3 * n_nodes + S
    points = 2 * n_cables + n_nodes
    return size * size + size * (size - 1) + 16 * size + 9 * points + 6 * S


def _segment(P, oc, N, i, k):
    """Segment k of cable i: (from-point, to-point, l0_s, AE) in the points' order
    [body-1 attachments; body-2 attachments; nodes] (chains.py)."""
    oi = oc + CH_CAB + CHC * i
    M = int(P[oi + CH_SEG])
    first = int(P[oi + CH_FIRST])
    frm = i if k == 0 else 2 * N + first + k - 1
    to = N + i if k == M - 1 else 2 * N + first + k
    o = P_CAB + CAB * i
    return frm, to, P[o + C_L0] / M, P[o + C_AE]


def heavy_points(P, z, lam, A, B, pts):
    """A, B at z's angles and every point (2N + n, 3) in the spin frame about the system's centre
    (chains.points): r1 + Aᵀa_i, r1 + R + Bᵀb_i, the nodes; r1 = -(m2 R + Σ μ_j x_j) / (m1 + m2),
    the nodes' masses μ_j scaled by lam (the continuation in mass)."""
    N, n, S, nz = heavy_sizes(P)
    oc = P_CAB + CAB * N
    m1, m2 = P[oc + CH_M1], P[oc + CH_M2]
    euler123(z[0], z[1], z[2], A)
    euler123(z[6], z[7], z[8], B)
    sx = sy = sz = 0.0
    for i in range(N):
        oi = oc + CH_CAB + CHC * i
        mu = P[oi + CH_MU] * lam
        first = int(P[oi + CH_FIRST])
        for k in range(int(P[oi + CH_SEG]) - 1):
            j = 9 + 3 * (first + k)
            sx += mu * z[j]
            sy += mu * z[j + 1]
            sz += mu * z[j + 2]
    r = (-(m2 * z[3] + sx) / (m1 + m2), -(m2 * z[4] + sy) / (m1 + m2), -(m2 * z[5] + sz) / (m1 + m2))
    for i in range(N):
        o = P_CAB + CAB * i
        for c in range(3):
            pts[i, c] = r[c] + (P[o] * A[0, c] + P[o + 1] * A[1, c] + P[o + 2] * A[2, c])
            pts[N + i, c] = (r[c] + z[3 + c]) + (P[o + 3] * B[0, c] + P[o + 4] * B[1, c] + P[o + 5] * B[2, c])
    for j in range(n):
        for c in range(3):
            pts[2 * N + j, c] = z[9 + 3 * j + c]


def heavy_segments(P, pts, l, L, t, given):
    """Every segment's vector l (S, 3) from its from-point to its to-point, length L (S,) and,
    unless ``given``, its two-sided tension t = AE / l0_s (L - l0_s) (eq 13 per segment)."""
    N = int(P[P_NC])
    oc = P_CAB + CAB * N
    s = 0
    for i in range(N):
        for k in range(int(P[oc + CH_CAB + CHC * i + CH_SEG])):
            frm, to, l0, AE = _segment(P, oc, N, i, k)
            for c in range(3):
                l[s, c] = pts[to, c] - pts[frm, c]
            L[s] = math.sqrt(l[s, 0] * l[s, 0] + l[s, 1] * l[s, 1] + l[s, 2] * l[s, 2])
            if not given:
                t[s] = AE / l0 * (L[s] - l0)
            s += 1


def heavy_residual(P, z, t, given, lam, g, A, B, pts, l, L, frc):
    """g[:nz] = f(z) of :func:`cablestation.equilibrium.heavy_residual`: the bodies' torque
    balances with the end segments' forces (eq 26's rows), μ (F1/m1 - F2/m2) - μ Ω² (x, y, 0),
    and per node -f_j - μ_j Ω² (x_j, y_j, 0); the segments' tensions t (S,) two-sided (filled
    in) or ``given`` (the mixed form, then g[nz:] = the laws L_s - l0_s - t_s l0_s / AE).
    frc (2N + n, 3) receives the forces on the points."""
    N, n, S, nz = heavy_sizes(P)
    oc = P_CAB + CAB * N
    m1, m2 = P[oc + CH_M1], P[oc + CH_M2]
    Om = P[P_OM]
    W2 = Om ** 2
    heavy_points(P, z, lam, A, B, pts)
    heavy_segments(P, pts, l, L, t, given)
    for j in range(2 * N + n):
        frc[j, 0] = frc[j, 1] = frc[j, 2] = 0.0
    s = 0
    for i in range(N):
        for k in range(int(P[oc + CH_CAB + CHC * i + CH_SEG])):
            frm, to, l0, AE = _segment(P, oc, N, i, k)
            q = t[s] / L[s]
            for c in range(3):
                frc[frm, c] += l[s, c] * q
                frc[to, c] -= l[s, c] * q
            if given:
                g[nz + s] = L[s] - l0 - t[s] * l0 / AE
            s += 1
    dynamic_torque(Om, P, P_I1, A, g, 0)
    dynamic_torque(Om, P, P_I2, B, g, 6)
    F1x = F1y = F1z = F2x = F2y = F2z = 0.0
    for i in range(N):
        o = P_CAB + CAB * i
        ax, ay, az, bx, by, bz = P[o], P[o + 1], P[o + 2], P[o + 3], P[o + 4], P[o + 5]
        f1, f2 = frc[i], frc[N + i]
        u0, u1, u2 = (A[0, 0] * f1[0] + A[0, 1] * f1[1] + A[0, 2] * f1[2], A[1, 0] * f1[0] + A[1, 1] * f1[1]
                      + A[1, 2] * f1[2], A[2, 0] * f1[0] + A[2, 1] * f1[1] + A[2, 2] * f1[2])
        w0, w1, w2 = (B[0, 0] * f2[0] + B[0, 1] * f2[1] + B[0, 2] * f2[2], B[1, 0] * f2[0] + B[1, 1] * f2[1]
                      + B[1, 2] * f2[2], B[2, 0] * f2[0] + B[2, 1] * f2[1] + B[2, 2] * f2[2])
        g[0] -= ay * u2 - az * u1
        g[1] -= az * u0 - ax * u2
        g[2] -= ax * u1 - ay * u0
        g[6] -= by * w2 - bz * w1
        g[7] -= bz * w0 - bx * w2
        g[8] -= bx * w1 - by * w0
        F1x += f1[0]
        F1y += f1[1]
        F1z += f1[2]
        F2x += f2[0]
        F2y += f2[1]
        F2z += f2[2]
    mu = m1 * m2 / (m1 + m2)
    g[3] = mu * (F1x / m1 - F2x / m2) - mu * W2 * z[3]
    g[4] = mu * (F1y / m1 - F2y / m2) - mu * W2 * z[4]
    g[5] = mu * (F1z / m1 - F2z / m2)
    for i in range(N):
        oi = oc + CH_CAB + CHC * i
        mu_j = P[oi + CH_MU] * lam
        first = int(P[oi + CH_FIRST])
        for k in range(int(P[oi + CH_SEG]) - 1):
            j = first + k
            r = 9 + 3 * j
            g[r] = -frc[2 * N + j, 0] - W2 * mu_j * z[r]
            g[r + 1] = -frc[2 * N + j, 1] - W2 * mu_j * z[r + 1]
            g[r + 2] = -frc[2 * N + j, 2]


def heavy_tolerances(P, z, lam, t, pts, L, ref, floor):
    """Reference size ref (nz,) and rounding floor (nz,) of each row of :func:`heavy_residual` at
    z (pts, L, t: the points, segment lengths and two-sided tensions there), as
    :func:`cablestation.equilibrium.heavy_tolerances`: the forces and torques present, and
    FLOOR_FACTOR eps k_s (L_s + |from-point|) per segment."""
    N, n, S, nz = heavy_sizes(P)
    oc = P_CAB + CAB * N
    W2 = P[P_OM] ** 2
    for r in range(nz):
        ref[r] = floor[r] = 0.0
    s_a = s_b = s_t = r_a = r_b = r_t = 0.0
    s = 0
    for i in range(N):
        o = P_CAB + CAB * i
        M = int(P[oc + CH_CAB + CHC * i + CH_SEG])
        na = math.sqrt(P[o] * P[o] + P[o + 1] * P[o + 1] + P[o + 2] * P[o + 2])
        nb = math.sqrt(P[o + 3] * P[o + 3] + P[o + 4] * P[o + 4] + P[o + 5] * P[o + 5])
        for k in range(M):
            frm, to, l0, AE = _segment(P, oc, N, i, k)
            pf = math.sqrt(pts[frm, 0] ** 2 + pts[frm, 1] ** 2 + pts[frm, 2] ** 2)
            rounding = FLOOR_FACTOR * EPS * (AE / l0) * (L[s] + pf)
            at = abs(t[s])
            if k == 0:
                s_a += at * na
                r_a += rounding * na
                s_t += at
                r_t += rounding
            if k == M - 1:
                s_b += at * nb
                r_b += rounding * nb
                s_t += at
                r_t += rounding
            for q in (frm, to):
                if q >= 2 * N:
                    r = 9 + 3 * (q - 2 * N)
                    ref[r] += at
                    floor[r] += rounding
            s += 1
    size1 = size2 = 0.0
    for j in range(9):
        size1 += P[P_I1 + j] * P[P_I1 + j]
        size2 += P[P_I2 + j] * P[P_I2 + j]
    Rn = math.sqrt(z[3] * z[3] + z[4] * z[4] + z[5] * z[5])
    for j in range(3):
        ref[j], ref[3 + j] = W2 * math.sqrt(size1) + s_a, P[P_M] * W2 * Rn + s_t
        ref[6 + j] = W2 * math.sqrt(size2) + s_b
        floor[j], floor[3 + j], floor[6 + j] = r_a, r_t, r_b
    for i in range(N):
        oi = oc + CH_CAB + CHC * i
        mu = P[oi + CH_MU] * lam
        first = int(P[oi + CH_FIRST])
        for k in range(int(P[oi + CH_SEG]) - 1):
            r = 9 + 3 * (first + k)
            x = math.sqrt(z[r] ** 2 + z[r + 1] ** 2 + z[r + 2] ** 2)
            ref[r] += mu * W2 * x
            ref[r + 1], ref[r + 2], floor[r + 1], floor[r + 2] = ref[r], ref[r], floor[r], floor[r]


def _add_rows(J, kind, coef, T, vx, vy, vz, X, rr, c, width):
    """J[rows, c:c + width] += the rows' map of a change X (3, width) of the force on a point of
    ``kind``: body-1 attachment (0) at v: torque rows -ṽ A X, R rows coef X; body-2 attachment (1)
    at v: torque rows +ṽ B X (its force is -F_s), R rows coef X; node (2): its rows rr, coef X.
    T is A or B."""
    if kind == 2:
        for r in range(3):
            for q in range(width):
                J[rr + r, c + q] += coef * X[r, q]
        return
    r0, sign = (0, -1.0) if kind == 0 else (6, 1.0)
    for q in range(width):
        y0 = T[0, 0] * X[0, q] + T[0, 1] * X[1, q] + T[0, 2] * X[2, q]
        y1 = T[1, 0] * X[0, q] + T[1, 1] * X[1, q] + T[1, 2] * X[2, q]
        y2 = T[2, 0] * X[0, q] + T[2, 1] * X[1, q] + T[2, 2] * X[2, q]
        J[r0, c + q] += sign * (vy * y2 - vz * y1)
        J[r0 + 1, c + q] += sign * (vz * y0 - vx * y2)
        J[r0 + 2, c + q] += sign * (vx * y1 - vy * y0)
        for r in range(3):
            J[3 + r, c + q] += coef * X[r, q]


def heavy_jacobian(P, z, t, mixed, lam, J, A, B, pts, l, L, W):
    """∂g/∂(z, t) of :func:`heavy_residual` into J: with ``mixed`` the mixed form's (nz + S)² at
    the tensions t (∂F_s/∂l_s = t_s (E - u uᵀ) / L_s, the columns ∂F_s/∂t_s = u_s and the laws'
    rows u_sᵀ ∂l_s/∂z, -l0_s / AE), else the eliminated form's nz² with two-sided tensions
    (∂F_s/∂l_s = k_s [(1 - l0_s/L_s) E + (l0_s/L_s) u uᵀ], eq 54). Each segment's ∂l/∂z from its
    points' (chains.point_maps, with Euler angles: ∂(Aᵀa)/∂φ_m = ∂Aᵀ/∂φ_m a, eq 42), mapped onto the
    rows its force enters (eqs 11-12, 62-67); plus the lever arms' turn, ∇d (eqs 41, 43) and the
    centrifugal -m Ω², -μ_j Ω². pts, l, L, t as :func:`heavy_residual` left them; W (8, 3, 3) room."""
    N, n, S, nz = heavy_sizes(P)
    oc = P_CAB + CAB * N
    m1, m2 = P[oc + CH_M1], P[oc + CH_M2]
    Mb = m1 + m2
    mu_red = m1 * m2 / Mb
    size = nz + S if mixed else nz
    for r in range(size):
        for c in range(size):
            J[r, c] = 0.0
    Dp, Dq = np.empty((3, 3, 3)), np.empty((3, 3, 3))
    euler123_partials(z[0], z[1], z[2], Dp)
    euler123_partials(z[6], z[7], z[8], Dq)
    Ks, dl, dF = W[0], W[1], W[2]
    u = np.empty(3)
    mu_node, seg_first = np.empty(n), np.empty(N, np.int64)
    s = 0
    for i in range(N):
        oi = oc + CH_CAB + CHC * i
        seg_first[i] = s
        s += int(P[oi + CH_SEG])
        for k in range(int(P[oi + CH_SEG]) - 1):
            mu_node[int(P[oi + CH_FIRST]) + k] = P[oi + CH_MU] * lam
    s = 0
    for i in range(N):
        o = P_CAB + CAB * i
        ax, ay, az, bx, by, bz = P[o], P[o + 1], P[o + 2], P[o + 3], P[o + 4], P[o + 5]
        M = int(P[oc + CH_CAB + CHC * i + CH_SEG])
        for k in range(M):
            frm, to, l0, AE = _segment(P, oc, N, i, k)
            for c in range(3):
                u[c] = l[s, c] / L[s]
            if mixed:
                q = t[s] / L[s]
                for r in range(3):
                    for c in range(3):
                        Ks[r, c] = q * ((1.0 if r == c else 0.0) - u[r] * u[c])
            else:
                kk, ratio = AE / l0, 1.0 - l0 / L[s]
                for r in range(3):
                    for c in range(3):
                        Ks[r, c] = kk * ((ratio if r == c else 0.0) + (l0 / L[s]) * u[r] * u[c])
            # the rows F_s enters: +F_s on the from-point, -F_s on the to-point
            kf = 0 if frm < N else 2
            kt = 1 if to < 2 * N else 2
            cf = mu_red / m1 if kf == 0 else -1.0
            ct = mu_red / m2 if kt == 1 else 1.0
            rf, rt = 9 + 3 * (frm - 2 * N), 9 + 3 * (to - 2 * N)
            if mixed:                      # ∂/∂t_s = u_s: the column nz + s
                for r in range(3):
                    for c in range(3):
                        dF[r, c] = u[r] if c == 0 else 0.0
                _add_rows(J, kf, cf, A, ax, ay, az, dF, rf, nz + s, 1)
                _add_rows(J, kt, ct, B, bx, by, bz, dF, rt, nz + s, 1)
                J[nz + s, nz + s] = -l0 / AE
            body = (kf == 0) != (kt == 1)           # r1 enters l_s (one end on a body, not both)
            r1_sign = -1.0 if kf == 0 else 1.0      # l = P_to - P_frm; r1 in the body-end point
            for blk in range(3 + n):
                if blk < 3:
                    c0 = 3 * blk
                    if blk == 0:
                        if kf != 0:
                            continue
                        for r in range(3):
                            for c in range(3):
                                dl[r, c] = -(Dp[0, r, c] * ax + Dp[1, r, c] * ay + Dp[2, r, c] * az)
                    elif blk == 1:
                        cR = (m1 / Mb if kt == 1 else 0.0) - (-m2 / Mb if kf == 0 else 0.0)
                        if cR == 0.0:
                            continue
                        for r in range(3):
                            for c in range(3):
                                dl[r, c] = cR if r == c else 0.0
                    else:
                        if kt != 1:
                            continue
                        for r in range(3):
                            for c in range(3):
                                dl[r, c] = Dq[0, r, c] * bx + Dq[1, r, c] * by + Dq[2, r, c] * bz
                else:
                    j = blk - 3
                    own = (1.0 if to == 2 * N + j else 0.0) - (1.0 if frm == 2 * N + j else 0.0)
                    share = 0.0
                    if body:
                        share = r1_sign * (-mu_node[j] / Mb)
                    if own == 0.0 and share == 0.0:
                        continue
                    c0 = 9 + 3 * j
                    for r in range(3):
                        for c in range(3):
                            dl[r, c] = (own + share) if r == c else 0.0
                _product(Ks, dl, dF)
                _add_rows(J, kf, cf, A, ax, ay, az, dF, rf, c0, 3)
                _add_rows(J, kt, ct, B, bx, by, bz, dF, rt, c0, 3)
                if mixed:
                    for c in range(3):
                        J[nz + s, c0 + c] += u[0] * dl[0, c] + u[1] * dl[1, c] + u[2] * dl[2, c]
            s += 1
    # the lever arms turn with the bodies: -ã (∂A/∂φ_m) f on body 1, -b̃ (∂B/∂θ_m) f on body 2
    frc_a, frc_b = W[5], W[6]
    for i in range(N):
        o = P_CAB + CAB * i
        M = int(P[oc + CH_CAB + CHC * i + CH_SEG])
        s_first, s_last = seg_first[i], seg_first[i] + M - 1
        q1, q2 = t[s_first] / L[s_first], t[s_last] / L[s_last]
        F = (l[s_first, 0] * q1, l[s_first, 1] * q1, l[s_first, 2] * q1)     # on the body-1 attachment
        G = (-l[s_last, 0] * q2, -l[s_last, 1] * q2, -l[s_last, 2] * q2)     # on the body-2 attachment
        for r in range(3):
            for c in range(3):
                frc_a[r, c] = Dp[r, 0, c] * F[0] + Dp[r, 1, c] * F[1] + Dp[r, 2, c] * F[2]
                frc_b[r, c] = Dq[r, 0, c] * G[0] + Dq[r, 1, c] * G[1] + Dq[r, 2, c] * G[2]
        _cross_rows(P[o], P[o + 1], P[o + 2], frc_a, J, 0, 0, -1.0)
        _cross_rows(P[o + 3], P[o + 4], P[o + 5], frc_b, J, 6, 6, -1.0)
    torque_partial(P[P_OM], P, P_I1, A, Dp, J, 0)
    torque_partial(P[P_OM], P, P_I2, B, Dq, J, 6)
    W2 = P[P_OM] ** 2
    J[3, 3] -= mu_red * W2
    J[4, 4] -= mu_red * W2
    for i in range(N):
        oi = oc + CH_CAB + CHC * i
        mu = P[oi + CH_MU] * lam
        first = int(P[oi + CH_FIRST])
        for k in range(int(P[oi + CH_SEG]) - 1):
            r = 9 + 3 * (first + k)
            J[r, r] -= mu * W2
            J[r + 1, r + 1] -= mu * W2


def heavy_start(P, p, z):
    """z0 (nz,) = (p, the nodes): the massless equilibrium p with each cable's nodes evenly on its
    chord, the system's centre at the origin (as :func:`cablestation.equilibrium.heavy_start`):
    x_j = r1 + c1_i + (k/M_i) (R + Bᵀb_i - Aᵀa_i), c1_i = Aᵀa_i, r1 = -(m2 R + Σ μ_j (x_j - r1)) /
    (m1 + m2 + Σ μ_j)."""
    N, n, S, nz = heavy_sizes(P)
    oc = P_CAB + CAB * N
    m1, m2 = P[oc + CH_M1], P[oc + CH_M2]
    A, B = np.empty((3, 3)), np.empty((3, 3))
    euler123(p[0], p[1], p[2], A)
    euler123(p[6], p[7], p[8], B)
    for j in range(9):
        z[j] = p[j]
    sx, sm = np.zeros(3), 0.0
    for i in range(N):
        o, oi = P_CAB + CAB * i, oc + CH_CAB + CHC * i
        M = int(P[oi + CH_SEG])
        first, mu = int(P[oi + CH_FIRST]), P[oi + CH_MU]
        for k in range(1, M):
            r = 9 + 3 * (first + k - 1)
            for c in range(3):
                c1 = P[o] * A[0, c] + P[o + 1] * A[1, c] + P[o + 2] * A[2, c]
                chord = p[3 + c] + (P[o + 3] * B[0, c] + P[o + 4] * B[1, c] + P[o + 5] * B[2, c]) - c1
                z[r + c] = c1 + k / M * chord
                sx[c] += mu * z[r + c]
            sm += mu
    for c in range(3):
        r1 = -(m2 * p[3 + c] + sx[c]) / (m1 + m2 + sm)
        for j in range(n):
            z[9 + 3 * j + c] += r1


def heavy_layout(N, n):
    """Offsets in :func:`heavy_equilibrium`'s work array (see :func:`heavy_work_size`)."""
    S = N + n
    size = 9 + 3 * n + S
    o_J = 0
    o_Js = o_J + size * size
    o_vec = o_Js + size * (size - 1)
    o_pts = o_vec + 16 * size
    o_seg = o_pts + 9 * (2 * N + n)
    return size, o_J, o_Js, o_vec, o_pts, o_seg


def heavy_newton(P, z, tol, max_iter, mixed, lam, work, lg):
    """Globalised Newton on the heavy steady spin from z (nz,), changed in place to the last
    iterate (as :func:`cablestation.equilibrium._heavy_newton`): in the ``mixed`` form the
    segment tensions are unknowns beside z with the laws as equations, else on f(z) alone. Rows
    scaled by the tolerance (the balances by tol ref + floor, the laws by tol L_s + the floor of
    L_s), columns by |R| and the tensions' size, y held at 0 (least squares: one column fewer than
    rows), steps bounded (MAX_ANGLE_STEP, a quarter of |R| for every length) and Armijo
    backtracking on the scaled |g|². True when f(z) passes :func:`heavy_tolerances`. lg: the
    log (LG_*), LG_BEST_OWN the best scaled residual at the full mass (lam = 1)."""
    N, n, S, nz = heavy_sizes(P)
    size, o_J, o_Js, o_vec, o_pts, o_seg = heavy_layout(N, n)
    rows = nz + S if mixed else nz
    J = work[o_J:o_J + rows * rows].reshape(rows, rows)
    Js = work[o_Js:o_Js + rows * (rows - 1)].reshape(rows, rows - 1)
    v = work[o_vec:o_vec + 16 * size].reshape(16, size)
    g, gt, gs, row, col, step, x, zt = v[0], v[1], v[2], v[3], v[4], v[5], v[6], v[7]
    t, tt, ref, floor = v[8], v[9], v[10], v[11]
    npt = 2 * N + n
    pts = work[o_pts:o_pts + 3 * npt].reshape(npt, 3)
    frc = work[o_pts + 3 * npt:o_pts + 6 * npt].reshape(npt, 3)
    l = work[o_seg:o_seg + 3 * S].reshape(S, 3)
    L, tw = work[o_seg + 3 * S:o_seg + 4 * S], work[o_seg + 4 * S:o_seg + 5 * S]
    A, B, W = np.empty((3, 3)), np.empty((3, 3)), np.empty((8, 3, 3))
    z[Y_INDEX] = 0.0
    heavy_residual(P, z, t, False, lam, g, A, B, pts, l, L, frc)     # t: the two-sided tensions at z
    for it in range(max_iter + 1):
        heavy_residual(P, z, tw, False, lam, g, A, B, pts, l, L, frc)
        heavy_tolerances(P, z, lam, tw, pts, L, ref, floor)
        finite, norm, done = True, 0.0, True
        for r in range(nz):
            if not math.isfinite(g[r]):
                finite = False
            else:
                norm = max(norm, abs(g[r]) / ref[r])
            if not abs(g[r]) <= tol * ref[r] + floor[r]:
                done = False
        log_add(lg, norm if finite else math.nan, lam == 1.0, it > 0)
        if not finite:
            return False
        if done:
            return True
        if it == max_iter:
            return False
        Lc = max(math.sqrt(z[3] * z[3] + z[4] * z[4] + z[5] * z[5]), 1e-300)
        tmax = 0.0
        for s in range(S):
            tmax = max(tmax, abs(t[s]))
        for r in range(nz):
            row[r] = 1.0 / (tol * ref[r] + floor[r])
            col[r] = Lc if (3 <= r < 6 or r >= 9) else 1.0
        for s in range(S if mixed else 0):
            pf = math.sqrt(pts[_from_point(P, s), 0] ** 2 + pts[_from_point(P, s), 1] ** 2
                           + pts[_from_point(P, s), 2] ** 2)
            row[nz + s] = 1.0 / (tol * L[s] + FLOOR_FACTOR * EPS * (L[s] + pf))
            col[nz + s] = max(tmax, 1e-300)
        heavy_residual(P, z, t, mixed, lam, g, A, B, pts, l, L, frc)
        heavy_jacobian(P, z, t, mixed, lam, J, A, B, pts, l, L, W)
        merit = scaled_step(g, J, row, col, rows, gs, Js, x, step)
        if merit < 0.0:
            return False
        big = 1.0
        for c in range(rows):
            if c < 3 or 6 <= c < 9:
                big = max(big, abs(step[c]) / MAX_ANGLE_STEP)
            elif c < nz:
                big = max(big, abs(step[c]) / (0.25 * Lc))
        for c in range(rows):
            step[c] /= big
        alpha, descent = 1.0, False
        for _ in range(30):
            for r in range(nz):
                zt[r] = z[r] + alpha * step[r]
            for s in range(S):
                tt[s] = t[s] + alpha * step[nz + s] if mixed else t[s]
            heavy_residual(P, zt, tt, mixed, lam, gt, A, B, pts, l, L, frc)
            mt = 0.0
            for r in range(rows):
                mt += (gt[r] * row[r]) ** 2
            if math.isfinite(mt) and mt <= (1 - 1e-4 * alpha) * merit:
                descent = True
                break
            alpha *= 0.5
        if not descent:
            return False
        for r in range(nz):
            z[r] = zt[r]
        for s in range(S):
            t[s] = tt[s]
    return False


def _from_point(P, s):
    """The from-point of segment s (chains.py's order)."""
    N = int(P[P_NC])
    oc = P_CAB + CAB * N
    for i in range(N):
        M = int(P[oc + CH_CAB + CHC * i + CH_SEG])
        if s < M:
            return i if s == 0 else 2 * N + int(P[oc + CH_CAB + CHC * i + CH_FIRST]) + s - 1
        s -= M
    return -1


def heavy_solve(P, z, tol, max_iter, lam, work, lg):
    """Newton in the mixed form from z, else in the eliminated form from the same z (a compressed
    two-sided chain needs it); z is the answer on success (True)."""
    nz = 9 + 3 * heavy_sizes(P)[1]
    z_start = np.empty(nz)
    for r in range(nz):
        z_start[r] = z[r]
    if heavy_newton(P, z, tol, max_iter, True, lam, work, lg):
        return True
    for r in range(nz):
        z[r] = z_start[r]
    return heavy_newton(P, z, tol, max_iter, False, lam, work, lg)


def heavy_equilibrium(P, tol, max_iter, p, X, ts, info, work):
    """The steady spin with heavy cables (docs/cables.md): the interior nodes and the bodies, from
    the massless equilibrium of the lumped bodies that :func:`equilibrium` has put into p (with
    active and info), by the algorithm of :func:`cablestation.equilibrium._solve_heavy`: the
    nodes evenly on the chords (:func:`heavy_start`), Newton in the mixed form, else the
    eliminated form (:func:`heavy_solve`), and continuation in the nodes' mass (0 -> 1) if both
    stall; converged by :func:`heavy_tolerances`.

    p (9,) = (φ, R, θ) (eq 28) in and out; X (3n,) the nodes' positions (spin frame, the system's
    centre at the origin, the state's order); ts (S,) the segments' two-sided tensions [N], cable
    by cable from body 1 to body 2. A cable is slack where :func:`equilibrium`'s slack set has it
    (tension-only and shorter than l0 at p, :func:`taut_set`). info as
    :func:`equilibrium` left it: its counters are added to (EQ_I_ITERATIONS, EQ_I_STEPS), the
    scaled residual EQ_I_RESIDUAL is the heavy one, EQ_FLAG_COMPRESSED is set for a compressed
    segment. work (:func:`heavy_work_size`) is the caller's. Returns EQ_OK at once without nodes;
    EQ_HEAVY_SLACK (info[0] = the first slack cable, from 1) if a cable is slack at the massless
    equilibrium; EQ_NOT_CONVERGED (info[0] = the best scaled residual at the full mass, info[1]
    = the spin rate, info[2] = tol) if the continuation in mass stalls."""
    N, n, S, nz = heavy_sizes(P)
    if n == 0:
        return EQ_OK
    if P[P_TO] != 0.0:                     # the slack set of equilibrium: tension-only and shorter than l0
        taut = np.empty(N)
        taut_set(P, p, taut)
        for i in range(N):
            if taut[i] == 0.0:
                info[0], info[1], info[2] = i + 1.0, 0.0, 0.0
                return EQ_HEAVY_SLACK
    lg = np.zeros(LOG_SIZE)
    lg[LG_BEST] = lg[LG_BEST_OWN] = math.inf
    z0, z, zt = np.empty(nz), np.empty(nz), np.empty(nz)
    heavy_start(P, p, z0)
    for r in range(nz):
        z[r] = z0[r]
    steps = 0
    if not heavy_solve(P, z, tol, max_iter, 1.0, work, lg):
        for r in range(nz):
            z[r] = z0[r]
        lam, dlam = 0.0, 0.25
        while lam < 1.0:
            trial = min(1.0, lam + dlam)
            for r in range(nz):
                zt[r] = z[r]
            if heavy_solve(P, zt, tol, max_iter, trial, work, lg):
                for r in range(nz):
                    z[r] = zt[r]
                lam, steps = trial, steps + 1
                dlam = min(2 * dlam, 0.5)
            elif dlam < MASS_STEP_MIN:
                info[0], info[1], info[2] = lg[LG_BEST_OWN], P[P_OM], tol
                info[EQ_I_ITERATIONS] += lg[LG_NEWTON]
                return EQ_NOT_CONVERGED
            else:
                dlam /= 4
    size, o_J, o_Js, o_vec, o_pts, o_seg = heavy_layout(N, n)
    v = work[o_vec:o_vec + 16 * size].reshape(16, size)
    g, ref, floor = v[0], v[1], v[2]
    npt = 2 * N + n
    pts = work[o_pts:o_pts + 3 * npt].reshape(npt, 3)
    frc = work[o_pts + 3 * npt:o_pts + 6 * npt].reshape(npt, 3)
    l, L = work[o_seg:o_seg + 3 * S].reshape(S, 3), work[o_seg + 3 * S:o_seg + 4 * S]
    A, B = np.empty((3, 3)), np.empty((3, 3))
    heavy_residual(P, z, ts, False, 1.0, g, A, B, pts, l, L, frc)
    heavy_tolerances(P, z, 1.0, ts, pts, L, ref, floor)
    norm = 0.0
    for r in range(nz):
        norm = max(norm, abs(g[r]) / ref[r])
    flags = int(info[EQ_I_FLAGS])
    for s in range(S):
        if ts[s] < 0:
            flags |= EQ_FLAG_COMPRESSED
    for j in range(9):
        p[j] = z[j]
    for j in range(3 * n):
        X[j] = z[9 + j]
    info[0] = info[1] = info[2] = 0.0
    info[EQ_I_ITERATIONS] += lg[LG_NEWTON]
    info[EQ_I_STEPS] += steps
    info[EQ_I_RESIDUAL], info[EQ_I_FLAGS] = norm, flags
    return EQ_OK


PYTHON_ONLY = ("design_from_case", "field_names", "problem_text", "_number", "eq_text")
"""The module's plain-Python helpers (strings, Case objects): not part of the compiled core."""
