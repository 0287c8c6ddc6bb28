"""One FMU instance in one float64 block, and the operations on it: the native core's entry.

Everything an instance holds (its parameters and inputs, the equilibrium and M, C, K computed
from them, the integrator's state, the outputs, the messages for the host) lives in one flat
block ``m`` that the caller owns. The block starts with a header: the number of cables, then
for each region (:data:`REGIONS`) its offset and size, so the code here is the same for every
case (nothing is sized at compile time) and a saved FMU state is a copy of the block.

:func:`core` is the one entry: ``core(op, m, arg)`` runs operation ``op`` (``OP_*``) and returns
a status (``OK`` .. ``ERROR``, possibly with ``STATES_CHANGED``); a message for the host, if any,
is left at ``m[MSG]`` (an index in :data:`MESSAGES`) with its arguments at ``m[MSG_ARGS:]``. It
never raises. The FMI layer (fmu_src/native/fmi2.c) maps the FMI calls onto it; the variable
table (:mod:`cablestation.fmu.variables`) says where each FMI variable lives in the block.
"""

import math

import numpy as np

from . import design as D
from .design import (
    EQ_HEAVY_SLACK,
    EQ_NO_EQUILIBRIUM,
    EQ_OK,
    EQ_OK_NOT_DESIGN_BRANCH,
    INFO_SIZE,
    MESSAGE_SCOPE,
    SCOPE_ARRAY,
    SCOPE_CABLE,
    SCOPE_CABLES,
    design_size,
    equilibrium,
    euler123,
    heavy_equilibrium,
    heavy_work_size,
    initial_state,
    to_params,
    tolerance_scale,
    validate,
)
from .invariants import INV_ENERGY, INV_H, inv_size, invariants
from .kernel import (
    C_ALIVE,
    C_L0,
    C_L0DOT,
    CAB,
    CH_CAB,
    CH_SEG,
    CHC,
    E_A,
    E_B,
    E_R,
    E_SIZE,
    FAIL_STEP,
    INTERPOLATOR_POWER,
    N_STAGES_EXTENDED,
    OK,
    OUT_TENSION,
    P_CAB,
    P_ORBIT_ANOMALY,
    P_ORBIT_RATE,
    P_ORBIT_TILT,
    P_T1,
    P_TO,
    P_TREF,
    SOL_SIZE,
    ST_ALIVE,
    ST_FAIL_T,
    ST_GVALID,
    ST_SIZE,
    ST_SPAN,
    ST_SPAN_H,
    ST_SPAN_T0,
    ST_SPAN_T1,
    ST_T,
    chain_offset,
    dense_fill_loop,
    gaps_numba,
    out_size,
    params_size,
    rhs_numba,
    sample,
    state_jacobi,
    state_outputs,
)
from .linear import (
    LIN_GIMBAL,
    LIN_OK,
    MAP_WORK,
    heavy_linear_model,
    heavy_rows_size,
    heavy_tension_rows,
    linear_map,
    linear_model,
    linear_outputs,
    map_work_size,
    tension_rows,
)

# ---------------------------------------------------------------- statuses and operations
STATUS_OK, STATUS_WARNING, STATUS_DISCARD, STATUS_ERROR, STATES_CHANGED = 0, 1, 2, 3, 16
OP_INITIALIZE, OP_OUTPUTS, OP_DO_STEP, OP_DERIVATIVES, OP_EVENT_INDICATORS, OP_EVENT_UPDATE, OP_ENTER_CONTINUOUS = (
    1, 2, 3, 4, 5, 6, 7)

NSTATE = 20                      # the nonlinear state (cablestation.nonlinear.SLICES)
MAX_PROBLEMS = 64
EQ_TOL, EQ_MAX_ITER = 1e-10, 50  # cablestation.defaults.EQ_TOL, EQ_MAX_ITER
RTOL_MIN, RTOL_MAX = 1e-14, 1e-2  # cablestation.checks.RTOL_RANGE

# ---------------------------------------------------------------- messages
# Templates with {field} (the name of the field at v0's block offset, for problems) and
# {v0}..{v5}; the build turns them into printf formats for the FMI layer.
MSG_NONE = -1
(MSG_RTOL, MSG_NONFINITE, MSG_NO_EQUILIBRIUM, MSG_NOT_CONVERGED, MSG_NOT_DESIGN_BRANCH, MSG_SLACK, MSG_FAIL_STEP,
 MSG_FAIL_NONFINITE, MSG_REELED_IN, MSG_LINEAR_INPUTS, MSG_NOT_INITIALIZED, MSG_TOLERANCE, MSG_LINEAR_ME,
 MSG_GIMBAL, MSG_ZERO_LENGTH, MSG_LINEAR_MAP, MSG_ORBIT_RATE, MSG_LINEAR_ORBIT, MSG_HEAVY_SLACK,
 MSG_LAYOUT, MSG_HEAVY_NOT_CONVERGED) = range(21)
MESSAGES = (
    "{field}: must be a number between 1e-14 and 0.01, got {v0}",
    "{field}: must be finite, got {v0}",
    "no equilibrium: spin_rate {v0} rad/s is at or beyond the centrifugal limit {v1} rad/s = sqrt(sum k_i / m): "
    "the centripetal force m Omega^2 |R| grows faster with the stretch than the cable tensions can",
    "equilibrium not found: globalised Newton from the design orientation and continuation from the symmetric "
    "relative of the design (and along the spin rate) stalled (best scaled residual at the design's spin rate "
    "{v0}, continuation stopped at spin rate {v1} rad/s, tol {v2})",
    "the equilibrium reached by Newton from the design orientation may not be the design branch (continuation "
    "from the symmetric relative failed)",
    "{v0} cable(s) slack at equilibrium, the first is cable {v1}",
    "integration failed at t = {v0} s: the step size fell below the spacing of floating-point numbers",
    "integration failed at t = {v0} s: the state became non-finite (a cable of zero length?)",
    "cable {v0}: its winch reels it in to zero unstretched length at t = {v1} s (payout rate {v2} m/s); stop or "
    "reverse it sooner",
    "winch[k].rate, cable[k].cut: the linear mode takes no winch or cut inputs (they drive the nonlinear model)",
    "the instance has not been initialised",
    "rtol = {v0} is overridden by the tolerance {v1} the host gave fmi2SetupExperiment",
    "linear: Model Exchange integrates the nonlinear model only; use Co-Simulation for the linear mode",
    "the linear model cannot be built: an equilibrium Euler angle phi2 or theta2 is at +-90 degrees, where the "
    "coordinates q are singular (eq 69)",
    "the linear model cannot be built: a cable has zero length at equilibrium",
    "linear mode: the step map over h = {v0} s is not finite (M singular, or the step too long for the model's "
    "fastest mode)",
    "{field}: must be an angular rate >= 0 (0: no orbit), got {v0}",
    "linear: the linear model is the orbit-free system's (M, C, K about the steady spin), and orbit.rate is {v0} "
    "rad/s; use the nonlinear model, which carries the gravity gradient (docs/orbit.md)",
    "no equilibrium with heavy cables: cable {v0} is slack at the massless equilibrium of the lumped bodies, and a "
    "slack heavy cable's hanging shape is not modelled (docs/cables.md)",
    "cable[k].segments: the block was laid out for {v0} nodes and the segment counts give {v1}",
    "equilibrium with heavy cables not found: Newton on the nodes from the massless equilibrium and continuation "
    "in the nodes' mass stalled (best scaled residual {v0}, tol {v1}); more segments or lighter cables converge "
    "more easily",
)
N_MESSAGES = len(MESSAGES)
"""The host's message table is MESSAGES followed by design.MESSAGES (the parameters' problems)."""


def arg_order(template):
    """The indices k of {vk} in ``template``, in the order they appear, padded to 3 (plain Python)."""
    import re

    order = [int(k) for k in re.findall(r"\{v(\d)\}", template)]
    return tuple(order + [k for k in range(3) if k not in order])[:3]


PROBLEM_ARGS = tuple(arg_order(t) for t in D.MESSAGES)
"""For each of design's problems, which value each printf conversion takes (the host passes
them in order)."""

# ---------------------------------------------------------------- the block's layout
# header: [0] the block's size, [1] N, [2] initialised, [3] outputs fresh, [4] message, [5:11] its
# arguments, [11] number of problems, [12] the heavy cables' interior nodes in all, then (offset,
# size) for each region.
H_SIZE, H_N, H_INITIALIZED, H_FRESH, MSG, MSG_ARGS, H_NPROBLEMS, H_NODES, H_REGIONS = 0, 1, 2, 3, 4, 5, 11, 12, 13
REGIONS = ("design", "linear", "dq0", "dqdot0", "rtol", "tol", "inputs", "applied", "eq_p", "eq_separation",
           "eq_tension", "active", "eq_info", "eq_nodes", "eq_ts", "eq_tension_b", "eq_deflection", "heavy_work",
           "M", "C", "K", "Bu", "Bl", "out", "inv", "y", "P", "E", "st", "sol", "sub", "sv", "subv", "K_stages",
           "K2", "D", "G", "work", "AB", "kink_tol", "atol", "scale", "t_eval", "row", "x", "Phi", "Gam", "map_h",
           "dx", "z", "problems", "y_linear", "rtol_eff", "lin_work", "lin_G", "lin_te", "names", "orbit",
           "orbit_out")
(R_DESIGN, R_LINEAR, R_DQ0, R_DQDOT0, R_RTOL, R_TOL, R_INPUTS, R_APPLIED, R_EQ_P, R_EQ_SEPARATION, R_EQ_TENSION,
 R_ACTIVE, R_EQ_INFO, R_EQ_NODES, R_EQ_TS, R_EQ_TENSION_B, R_EQ_DEFLECTION, R_HEAVY_WORK, R_M, R_C, R_K, R_BU,
 R_BL, R_OUT, R_INV, R_Y, R_P, R_E, R_ST, R_SOL, R_SUB, R_SV, R_SUBV, R_KSTAGES, R_K2, R_D, R_G, R_WORK, R_AB,
 R_KINK_TOL, R_ATOL, R_SCALE, R_T_EVAL, R_ROW, R_X, R_PHI, R_GAM, R_MAP_H, R_DX, R_Z, R_PROBLEMS, R_Y_LINEAR,
 R_RTOL_EFF, R_LIN_WORK, R_LIN_G, R_LIN_TE, R_NAMES, R_ORBIT, R_ORBIT_OUT) = range(len(REGIONS))
"""``names`` holds no data: its offsets stand for fields named as a whole in problems (each
body's inertia tensor, each cable, the cables), for the host's table of field names."""


def region_sizes(n, nodes=0):
    """The size of each region of :data:`REGIONS` for n cables with ``nodes`` interior nodes in
    all (docs/cables.md; design.node_count): the state has 20 + 6 nodes numbers, q has
    dim = 9 + 3 nodes, and there are S = n + nodes segments (each a gap, an event indicator)."""
    s, dim, S = NSTATE + 6 * nodes, 9 + 3 * nodes, n + nodes
    heavy = nodes > 0
    sizes = dict(design=design_size(n), linear=1, dq0=9, dqdot0=9, rtol=1, tol=1, inputs=6 + 2 * n,
                 applied=6 + 2 * n, eq_p=9, eq_separation=1, eq_tension=n, active=n, eq_info=INFO_SIZE,
                 eq_nodes=3 * nodes, eq_ts=S, eq_tension_b=n, eq_deflection=n,
                 heavy_work=heavy_work_size(n, nodes) if heavy else 0, M=dim * dim, C=dim * dim, K=dim * dim,
                 Bu=6 * dim, Bl=dim * n, out=out_size(n), inv=inv_size(n), y=s, P=params_size(n), E=E_SIZE,
                 st=ST_SIZE, sol=SOL_SIZE, sub=SOL_SIZE, sv=3 * s, subv=3 * s, K_stages=N_STAGES_EXTENDED * s,
                 K2=N_STAGES_EXTENDED * s, D=(INTERPOLATOR_POWER + 1) * s, G=2 * S, work=2 * s, AB=18, kink_tol=S,
                 atol=s, scale=s, t_eval=1, row=s, x=2 * dim, Phi=4 * dim * dim, Gam=12 * dim, map_h=1, dx=s, z=S,
                 problems=5 * MAX_PROBLEMS, y_linear=s, rtol_eff=1, lin_work=map_work_size(dim),
                 lin_G=heavy_rows_size(n, nodes) * dim if heavy else 9 * n,
                 lin_te=heavy_rows_size(n, nodes) if heavy else n,
                 names=3 + n, orbit=3, orbit_out=4)
    return [sizes[r] for r in REGIONS]


def layout(n, nodes=0):
    """{region: (offset, size)} of the block for n cables and ``nodes`` nodes, and its total size."""
    at, out = H_REGIONS + 2 * len(REGIONS), {}
    for name, size in zip(REGIONS, region_sizes(n, nodes), strict=True):
        out[name] = (at, size)
        at += size
    return out, at


def new_block(n, nodes=0):
    """A fresh block for n cables and ``nodes`` nodes: the header filled in, everything else 0
    (the caller writes the parameters' start values, the segment counts among them)."""
    regions, size = layout(n, nodes)
    m = np.zeros(size)
    m[H_SIZE], m[H_N], m[H_NODES], m[MSG] = size, n, nodes, MSG_NONE
    for i, name in enumerate(REGIONS):
        m[H_REGIONS + 2 * i], m[H_REGIONS + 2 * i + 1] = regions[name]
    return m


# ---------------------------------------------------------------- access (compiled code)
def reg(m, r):
    """Region r of the block, a view."""
    o = int(m[H_REGIONS + 2 * r])
    return m[o:o + int(m[H_REGIONS + 2 * r + 1])]


def reg2(m, r, cols):
    """Region r as a (size / cols, cols) view."""
    v = reg(m, r)
    return v.reshape((v.size // cols, cols))


def say(m, code, v0, v1, v2):
    """Leave message ``code`` (MESSAGES) with its arguments for the host."""
    m[MSG] = code
    a = MSG_ARGS
    m[a], m[a + 1], m[a + 2] = v0, v1, v2


INLINE = ("reg", "reg2", "say")


# ---------------------------------------------------------------- operations
def core(op, m, arg):
    """Run operation ``op`` on block ``m`` (``arg``: the communication point to reach, for
    OP_DO_STEP); returns a status. See the module's docstring."""
    m[MSG] = MSG_NONE
    if op == OP_INITIALIZE:
        return initialize(m)
    if op == OP_OUTPUTS:
        return outputs(m)
    if m[H_INITIALIZED] == 0.0:
        if op == OP_DO_STEP:
            say(m, MSG_NOT_INITIALIZED, 0.0, 0.0, 0.0)
            return STATUS_ERROR
        status = outputs(m)              # the start values' state, as initialisation would make it
        if status >= STATUS_DISCARD:
            return status
    if op == OP_DO_STEP:
        return do_step(m, arg)
    if op == OP_DERIVATIVES:
        if reg(m, R_LINEAR)[0] != 0.0:
            say(m, MSG_LINEAR_ME, 0.0, 0.0, 0.0)
            return STATUS_ERROR
        apply_inputs(m, False)          # a cut waits for the next event (OP_EVENT_UPDATE)
        st = reg(m, R_ST)
        reg(m, R_DX)[:] = rhs_numba(st[ST_T], reg(m, R_Y), reg(m, R_P))
        return STATUS_OK
    if op == OP_EVENT_INDICATORS:
        event_indicators(m)
        return STATUS_OK
    if op == OP_EVENT_UPDATE:
        apply_inputs(m, True)
        m[H_FRESH] = 0.0
        return STATUS_OK
    return STATUS_OK            # OP_ENTER_CONTINUOUS: nothing to prepare


def initialize(m):
    """Check the parameters, solve the equilibrium, build M, C, K, the initial state, the
    integrator and the outputs at the start time (the block's time, st[ST_T])."""
    m[H_INITIALIZED] = 0.0
    n = int(m[H_N])
    d = reg(m, R_DESIGN)
    problems = reg2(m, R_PROBLEMS, 5)
    count = validate(d, n, problems)
    o_design, o_names = int(m[H_REGIONS + 2 * R_DESIGN]), int(m[H_REGIONS + 2 * R_NAMES])
    for i in range(min(count, MAX_PROBLEMS)):      # design's codes and offsets into the block's
        code, offset = int(problems[i, 0]), int(problems[i, 1])
        v0, v1, v2 = problems[i, 2], problems[i, 3], problems[i, 4]
        for j in range(3):
            k = PROBLEM_ARGS[code][j]
            problems[i, 2 + j] = v0 if k == 0 else (v1 if k == 1 else v2)
        problems[i, 0] = N_MESSAGES + code
        problems[i, 1] = o_design + offset
        scope = MESSAGE_SCOPE[code]
        if scope == SCOPE_ARRAY:
            problems[i, 1] = o_names + (1 if offset >= D.D_I2 else 0)
        elif scope == SCOPE_CABLE:
            problems[i, 1] = o_names + 2 + (offset - D.D_CAB) // D.DCAB
        elif scope == SCOPE_CABLES:
            problems[i, 1] = o_names + 2 + n
    rtol = reg(m, R_RTOL)[0]
    o_rtol = int(m[H_REGIONS + 2 * R_RTOL])
    if not (RTOL_MIN <= rtol <= RTOL_MAX):
        count = add_problem(problems, count, MSG_RTOL, o_rtol, rtol)
    orbit = reg(m, R_ORBIT)
    if not orbit[0] >= 0.0:
        count = add_problem(problems, count, MSG_ORBIT_RATE, int(m[H_REGIONS + 2 * R_ORBIT]), orbit[0])
    tol = reg(m, R_TOL)[0]
    if tol > 0.0 and not (RTOL_MIN <= tol <= RTOL_MAX):          # the host's, which the integrator takes
        count = add_problem(problems, count, MSG_RTOL, int(m[H_REGIONS + 2 * R_TOL]), tol)
    for r in (R_DQ0, R_DQDOT0):
        v, o = reg(m, r), int(m[H_REGIONS + 2 * r])
        for i in range(v.size):
            if not math.isfinite(v[i]):
                count = add_problem(problems, count, MSG_NONFINITE, o + i, v[i])
    m[H_NPROBLEMS] = count
    if count > 0:
        return STATUS_ERROR
    nodes = 0
    for k in range(n):          # structural (no FMI variable sets them): a check of the build's block
        nodes += int(d[D.D_CAB + D.DCAB * k + D.DC_SEG]) - 1
    if nodes != int(m[H_NODES]):
        say(m, MSG_LAYOUT, m[H_NODES], nodes, 0.0)
        return STATUS_ERROR
    if reg(m, R_LINEAR)[0] != 0.0 and orbit[0] != 0.0:
        say(m, MSG_LINEAR_ORBIT, orbit[0], 0.0, 0.0)
        return STATUS_ERROR
    P = reg(m, R_P)
    to_params(d, n, P)
    P[P_ORBIT_RATE], P[P_ORBIT_TILT], P[P_ORBIT_ANOMALY] = orbit[0], orbit[1], orbit[2]
    p, tensions, active, info = reg(m, R_EQ_P), reg(m, R_EQ_TENSION), reg(m, R_ACTIVE), reg(m, R_EQ_INFO)
    X, ts = reg(m, R_EQ_NODES), reg(m, R_EQ_TS)
    status = equilibrium(P, EQ_TOL, EQ_MAX_ITER, p, tensions, active, info)
    if nodes > 0 and (status == EQ_OK or status == EQ_OK_NOT_DESIGN_BRANCH):
        # the massless equilibrium of the lumped bodies is the heavy Newton's start (equilibrium._solve_heavy)
        heavy = heavy_equilibrium(P, EQ_TOL, EQ_MAX_ITER, p, X, ts, info, reg(m, R_HEAVY_WORK))
        if heavy == EQ_HEAVY_SLACK:
            say(m, MSG_HEAVY_SLACK, info[0], 0.0, 0.0)
            return STATUS_ERROR
        if heavy != EQ_OK:                # EQ_NOT_CONVERGED
            say(m, MSG_HEAVY_NOT_CONVERGED, info[0], info[2], 0.0)
            return STATUS_ERROR
        oc = chain_offset(P)
        at = 0
        for i in range(n):      # the tension at body 1's end and at body 2's: the end segments' (Equilibrium)
            M = int(P[oc + CH_CAB + CHC * i + CH_SEG])
            tensions[i] = ts[at]
            reg(m, R_EQ_TENSION_B)[i] = ts[at + M - 1]
            at += M
    if status == EQ_NO_EQUILIBRIUM:
        say(m, MSG_NO_EQUILIBRIUM, info[1], info[0], 0.0)
        return STATUS_ERROR
    if status != EQ_OK and status != EQ_OK_NOT_DESIGN_BRANCH:       # EQ_NOT_CONVERGED
        say(m, MSG_NOT_CONVERGED, info[0], info[1], EQ_TOL)
        return STATUS_ERROR
    result = STATUS_OK
    if status == EQ_OK_NOT_DESIGN_BRANCH:
        say(m, MSG_NOT_DESIGN_BRANCH, 0.0, 0.0, 0.0)
        result = STATUS_WARNING
    else:
        slack, first = 0, 0
        for i in range(n):
            if active[i] == 0.0:
                slack += 1
                first = i + 1 if first == 0 else first
        if slack > 0:
            say(m, MSG_SLACK, slack, first, 0.0)
            result = STATUS_WARNING
    dim = 9 + 3 * nodes
    Mm, Cm, Km, Bu, Bl = (reg2(m, R_M, dim), reg2(m, R_C, dim), reg2(m, R_K, dim), reg2(m, R_BU, 6),
                          reg2(m, R_BL, max(n, 1)))
    if nodes > 0:
        status = heavy_linear_model(P, p, X, ts, Mm, Cm, Km, Bu, Bl)
        if status == LIN_OK:
            status = heavy_tension_rows(P, p, X, ts, reg2(m, R_LIN_G, dim), reg(m, R_LIN_TE))
    else:
        status = linear_model(P, p, active, Mm, Cm, Km, Bu, Bl)
        if status == LIN_OK:
            status = tension_rows(P, p, active, reg2(m, R_LIN_G, 9), reg(m, R_LIN_TE))
    if status != LIN_OK:
        say(m, MSG_GIMBAL if status == LIN_GIMBAL else MSG_ZERO_LENGTH, 0.0, 0.0, 0.0)
        return STATUS_ERROR
    reg(m, R_EQ_SEPARATION)[0] = math.sqrt(p[3] * p[3] + p[4] * p[4] + p[5] * p[5])
    E = reg(m, R_E)
    AB = reg2(m, R_AB, 3)
    euler123(p[0], p[1], p[2], AB[0:3])
    euler123(p[6], p[7], p[8], AB[3:6])
    for i in range(3):
        for j in range(3):
            E[E_A + 3 * i + j], E[E_B + 3 * i + j] = AB[i, j], AB[3 + i, j]
        E[E_R + i] = p[3 + i]
    dq0, dqdot0, y = reg(m, R_DQ0), reg(m, R_DQDOT0), reg(m, R_Y)
    # the equilibrium's bows: the deflection outputs of the state at rest there
    ye, out = reg(m, R_Y_LINEAR), reg(m, R_OUT)
    zero = np.zeros(9)
    initial_state(P, p, zero, zero, ye, X)
    state_outputs(reg(m, R_ST)[ST_T], ye, P, E, out, AB.reshape((2, 3, 3)))
    for i in range(n):
        if nodes == 0:
            reg(m, R_EQ_TENSION_B)[i] = tensions[i]
        reg(m, R_EQ_DEFLECTION)[i] = out[OUT_TENSION + 2 * n + i]
    initial_state(P, p, dq0, dqdot0, y, X)
    scale = reg(m, R_SCALE)
    tolerance_scale(P, p, y, scale, X)
    if tol > 0.0:
        if tol != rtol and result == STATUS_OK:
            say(m, MSG_TOLERANCE, rtol, tol, 0.0)
            result = STATUS_WARNING
        rtol = tol
    # DOP853's error norm is an RMS over the state's components (see propagator.Propagator)
    rtol_eff = max(rtol / math.sqrt(y.size), 100 * 2.220446049250313e-16)
    reg(m, R_ATOL)[:] = rtol_eff * scale
    reg(m, R_RTOL_EFF)[0] = rtol_eff
    st = reg(m, R_ST)
    t0 = st[ST_T]
    st[:] = 0.0
    st[ST_T] = t0
    P[P_TREF] = t0
    applied = reg(m, R_APPLIED)
    applied[:] = np.nan                  # every input counts as changed: apply_inputs takes them all
    apply_inputs(m, True)
    x = reg(m, R_X)
    x[:] = 0.0
    x[:9], x[dim:dim + 9] = dq0, dqdot0
    reg(m, R_MAP_H)[0] = 0.0
    m[H_INITIALIZED] = 1.0
    fill_outputs(m)
    return result


def add_problem(problems, count, code, offset, value):
    """Append the problem (code, the field's block offset, its value) if there is room."""
    if count < problems.shape[0]:
        problems[count, 0], problems[count, 1], problems[count, 2] = code, offset, value
        problems[count, 3] = problems[count, 4] = 0.0
    return count + 1


def restart(st):
    """Drop the integrator's history, keeping its step size (Propagator.restart)."""
    st[ST_ALIVE] = st[ST_SPAN] = st[ST_GVALID] = 0.0


def apply_inputs(m, cuts):
    """The inputs in the block (T1, T2, winch rates and, if ``cuts``, the cuts) from the current
    time on, as Propagator.set_input takes them: a changed rate rebases l0 at the current time
    (so l0 stays continuous), a cut cable stays cut; the integrator restarts if anything changed.
    Returns whether it did."""
    n = int(m[H_N])
    u, applied, P, st = reg(m, R_INPUTS), reg(m, R_APPLIED), reg(m, R_P), reg(m, R_ST)
    t = st[ST_T]
    changed = False
    for i in range(6):
        if u[i] != applied[i]:
            P[P_T1 + i] = u[i]
            changed = True
    rates = False
    for k in range(n):
        if u[6 + k] != applied[6 + k]:
            rates = True
    cut = False
    for k in range(n):
        if cuts and u[6 + n + k] != 0.0 and P[P_CAB + CAB * k + C_ALIVE] != 0.0:
            cut = True
    if rates:
        for k in range(n):
            o = P_CAB + CAB * k
            P[o + C_L0] = P[o + C_L0] + P[o + C_L0DOT] * (t - P[P_TREF])
            P[o + C_L0DOT] = u[6 + k]
        P[P_TREF] = t
    if cut:
        for k in range(n):
            if u[6 + n + k] != 0.0:
                P[P_CAB + CAB * k + C_ALIVE] = 0.0
    if cuts:
        for k in range(n):       # a cut cable stays cut, and its input says so (False does not mend it)
            if P[P_CAB + CAB * k + C_ALIVE] == 0.0:
                u[6 + n + k] = 1.0
    if rates or cut:
        rtol = reg(m, R_RTOL)[0]
        tol = reg(m, R_TOL)[0]
        kt = max(tol if tol > 0.0 else rtol, 1e-13)
        kink_tol = reg(m, R_KINK_TOL)
        oc = chain_offset(P)
        j = 0
        for k in range(n):           # per segment, of the segment's l0 (Propagator._set_kink_tol)
            o = P_CAB + CAB * k
            M = int(P[oc + CH_CAB + CHC * k + CH_SEG])
            for _ in range(M):
                kink_tol[j] = kt * abs(P[o + C_L0] + P[o + C_L0DOT] * (t - P[P_TREF])) / M
                j += 1
        changed = True
    applied[:] = u
    if changed:
        restart(st)
        m[H_FRESH] = 0.0
    return changed


def reeled_in(m, t1):
    """The first cable whose winch reels it in to zero unstretched length by t1 (1-based; 0 if
    none), with the time it does (Propagator._check_lengths)."""
    n = int(m[H_N])
    P = reg(m, R_P)
    for k in range(n):
        o = P_CAB + CAB * k
        ending = not (P[o + C_L0] + P[o + C_L0DOT] * (t1 - P[P_TREF]) > 0.0)
        if P[o + C_ALIVE] != 0.0 and P[o + C_L0DOT] < 0.0 and ending:
            return k + 1, P[P_TREF] - P[o + C_L0] / P[o + C_L0DOT]
    return 0, 0.0


def do_step(m, t1):
    """Advance the instance from its time to t1 with the inputs in the block."""
    st = reg(m, R_ST)
    if reg(m, R_LINEAR)[0] != 0.0:
        return linear_step(m, t1)
    apply_inputs(m, True)
    k, t_zero = reeled_in(m, t1)
    if k > 0:
        P = reg(m, R_P)
        say(m, MSG_REELED_IN, k, t_zero, P[P_CAB + CAB * (k - 1) + C_L0DOT])
        return STATUS_DISCARD
    t_eval, y = reg(m, R_T_EVAL), reg(m, R_Y)
    s = y.size
    row = reg2(m, R_ROW, s)
    t_eval[0] = t1
    if st[ST_SPAN] != 0.0 and st[ST_SPAN_T0] < t1 <= st[ST_SPAN_T1]:
        # within the last step's dense output (communication steps shorter than the solver's):
        # the interpolant alone, as kernel.sample reads it, without the solver's other arrays
        dense_fill_loop(row, 0, 1, t_eval, st[ST_SPAN_T0], st[ST_SPAN_H], reg2(m, R_D, s))
        y[:] = row[0]
        st[ST_T] = t1
        m[H_FRESH] = 0.0
        return STATUS_OK
    P = reg(m, R_P)
    status = sample(t_eval, 0, row, y, st, reg(m, R_SOL), reg2(m, R_SV, s), reg2(m, R_KSTAGES, s),
                    reg2(m, R_D, s), reg2(m, R_G, max(reg(m, R_Z).size, 1)), reg(m, R_SUB),
                    reg2(m, R_SUBV, s), reg2(m, R_K2, s), reg2(m, R_WORK, s), reg(m, R_KINK_TOL),
                    reg(m, R_RTOL_EFF)[0], reg(m, R_ATOL), P, P[P_TO] != 0.0)[1]
    if status != OK:
        restart(st)
        say(m, MSG_FAIL_STEP if status == FAIL_STEP else MSG_FAIL_NONFINITE, st[ST_FAIL_T], 0.0, 0.0)
        return STATUS_DISCARD
    y[:] = row[0]
    st[ST_T] = t1
    m[H_FRESH] = 0.0
    return STATUS_OK


def linear_step(m, t1):
    """The linear model's exact step x <- Φ x + Γ u over h = t1 - t (the map recomputed when h
    changes), the inputs held (responses.linear_propagator)."""
    n = int(m[H_N])
    u, st, x = reg(m, R_INPUTS), reg(m, R_ST), reg(m, R_X)
    for k in range(2 * n):
        if u[6 + k] != 0.0:
            say(m, MSG_LINEAR_INPUTS, 0.0, 0.0, 0.0)
            return STATUS_ERROR
    h = t1 - st[ST_T]
    nx = x.size                           # 2 dim
    dim = nx // 2
    Phi, Gam = reg2(m, R_PHI, nx), reg2(m, R_GAM, 6)
    if reg(m, R_MAP_H)[0] != h:
        na = nx + 6
        status = linear_map(reg2(m, R_M, dim), reg2(m, R_C, dim), reg2(m, R_K, dim), reg2(m, R_BU, 6), h, Phi, Gam,
                            reg(m, R_LIN_WORK)[:MAP_WORK * na * na].reshape((MAP_WORK, na, na)))
        if status != LIN_OK:
            reg(m, R_MAP_H)[0] = 0.0
            say(m, MSG_LINEAR_MAP, h, 0.0, 0.0)
            return STATUS_DISCARD
        reg(m, R_MAP_H)[0] = h
    x_new = reg(m, R_DX)                 # room for the new x (dx is Model Exchange's only; 20 + 6 nodes > 2 dim)
    for i in range(nx):
        acc = 0.0
        for j in range(nx):
            acc += Phi[i, j] * x[j]
        for j in range(6):
            acc += Gam[i, j] * u[j]
        x_new[i] = acc
    x[:] = x_new[:nx]
    st[ST_T] = t1
    m[H_FRESH] = 0.0
    return STATUS_OK


def outputs(m):
    """The outputs of the current state into the block (before initialisation: of the start
    values, computed by a trial initialisation that leaves the instance uninitialised)."""
    if m[H_INITIALIZED] == 0.0:
        status = initialize(m)
        m[H_INITIALIZED] = 0.0
        return status
    fill_outputs(m)
    return STATUS_OK


def fill_outputs(m):
    st, P, out, inv = reg(m, R_ST), reg(m, R_P), reg(m, R_OUT), reg(m, R_INV)
    t = st[ST_T]
    if reg(m, R_LINEAR)[0] != 0.0:
        x, p, y, X = reg(m, R_X), reg(m, R_EQ_P), reg(m, R_Y_LINEAR), reg(m, R_EQ_NODES)
        dim = x.size // 2
        nodes = int(m[H_NODES])
        linear_outputs(t, x, P, reg(m, R_E), reg2(m, R_LIN_G, dim), reg(m, R_LIN_TE), out)
        initial_state(P, p, x[:9], x[dim:dim + 9], y, X)
        for j in range(3 * nodes):        # the nodes' deviations and rates (spin frame), q's tail
            y[NSTATE + j] += x[9 + j]
            y[NSTATE + 3 * nodes + j] = x[dim + 9 + j]
        invariants(t, y, P, inv)
    else:
        y = reg(m, R_Y)
        state_outputs(t, y, P, reg(m, R_E), out, reg(m, R_AB).reshape((2, 3, 3)))
        invariants(t, y, P, inv)
    # the Jacobi integral (the energy off orbit) and the inertial direction of H (docs/orbit.md)
    o, H0, H1, H2 = reg(m, R_ORBIT_OUT), inv[INV_H], inv[INV_H + 1], inv[INV_H + 2]
    o[0] = state_jacobi(t, y, P, inv[INV_ENERGY], H0, H1, H2)
    h = math.sqrt(H0 * H0 + H1 * H1 + H2 * H2)
    o[1], o[2], o[3] = (H0 / h, H1 / h, H2 / h) if h > 0.0 else (0.0, 0.0, 0.0)
    m[H_FRESH] = 1.0


def event_indicators(m):
    """Model Exchange's event indicators: each tension-only cable's gap l - l0 (its slack kink
    at 0; cut cables and two-sided designs have none and hold 1)."""
    z, P, st = reg(m, R_Z), reg(m, R_P), reg(m, R_ST)
    if P[P_TO] != 0.0:
        z[:] = gaps_numba(st[ST_T], reg(m, R_Y), P)
    else:
        z[:] = 1.0
