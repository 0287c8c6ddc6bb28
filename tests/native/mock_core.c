/* A mock of the compiled core for testing the FMI layer: the damped two-mass oscillator of
 * tests/native/cs_model.h, obeying the core's contract (one function, one block of doubles,
 * status codes and messages in mem, rollback on CS_DISCARD), and a mock of the shim's
 * per-thread fault flag. Its step is classical RK4 with sub-steps of at most 1 ms, so that
 * its results can be held to the exact solution exp(A t) x0.
 */
#define CS_MODEL_OFFSETS_ONLY
#include <math.h>
#include <string.h>

#include "cs_model.h"

#define SUBSTEP 1e-3

static _Thread_local int fault;

int cs_shim_fault(void) {
    int f = fault;
    fault = 0;
    return f;
}

/* dy = f(y) with y = (x1, x2, v1, v2), eq. in cs_model.h. */
static void rhs(const double *mem, const double *y, double *dy) {
    double coupled = mem[MOCK_IS_CUT] != 0.0 ? 0.0 : 1.0;
    double k2 = coupled * mem[MOCK_K2], c2 = coupled * mem[MOCK_C2];
    double f12 = k2 * (y[0] - y[1]) + c2 * (y[2] - y[3]);
    dy[0] = y[2];
    dy[1] = y[3];
    dy[2] = (-mem[MOCK_K1] * y[0] - mem[MOCK_C1] * y[2] - f12) / mem[MOCK_M1];
    dy[3] = (f12 + mem[MOCK_FORCE]) / mem[MOCK_M2];
}

static void outputs(double *mem) {
    const double *y = &mem[CS_MEM_X];
    double coupled = mem[MOCK_IS_CUT] != 0.0 ? 0.0 : 1.0, d = y[0] - y[1];
    rhs(mem, y, &mem[CS_MEM_DX]);
    mem[MOCK_ENERGY] = 0.5 * (mem[MOCK_M1] * y[2] * y[2] + mem[MOCK_M2] * y[3] * y[3] + mem[MOCK_K1] * y[0] * y[0] +
                              coupled * mem[MOCK_K2] * d * d);
    mem[CS_MEM_FRESH] = 1.0;
}

static void initial_state(double *mem) {
    mem[CS_MEM_X + 0] = mem[MOCK_X1_0];
    mem[CS_MEM_X + 1] = mem[MOCK_X2_0];
    mem[CS_MEM_X + 2] = 0.0;
    mem[CS_MEM_X + 3] = 0.0;
}

static void problem(double *mem, int code, int field) {
    int n = (int)mem[CS_MEM_NPROBLEMS];
    if (n < CS_MAX_PROBLEMS) {
        double *row = &mem[CS_MEM_PROBLEMS + 5 * n];
        row[0] = code, row[1] = field, row[2] = mem[field], row[3] = 0.0, row[4] = 0.0;
    }
    mem[CS_MEM_NPROBLEMS] = n + 1;
}

static int64_t initialize(double *mem) {
    static const int positive[] = {MOCK_M1, MOCK_M2, MOCK_MAX_STEP};
    static const int nonnegative[] = {MOCK_K1, MOCK_K2, MOCK_C1, MOCK_C2};
    mem[CS_MEM_NPROBLEMS] = 0;
    for (int i = 0; i < 3; i++)
        if (!(mem[positive[i]] > 0.0)) problem(mem, MSG_POSITIVE, positive[i]);
    for (int i = 0; i < 4; i++)
        if (!(mem[nonnegative[i]] >= 0.0)) problem(mem, MSG_NONNEGATIVE, nonnegative[i]);
    if (mem[CS_MEM_NPROBLEMS] > 0) return CS_ERROR;
    mem[MOCK_OMEGA1] = sqrt(mem[MOCK_K1] / mem[MOCK_M1]);
    mem[MOCK_IS_CUT] = mem[MOCK_CUT] != 0.0;
    initial_state(mem);
    mem[MOCK_INITIALIZED] = 1.0;
    outputs(mem);
    return CS_OK;
}

/* A cut asked for and not yet in effect takes effect now; 1 if it did (message left). */
static int apply_cut(double *mem) {
    if (mem[MOCK_CUT] == 0.0 || mem[MOCK_IS_CUT] != 0.0) return 0;
    mem[MOCK_IS_CUT] = 1.0;
    mem[CS_MEM_MSG] = MSG_CUT;
    mem[CS_MEM_MSG_ARGS] = mem[CS_MEM_T];
    return 1;
}

static int64_t do_step(double *mem, double t1) {
    double h = t1 - mem[CS_MEM_T];
    if (h > mem[MOCK_MAX_STEP]) {   /* refused before anything changes: the state stays */
        mem[CS_MEM_MSG] = MSG_STEP_TOO_LONG;
        mem[CS_MEM_MSG_ARGS] = h, mem[CS_MEM_MSG_ARGS + 1] = mem[MOCK_MAX_STEP];
        return CS_DISCARD;
    }
    apply_cut(mem);
    int64_t status = CS_OK;
    if (fabs(mem[MOCK_FORCE]) > 1e6) {   /* a warning naming a field: its offset first, then the numbers */
        mem[CS_MEM_MSG] = MSG_LARGE_FORCE;
        mem[CS_MEM_MSG_ARGS] = MOCK_FORCE, mem[CS_MEM_MSG_ARGS + 1] = mem[MOCK_FORCE], mem[CS_MEM_MSG_ARGS + 2] = 1e6;
        status = CS_WARNING;
    }
    long n = (long)ceil(h / SUBSTEP);
    double dt = h / (double)n, *y = &mem[CS_MEM_X];
    for (long s = 0; s < n; s++) {
        double k1[4], k2[4], k3[4], k4[4], u[4];
        rhs(mem, y, k1);
        for (int i = 0; i < 4; i++) u[i] = y[i] + 0.5 * dt * k1[i];
        rhs(mem, u, k2);
        for (int i = 0; i < 4; i++) u[i] = y[i] + 0.5 * dt * k2[i];
        rhs(mem, u, k3);
        for (int i = 0; i < 4; i++) u[i] = y[i] + dt * k3[i];
        rhs(mem, u, k4);
        for (int i = 0; i < 4; i++) y[i] += dt / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
    }
    mem[CS_MEM_T] = t1;
    outputs(mem);
    return status;
}

int64_t cs_core(int64_t op, double *mem, double arg) {
    if (mem[MOCK_FAULT] == (double)op) {   /* as the shim does when an exception path is reached */
        fault = 1;
        return CS_ERROR;
    }
    switch (op) {
    case CS_OP_INITIALIZE: return initialize(mem);
    case CS_OP_OUTPUTS:
        if (mem[MOCK_INITIALIZED] == 0.0) initial_state(mem);   /* before initialisation: from the start values */
        outputs(mem);
        return CS_OK;
    case CS_OP_DO_STEP: return do_step(mem, arg);
    case CS_OP_DERIVATIVES: rhs(mem, &mem[CS_MEM_X], &mem[CS_MEM_DX]); return CS_OK;
    case CS_OP_EVENT_INDICATORS: mem[CS_MEM_Z] = mem[CS_MEM_X]; return CS_OK;
    /* the mock reports the cut as a change of the states' values, so that the layer's path of
     * that flag is exercised (the host then re-reads states that are unchanged) */
    case CS_OP_EVENT_UPDATE: return apply_cut(mem) ? (CS_OK | CS_STATES_CHANGED) : CS_OK;
    case CS_OP_ENTER_CONTINUOUS: return CS_OK;
    default: return CS_ERROR;
    }
}
