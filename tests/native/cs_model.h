/* A mock of the generated cs_model.h, for testing the FMI layer (fmu_src/native/fmi2.c) without
 * the compiled core: a damped two-mass oscillator (tests/native/mock_core.c), written to the
 * contract the generator follows (the same names, the same meaning).
 *
 *   m1 x1'' = -k1 x1 - c1 x1' - k2 (x1 - x2) - c2 (x1' - x2')
 *   m2 x2'' = -k2 (x2 - x1) - c2 (x2' - x1') + force
 *
 * the spring k2 and the dashpot c2 between the masses removed by the Boolean input `cut` at the
 * next event (ME) or step (CS); one event indicator, x1.
 *
 * With CS_MODEL_OFFSETS_ONLY defined, only the layout and the codes (for the mock core, which
 * uses no table).
 */
#ifndef CS_MODEL_H
#define CS_MODEL_H

#include <stdint.h>

#define CS_MODEL_NAME "mock2dof"
#define CS_GUID "{7a3c2e10-mock-4dof-8a1e-cablestation0}"

#define CS_N_STATES 4
#define CS_N_EVENT_INDICATORS 1
#define CS_MAX_PROBLEMS 64

#define CS_MEM_T 0
#define CS_MEM_TOL 1
#define CS_MEM_MSG 2
#define CS_MEM_MSG_ARGS 3          /* 6 doubles */
#define CS_MEM_NPROBLEMS 9
#define CS_MEM_PROBLEMS 10         /* CS_MAX_PROBLEMS rows of 5 */
#define CS_MEM_FRESH 330
#define CS_MEM_X 331               /* x1, x2, v1, v2 */
#define CS_MEM_DX 335
#define CS_MEM_Z 339
/* the mock's own fields */
#define MOCK_M1 340
#define MOCK_M2 341
#define MOCK_K1 342
#define MOCK_K2 343
#define MOCK_C1 344
#define MOCK_C2 345
#define MOCK_X1_0 346
#define MOCK_X2_0 347
#define MOCK_MAX_STEP 348
#define MOCK_FAULT 349             /* the operation at which the mock core "reaches Python" (0: none) */
#define MOCK_FORCE 350
#define MOCK_CUT 351
#define MOCK_OMEGA1 352
#define MOCK_ENERGY 353
#define MOCK_IS_CUT 354
#define MOCK_INITIALIZED 355
#define CS_MEM_SIZE 356

enum { CS_REAL = 0, CS_BOOLEAN = 1 };
enum { CS_OP_INITIALIZE = 1, CS_OP_OUTPUTS = 2, CS_OP_DO_STEP = 3, CS_OP_DERIVATIVES = 4, CS_OP_EVENT_INDICATORS = 5,
       CS_OP_EVENT_UPDATE = 6, CS_OP_ENTER_CONTINUOUS = 7 };
enum { CS_OK = 0, CS_WARNING = 1, CS_DISCARD = 2, CS_ERROR = 3, CS_STATES_CHANGED = 16 };
enum { MSG_POSITIVE = 0, MSG_NONNEGATIVE = 1, MSG_STEP_TOO_LONG = 2, MSG_CUT = 3, MSG_LARGE_FORCE = 4 };

int64_t cs_core(int64_t op, double *mem, double arg);

#ifndef CS_MODEL_OFFSETS_ONLY
typedef struct {
    unsigned int vr;
    int offset;
    char causality;
    char variability;
    const char *name;
} cs_variable;

static const cs_variable CS_REALS[] = {
    {0, MOCK_M1, 'p', 'f', "m1"},
    {1, MOCK_M2, 'p', 'f', "m2"},
    {2, MOCK_K1, 'p', 'f', "k1"},
    {3, MOCK_K2, 'p', 'f', "k2"},
    {4, MOCK_C1, 'p', 'f', "c1"},
    {5, MOCK_C2, 'p', 't', "c2"},
    {6, MOCK_X1_0, 'p', 'f', "x1_0"},
    {7, MOCK_X2_0, 'p', 'f', "x2_0"},
    {8, MOCK_MAX_STEP, 'p', 't', "max_step"},
    {9, MOCK_FAULT, 'p', 'f', "mock_fault"},
    {10, MOCK_FORCE, 'i', 'c', "force"},
    {11, MOCK_OMEGA1, 'c', 'f', "omega1"},
    {12, CS_MEM_X + 0, 'o', 'c', "x1"},
    {13, CS_MEM_X + 1, 'o', 'c', "x2"},
    {14, CS_MEM_X + 2, 'o', 'c', "v1"},
    {15, CS_MEM_X + 3, 'o', 'c', "v2"},
    {16, CS_MEM_DX + 0, 'l', 'c', "der(x1)"},
    {17, CS_MEM_DX + 1, 'l', 'c', "der(x2)"},
    {18, CS_MEM_DX + 2, 'l', 'c', "der(v1)"},
    {19, CS_MEM_DX + 3, 'l', 'c', "der(v2)"},
    {20, MOCK_ENERGY, 'o', 'c', "energy"},
};
static const int CS_N_REALS = sizeof CS_REALS / sizeof CS_REALS[0];

static const cs_variable CS_BOOLEANS[] = {
    {0, MOCK_CUT, 'i', 'd', "cut"},
    {1, MOCK_IS_CUT, 'o', 'd', "is_cut"},
};
static const int CS_N_BOOLEANS = sizeof CS_BOOLEANS / sizeof CS_BOOLEANS[0];

static const double CS_MEM_START[CS_MEM_SIZE] = {
    [CS_MEM_MSG] = -1.0,
    [CS_MEM_X + 0] = 1.0, [CS_MEM_X + 1] = -0.5,
    [MOCK_M1] = 1.0, [MOCK_M2] = 0.5, [MOCK_K1] = 4.0, [MOCK_K2] = 2.0, [MOCK_C1] = 0.1, [MOCK_C2] = 0.05,
    [MOCK_X1_0] = 1.0, [MOCK_X2_0] = -0.5, [MOCK_MAX_STEP] = 100.0,
};

/* the states' nominal values, as the generator may give them (without CS_NOMINALS: 1.0 each) */
static const double MOCK_NOMINALS[CS_N_STATES] = {1.0, 1.0, 2.0, 2.0};
#define CS_NOMINALS MOCK_NOMINALS

static const char *const CS_MESSAGES[] = {
    [MSG_POSITIVE] = "%s: must be > 0, got %g",
    [MSG_NONNEGATIVE] = "%s: must be >= 0, got %g",
    [MSG_STEP_TOO_LONG] = "a step of %g s is longer than max_step = %g s",
    [MSG_CUT] = "the coupling is cut at t = %.17g s",
    [MSG_LARGE_FORCE] = "%s = %g N is beyond the %d N the mock is meant for",
};

static const int CS_N_MESSAGES = sizeof CS_MESSAGES / sizeof CS_MESSAGES[0];

static const char *const CS_FIELD_NAMES[CS_MEM_SIZE] = {
    [MOCK_M1] = "m1", [MOCK_M2] = "m2", [MOCK_K1] = "k1", [MOCK_K2] = "k2", [MOCK_C1] = "c1", [MOCK_C2] = "c2",
    [MOCK_X1_0] = "x1_0", [MOCK_X2_0] = "x2_0", [MOCK_MAX_STEP] = "max_step", [MOCK_FAULT] = "mock_fault",
    [MOCK_FORCE] = "force",
};
#endif
#endif
