/* The CableStation FMU's FMI 2.0 layer, for Co-Simulation and Model Exchange in one binary.
 *
 * It maps each FMI call onto one compiled core, `cs_core(op, mem, arg)`, and knows nothing of
 * physics: the model's data live in one flat block of doubles per instance (`mem`), laid out
 * by the generated header cs_model.h (offsets CS_MEM_*, the variable tables CS_REALS and
 * CS_BOOLEANS, the start block CS_MEM_START, the messages CS_MESSAGES and their number
 * CS_N_MESSAGES, the fields' names CS_FIELD_NAMES). No Python, no dlopen,
 * no threads: only libc and libm.
 *
 * The state machine is the one of FMI 2.0 (sections 3.2.3 and 4.2.4), written as the
 * Reference FMUs write it: a mask of the states in which each function may be called;
 * anything else logs "fmi2XXX: Illegal call sequence" and returns fmi2Error. Every fmi2Error
 * puts the instance in the error state, from which only fmi2Reset, fmi2FreeInstance,
 * fmi2SetFMUstate of a saved state, fmi2FreeFMUstate and the getters lead on.
 *
 * Departures from the standard's tables, each because a host needs it:
 * - fmi2GetReal and fmi2GetBoolean answer from instantiation on: OMSimulator reads outputs in
 *   initialisation mode, and the core computes them from the start values there.
 * - A failed step (core CS_DISCARD) returns fmi2Discard and leaves the instance in
 *   stepComplete at its last good time, so that the host may retry with a shorter step.
 * - A tolerance <= 0 in fmi2SetupExperiment (OMSimulator writes 0 into the SSP files it
 *   exports) is logged as a warning and taken as "not defined".
 * - A step of size 0 is accepted and does nothing.
 * - In continuousTimeMode a discrete input may be set; the core takes it at the next event
 *   (CS_OP_EVENT_UPDATE), as a cut does. fmpy sets every input, discrete ones too, at each
 *   evaluation of the event indicators, and at an event's time with the value before it.
 *   A tunable parameter may be set there only to the value it has.
 *
 * What the layer takes from the core, beyond the header's names:
 * - It sets mem[CS_MEM_MSG] = -1 before each call and, after it, logs CS_MESSAGES[code] if the
 *   core left a code there, under the category of the call's status. A message with a %s
 *   names a field: CS_MEM_MSG_ARGS[0] is that field's offset in mem, the numbers follow; one
 *   without takes its numbers from CS_MEM_MSG_ARGS[0]. A problem row (code, offset, v0, v1,
 *   v2) gives the field to %s and v0..v2 to the numbers. Conversions: %s, %d/%i, %e %f %g %a.
 * - It clears CS_MEM_FRESH when the host changes a value, the time or the states, and calls
 *   CS_OP_OUTPUTS before reading an output or a local while CS_MEM_FRESH is 0 (and before
 *   reading states or event indicators in initialisation mode), but never in the error state.
 * - After an fmi2DoStep the core accepts (CS_OK or CS_WARNING) it sets mem[CS_MEM_T] to the
 *   step's end, whatever the core left there.
 * - The states' nominal values are 1.0 unless the header defines the macro CS_NOMINALS as the
 *   name of an array of CS_N_STATES doubles.
 *
 * Every message reaches the host's logger with a category (a NULL category aborts
 * OMSimulator), '%' escaped, since hosts format the message; fmi2OK messages only while
 * logging is on. Instances share no mutable data, so each may live on its own thread.
 */
#include <math.h>
#include <stdarg.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "cs_model.h"
#include "fmi2Functions.h"

/* The longest communication step accepted [s]: one doStep's work must stay bounded (the core
 * bounds its own too); a host wanting more calls fmi2DoStep again. */
#define CS_MAX_STEP 1e7
/* fmi2DoStep's currentCommunicationPoint must be the instance's time to this relative tolerance. */
#define CS_TIME_RTOL 1e-9

extern int cs_shim_fault(void);

/* ------------------------------------------------------------------ states and masks */
enum {
    Instantiated = 1 << 0,
    InitializationMode = 1 << 1,
    EventMode = 1 << 2,
    ContinuousTimeMode = 1 << 3,
    StepComplete = 1 << 4,
    Terminated = 1 << 5,
    Error = 1 << 6,
    /* in a mask: the function belongs to one interface only */
    OnlyCS = 1 << 8,
    OnlyME = 1 << 9,
};
#define ANY_STATE (Instantiated | InitializationMode | EventMode | ContinuousTimeMode | StepComplete | Terminated | Error)
#define RUNNING (EventMode | ContinuousTimeMode | StepComplete)

#define MASK_fmi2SetDebugLogging ANY_STATE
#define MASK_fmi2SetupExperiment Instantiated
#define MASK_fmi2EnterInitializationMode Instantiated
#define MASK_fmi2ExitInitializationMode InitializationMode
#define MASK_fmi2Terminate RUNNING
#define MASK_fmi2Reset ANY_STATE
#define MASK_fmi2GetReal ANY_STATE
#define MASK_fmi2GetInteger ANY_STATE
#define MASK_fmi2GetBoolean ANY_STATE
#define MASK_fmi2GetString ANY_STATE
#define MASK_fmi2SetReal (Instantiated | InitializationMode | RUNNING)
#define MASK_fmi2SetInteger (Instantiated | InitializationMode | EventMode | StepComplete)
#define MASK_fmi2SetBoolean MASK_fmi2SetReal   /* discrete inputs in continuousTimeMode: see above */
#define MASK_fmi2SetString MASK_fmi2SetInteger
#define MASK_fmi2GetFMUstate (ANY_STATE & ~Error)
#define MASK_fmi2SetFMUstate ANY_STATE
#define MASK_fmi2FreeFMUstate ANY_STATE
#define MASK_fmi2SerializedFMUstateSize (ANY_STATE & ~Error)
#define MASK_fmi2SerializeFMUstate (ANY_STATE & ~Error)
#define MASK_fmi2DeSerializeFMUstate (ANY_STATE & ~Error)
#define MASK_fmi2GetDirectionalDerivative (InitializationMode | RUNNING | Terminated | Error)
/* Model Exchange */
#define MASK_fmi2EnterEventMode (OnlyME | EventMode | ContinuousTimeMode)
#define MASK_fmi2NewDiscreteStates (OnlyME | EventMode)
#define MASK_fmi2EnterContinuousTimeMode (OnlyME | EventMode)
#define MASK_fmi2CompletedIntegratorStep (OnlyME | ContinuousTimeMode)
#define MASK_fmi2SetTime (OnlyME | EventMode | ContinuousTimeMode)
#define MASK_fmi2SetContinuousStates (OnlyME | ContinuousTimeMode)
#define MASK_fmi2GetEventIndicators (OnlyME | InitializationMode | EventMode | ContinuousTimeMode | Terminated | Error)
#define MASK_fmi2GetContinuousStates MASK_fmi2GetEventIndicators
#define MASK_fmi2GetDerivatives (OnlyME | EventMode | ContinuousTimeMode | Terminated | Error)
#define MASK_fmi2GetNominalsOfContinuousStates (OnlyME | Instantiated | EventMode | ContinuousTimeMode | Terminated | Error)
/* Co-Simulation */
#define MASK_fmi2SetRealInputDerivatives (OnlyCS | Instantiated | InitializationMode | StepComplete)
#define MASK_fmi2GetRealOutputDerivatives (OnlyCS | StepComplete | Terminated | Error)
#define MASK_fmi2DoStep (OnlyCS | StepComplete)
#define MASK_fmi2CancelStep (OnlyCS | StepComplete)
#define MASK_fmi2GetStatus (OnlyCS | StepComplete | Terminated | Error)
#define MASK_fmi2GetRealStatus MASK_fmi2GetStatus
#define MASK_fmi2GetIntegerStatus MASK_fmi2GetStatus
#define MASK_fmi2GetBooleanStatus MASK_fmi2GetStatus
#define MASK_fmi2GetStringStatus MASK_fmi2GetStatus

static const char *state_name(int state) {
    switch (state) {
    case Instantiated: return "instantiated";
    case InitializationMode: return "initializationMode";
    case EventMode: return "eventMode";
    case ContinuousTimeMode: return "continuousTimeMode";
    case StepComplete: return "stepComplete";
    case Terminated: return "terminated";
    case Error: return "error";
    default: return "unknown";
    }
}

/* ------------------------------------------------------------------ the instance */
typedef struct SavedState {
    struct SavedState *next;
    int state;             /* the layer's state when saved */
    double mem[CS_MEM_SIZE];
} SavedState;

typedef struct {
    fmi2CallbackFunctions cb;
    char *name;
    fmi2Type type;
    int state;
    int logging_on;
    unsigned categories;   /* bit i: CATEGORIES[i] enabled */
    SavedState *saved;     /* the FMU states this instance handed out and not yet freed */
    double mem[CS_MEM_SIZE];
} Instance;

static const char *const CATEGORIES[] = {"logStatusWarning", "logStatusDiscard", "logStatusError",
                                         "logStatusFatal", "logAll"};
#define NCATEGORIES (sizeof CATEGORIES / sizeof CATEGORIES[0])
static const char *const STATUS_CATEGORY[] = {"logAll", "logStatusWarning", "logStatusDiscard", "logStatusError",
                                              "logStatusFatal"};


static int category_index(const char *name) {
    for (size_t i = 0; i < NCATEGORIES; i++)
        if (name && strcmp(name, CATEGORIES[i]) == 0) return (int)i;
    return -1;
}

/* ------------------------------------------------------------------ logging */
/* Passes a message to the host's logger under the category of its status. Warnings and worse
 * always go; fmi2OK messages only with logging on and "logAll" enabled. The text is passed as
 * the format, '%' escaped, so hosts that format it and hosts that do not show the same. */
static void vlog(const fmi2CallbackFunctions *cb, const char *name, int logging_on, unsigned categories,
                 fmi2Status status, const char *fmt, va_list ap) {
    if (!cb || !cb->logger) return;
    if (status < fmi2OK || status > fmi2Fatal) status = fmi2Error;
    const char *category = STATUS_CATEGORY[status];
    if (status == fmi2OK && !(logging_on && (categories & (1u << category_index(category))))) return;
    char msg[2048], escaped[4096];
    vsnprintf(msg, sizeof msg, fmt, ap);
    size_t j = 0;
    for (const char *p = msg; *p && j + 2 < sizeof escaped; p++) {
        escaped[j++] = *p;
        if (*p == '%') escaped[j++] = '%';
    }
    escaped[j] = '\0';
    cb->logger(cb->componentEnvironment, name ? name : "", status, category, escaped);
}

static void logf_(const Instance *c, fmi2Status status, const char *fmt, ...) {
    va_list ap;
    va_start(ap, fmt);
    vlog(&c->cb, c->name, c->logging_on, c->categories, status, fmt, ap);
    va_end(ap);
}

/* Logs an error and puts the instance in the error state; returns fmi2Error. */
static fmi2Status fail(Instance *c, const char *fmt, ...) {
    va_list ap;
    va_start(ap, fmt);
    vlog(&c->cb, c->name, c->logging_on, c->categories, fmi2Error, fmt, ap);
    va_end(ap);
    c->state = Error;
    return fmi2Error;
}

static const char *field_name(double offset) {
    if (!(offset >= 0.0 && offset < (double)CS_MEM_SIZE)) return "?";
    const char *name = CS_FIELD_NAMES[(int)offset];
    return name ? name : "?";
}

/* Formats one of the core's messages: each %s prints the name of the field at offset `field`
 * in mem (CS_FIELD_NAMES), and each other conversion takes the next of nums: %d and %i as an
 * integer, %e %f %g %a (with flags, width and precision) as a double. Anything else, and a
 * conversion beyond the numbers, is copied as it stands, so no format can misread memory. */
static void format_message(char *out, size_t size, const char *fmt, double field, const double *nums, int nnums) {
    size_t j = 0;
    int k = 0;
    out[0] = '\0';
    for (const char *p = fmt; *p && j + 1 < size;) {
        if (p[0] == '%' && p[1] == '%') {
            out[j++] = '%';
            p += 2;
            continue;
        }
        if (*p != '%') {
            out[j++] = *p++;
            continue;
        }
        const char *q = p + 1;
        while (*q && strchr("-+ #0", *q)) q++;
        while (*q >= '0' && *q <= '9') q++;
        if (*q == '.')
            for (q++; *q >= '0' && *q <= '9'; q++) {}
        char conv = *q;
        size_t len = (size_t)(q - p) + 1;
        char spec[32];
        int n = -1;
        if (conv && len + 2 < sizeof spec && strchr("sdieEfFgGaA", conv) && (conv == 's' || k < nnums)) {
            memcpy(spec, p, len - 1);
            double v = conv == 's' ? 0.0 : nums[k++];
            if (conv == 's') {
                spec[len - 1] = 's', spec[len] = '\0';
                n = snprintf(out + j, size - j, spec, field_name(field));
            } else if ((conv == 'd' || conv == 'i') && isfinite(v) && fabs(v) < 9e18) {
                spec[len - 1] = 'l', spec[len] = 'l', spec[len + 1] = conv, spec[len + 2] = '\0';
                n = snprintf(out + j, size - j, spec, (long long)v);
            } else {
                spec[len - 1] = (conv == 'd' || conv == 'i') ? 'g' : conv, spec[len] = '\0';
                n = snprintf(out + j, size - j, spec, v);
            }
        }
        if (n < 0) {   /* not a conversion we take: copied as it stands */
            out[j++] = *p++;
            continue;
        }
        j += (size_t)n < size - j ? (size_t)n : size - j - 1;
        p = q + 1;
    }
    out[j] = '\0';
}

/* 1 if fmt names a field (has a %s conversion). */
static int names_field(const char *fmt) {
    for (const char *p = strchr(fmt, '%'); p; p = strchr(p, '%')) {
        if (p[1] == '%') {
            p += 2;
            continue;
        }
        const char *q = p + 1 + strspn(p + 1, "-+ #0123456789.");
        if (*q == 's') return 1;
        p = *q ? q + 1 : q;
    }
    return 0;
}

/* Logs the message the core left in mem (CS_MEM_MSG, CS_MEM_MSG_ARGS) under `status`, if any;
 * 1 if there was one. */
static int log_core_message(Instance *c, const char *fn, fmi2Status status) {
    double code = c->mem[CS_MEM_MSG];
    c->mem[CS_MEM_MSG] = -1.0;
    if (!(code >= 0.0)) return 0;
    if (code >= (double)CS_N_MESSAGES) {
        logf_(c, status, "%s: the core left message %g, which the model's %d messages do not have", fn, code,
              CS_N_MESSAGES);
        return 1;
    }
    /* a message that names a field has its offset first among the arguments */
    const char *fmt = CS_MESSAGES[(int)code];
    const double *args = &c->mem[CS_MEM_MSG_ARGS];
    int field = names_field(fmt);
    char text[1024];
    format_message(text, sizeof text, fmt, field ? args[0] : -1.0, args + field, 6 - field);
    logf_(c, status, "%s: %s", fn, text);
    return 1;
}

/* ------------------------------------------------------------------ calling the core */
static const char *op_name(int64_t op) {
    switch (op) {
    case CS_OP_INITIALIZE: return "initialize";
    case CS_OP_OUTPUTS: return "outputs";
    case CS_OP_DO_STEP: return "do_step";
    case CS_OP_DERIVATIVES: return "derivatives";
    case CS_OP_EVENT_INDICATORS: return "event_indicators";
    case CS_OP_EVENT_UPDATE: return "event_update";
    case CS_OP_ENTER_CONTINUOUS: return "enter_continuous";
    default: return "unknown operation";
    }
}

/* One call of the core, with its message logged and its status mapped onto fmi2Status;
 * `flags` (if not NULL) receives the bits above the status (CS_STATES_CHANGED). A fault of the
 * compiled core, an unknown code, and fmi2Discard where `fn` may not return it are fmi2Error
 * and put the instance in the error state. */
static fmi2Status core(Instance *c, const char *fn, int64_t op, double arg, int discard_allowed, int64_t *flags) {
    c->mem[CS_MEM_MSG] = -1.0;
    int64_t r = cs_core(op, c->mem, arg);
    if (cs_shim_fault()) {
        log_core_message(c, fn, fmi2Error);
        return fail(c, "%s: internal error in the compiled core (%s)", fn, op_name(op));
    }
    int64_t code = r < 0 ? -1 : (r & 15);
    if (flags) *flags = r < 0 ? 0 : (r & ~(int64_t)15);
    if (code < CS_OK || code > CS_ERROR) {
        log_core_message(c, fn, fmi2Error);
        return fail(c, "%s: the core's %s returned the unknown code %lld", fn, op_name(op), (long long)r);
    }
    fmi2Status status = (fmi2Status)code;
    if (status == fmi2Discard && !discard_allowed) status = fmi2Error;
    int explained = op == CS_OP_INITIALIZE && c->mem[CS_MEM_NPROBLEMS] > 0.0;   /* logged by the caller */
    if (!log_core_message(c, fn, status) && status >= fmi2Discard && !explained)
        logf_(c, status, "%s: the core's %s failed (status %lld) and gave no reason", fn, op_name(op), (long long)r);
    if (status == fmi2Error) c->state = Error;
    return status;
}

/* The outputs of the current state in mem, computed if they are not (CS_MEM_FRESH). In the
 * error state mem is shown as it is: the core is not called on an instance that failed. */
static fmi2Status refresh_outputs(Instance *c, const char *fn) {
    if (c->mem[CS_MEM_FRESH] != 0.0 || c->state == Error) return fmi2OK;
    return core(c, fn, CS_OP_OUTPUTS, c->mem[CS_MEM_T], c->type == fmi2ModelExchange, NULL);
}

/* ------------------------------------------------------------------ argument and state checks */
static int allowed(Instance *c, int mask, const char *fn) {
    if (!c) return 0;
    if ((mask & OnlyCS) && c->type != fmi2CoSimulation) {
        fail(c, "%s: Illegal call sequence: a Model Exchange instance has no %s", fn, fn);
        return 0;
    }
    if ((mask & OnlyME) && c->type != fmi2ModelExchange) {
        fail(c, "%s: Illegal call sequence: a Co-Simulation instance has no %s", fn, fn);
        return 0;
    }
    if (!(c->state & mask)) {
        char states[256] = "";
        for (int s = Instantiated; s <= Error; s <<= 1)
            if (mask & s) {
                if (*states) strcat(states, ", ");
                strcat(states, state_name(s));
            }
        fail(c, "%s: Illegal call sequence: called in state %s, allowed in %s", fn, state_name(c->state), states);
        return 0;
    }
    return 1;
}

#define BEGIN(fn)                                            \
    Instance *c = (Instance *)component;                     \
    if (!allowed(c, MASK_##fn, #fn)) return fmi2Error;       \
    const char *const FN = #fn;                              \
    (void)FN

#define NOT_NULL(p)                                                     \
    do {                                                                \
        if (!(p)) return fail(c, "%s: argument %s is NULL", FN, #p);    \
    } while (0)

/* ------------------------------------------------------------------ FMI 2.0 common functions */
const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Status fmi2SetDebugLogging(fmi2Component component, fmi2Boolean loggingOn, size_t nCategories,
                               const fmi2String categories[]) {
    BEGIN(fmi2SetDebugLogging);
    unsigned mask = nCategories ? 0u : (1u << NCATEGORIES) - 1;
    if (nCategories) NOT_NULL(categories);
    for (size_t i = 0; i < nCategories; i++) {
        int k = category_index(categories[i]);
        if (k < 0) return fail(c, "%s: unknown log category %s", FN, categories[i] ? categories[i] : "(NULL)");
        mask |= 1u << k;
    }
    c->logging_on = loggingOn != fmi2False;
    c->categories = mask;
    return fmi2OK;
}

static void log_early(const fmi2CallbackFunctions *cb, const char *name, const char *fmt, ...) {
    va_list ap;
    va_start(ap, fmt);
    vlog(cb, name, 0, 0, fmi2Error, fmt, ap);
    va_end(ap);
}

static void start_block(Instance *c) {
    memcpy(c->mem, CS_MEM_START, sizeof c->mem);
    c->mem[CS_MEM_MSG] = -1.0;
    c->state = Instantiated;
}

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation, const fmi2CallbackFunctions *functions,
                              fmi2Boolean visible, fmi2Boolean loggingOn) {
    (void)fmuResourceLocation, (void)visible;   /* the model carries no resources */
    if (!functions || !functions->logger) return NULL;
    const char *name = instanceName ? instanceName : "";
    if (fmuType != fmi2CoSimulation && fmuType != fmi2ModelExchange) {
        log_early(functions, name, "fmi2Instantiate: fmuType %d is neither fmi2ModelExchange nor fmi2CoSimulation",
                  (int)fmuType);
        return NULL;
    }
    if (!fmuGUID || strcmp(fmuGUID, CS_GUID) != 0) {
        log_early(functions, name, "fmi2Instantiate: GUID %s does not match this FMU's %s",
                  fmuGUID ? fmuGUID : "(NULL)", CS_GUID);
        return NULL;
    }
    Instance *c = calloc(1, sizeof *c);
    char *copy = malloc(strlen(name) + 1);
    if (!c || !copy) {
        free(c), free(copy);
        log_early(functions, name, "fmi2Instantiate: out of memory for an instance of %zu bytes", sizeof *c);
        return NULL;
    }
    c->cb = *functions;
    c->name = strcpy(copy, name);
    c->type = fmuType;
    c->logging_on = loggingOn != fmi2False;
    c->categories = (1u << NCATEGORIES) - 1;
    start_block(c);
    return c;
}

void fmi2FreeInstance(fmi2Component component) {
    Instance *c = (Instance *)component;
    if (!c) return;
    for (SavedState *s = c->saved, *next; s; s = next) next = s->next, free(s);
    free(c->name);
    free(c);
}

fmi2Status fmi2SetupExperiment(fmi2Component component, fmi2Boolean toleranceDefined, fmi2Real tolerance,
                               fmi2Real startTime, fmi2Boolean stopTimeDefined, fmi2Real stopTime) {
    BEGIN(fmi2SetupExperiment);
    if (!isfinite(startTime)) return fail(c, "%s: startTime must be finite, got %g", FN, startTime);
    if (stopTimeDefined && !(stopTime >= startTime))
        return fail(c, "%s: stopTime must be >= startTime %g, got %g", FN, startTime, stopTime);
    double tol = 0.0;   /* 0: not defined, the core uses its own */
    if (toleranceDefined) {
        if (isfinite(tolerance) && tolerance > 0.0)
            tol = tolerance;
        else
            logf_(c, fmi2Warning, "%s: tolerance %g is not > 0: taken as not defined, the model's own is used", FN,
                  tolerance);
    }
    c->mem[CS_MEM_TOL] = tol;
    c->mem[CS_MEM_T] = startTime;
    c->mem[CS_MEM_FRESH] = 0.0;
    return fmi2OK;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component component) {
    BEGIN(fmi2EnterInitializationMode);
    c->state = InitializationMode;
    return fmi2OK;
}

fmi2Status fmi2ExitInitializationMode(fmi2Component component) {
    BEGIN(fmi2ExitInitializationMode);
    c->mem[CS_MEM_NPROBLEMS] = 0.0;
    fmi2Status status = core(c, FN, CS_OP_INITIALIZE, c->mem[CS_MEM_T], 0, NULL);
    double n = c->mem[CS_MEM_NPROBLEMS];
    if (n > 0.0) {
        int count = n < CS_MAX_PROBLEMS ? (int)n : CS_MAX_PROBLEMS;
        for (int i = 0; i < count; i++) {
            const double *row = &c->mem[CS_MEM_PROBLEMS + 5 * i];
            char text[1024];
            if (row[0] >= 0.0 && row[0] < (double)CS_N_MESSAGES)
                format_message(text, sizeof text, CS_MESSAGES[(int)row[0]], row[1], row + 2, 3);
            else
                snprintf(text, sizeof text, "%s: problem %g (no such message)", field_name(row[1]), row[0]);
            logf_(c, fmi2Error, "%s: initialisation failed: %s: %s", FN, CS_MODEL_NAME, text);
        }
        if (n > CS_MAX_PROBLEMS)
            logf_(c, fmi2Error, "%s: initialisation failed: %s: and %g more problems", FN, CS_MODEL_NAME,
                  n - CS_MAX_PROBLEMS);
        c->state = Error;
        return fmi2Error;
    }
    if (status >= fmi2Discard) return fail(c, "%s: initialisation failed", FN);
    c->state = c->type == fmi2ModelExchange ? EventMode : StepComplete;
    return status;
}

fmi2Status fmi2Terminate(fmi2Component component) {
    BEGIN(fmi2Terminate);
    c->state = Terminated;
    return fmi2OK;
}

fmi2Status fmi2Reset(fmi2Component component) {
    BEGIN(fmi2Reset);
    start_block(c);
    return fmi2OK;
}

/* ------------------------------------------------------------------ variables */
/* The variable with reference vr in `table`, or NULL (logged, error state). */
static const cs_variable *lookup(Instance *c, const char *fn, const char *type, const cs_variable *table, int n,
                                 fmi2ValueReference vr) {
    if (vr < (fmi2ValueReference)n && table[vr].vr == vr) return &table[vr];
    fail(c, "%s: unknown value reference %u (the %s variables are 0..%d)", fn, vr, type, n - 1);
    return NULL;
}

static int needs_outputs(const cs_variable *v) { return v->causality == 'o' || v->causality == 'l'; }

static fmi2Status get_values(Instance *c, const char *fn, const char *type, const cs_variable *table, int n,
                             const fmi2ValueReference vr[], size_t nvr, double out[]) {
    for (size_t i = 0; i < nvr; i++) {
        const cs_variable *v = lookup(c, fn, type, table, n, vr[i]);
        if (!v) return fmi2Error;
        if (needs_outputs(v)) {
            fmi2Status s = refresh_outputs(c, fn);
            if (s > fmi2Warning) return s;
        }
        out[i] = c->mem[v->offset];
    }
    return fmi2OK;
}

fmi2Status fmi2GetReal(fmi2Component component, const fmi2ValueReference vr[], size_t nvr, fmi2Real value[]) {
    BEGIN(fmi2GetReal);
    if (nvr == 0) return fmi2OK;
    NOT_NULL(vr);
    NOT_NULL(value);
    return get_values(c, FN, "Real", CS_REALS, CS_N_REALS, vr, nvr, value);
}

fmi2Status fmi2GetBoolean(fmi2Component component, const fmi2ValueReference vr[], size_t nvr, fmi2Boolean value[]) {
    BEGIN(fmi2GetBoolean);
    if (nvr == 0) return fmi2OK;
    NOT_NULL(vr);
    NOT_NULL(value);
    for (size_t i = 0; i < nvr; i++) {
        double v;
        fmi2Status s = get_values(c, FN, "Boolean", CS_BOOLEANS, CS_N_BOOLEANS, &vr[i], 1, &v);
        if (s > fmi2Warning) return s;
        value[i] = v != 0.0 ? fmi2True : fmi2False;
    }
    return fmi2OK;
}

static fmi2Status no_variables(Instance *c, const char *fn, const char *type, const fmi2ValueReference vr[],
                               size_t nvr) {
    if (nvr == 0) return fmi2OK;
    if (!vr) return fail(c, "%s: argument vr is NULL", fn);
    return fail(c, "%s: unknown value reference %u (this model has no %s variables)", fn, vr[0], type);
}

fmi2Status fmi2GetInteger(fmi2Component component, const fmi2ValueReference vr[], size_t nvr, fmi2Integer value[]) {
    BEGIN(fmi2GetInteger);
    (void)value;
    return no_variables(c, FN, "Integer", vr, nvr);
}

fmi2Status fmi2GetString(fmi2Component component, const fmi2ValueReference vr[], size_t nvr, fmi2String value[]) {
    BEGIN(fmi2GetString);
    (void)value;
    return no_variables(c, FN, "String", vr, nvr);
}

/* Why variable v cannot take `value` now (NULL: it can); *write is 0 when the value is the one
 * it has and nothing needs doing. */
static const char *refusal(const Instance *c, const cs_variable *v, double value, int *write) {
    *write = 1;
    switch (v->causality) {
    case 'o': return "an output cannot be set";
    case 'c': return "a calculated parameter cannot be set";
    case 'l': return "a local variable cannot be set";
    case 'p':
    case 'i': break;
    default: return "the variable's causality is unknown";
    }
    if (!isfinite(value)) return "must be finite";
    int before_end = c->state & (Instantiated | InitializationMode);
    if (v->causality == 'p' && v->variability == 'f' && !before_end) {
        *write = 0;
        return value == c->mem[v->offset] ? NULL : "a fixed parameter cannot be changed after initialisation";
    }
    if (c->state == ContinuousTimeMode && v->causality == 'p') {
        *write = 0;
        return value == c->mem[v->offset] ? NULL : "a tunable parameter can only be changed in event mode";
    }
    return NULL;
}

/* Checks every value, then writes them all (nothing is written if one is refused). */
static fmi2Status set_values(Instance *c, const char *fn, const char *type, const cs_variable *table, int n,
                             const fmi2ValueReference vr[], size_t nvr, const double values[]) {
    for (size_t i = 0; i < nvr; i++) {
        const cs_variable *v = lookup(c, fn, type, table, n, vr[i]);
        if (!v) return fmi2Error;
        int write;
        const char *why = refusal(c, v, values[i], &write);
        if (why) return fail(c, "%s: %s = %.17g: %s", fn, v->name, values[i], why);
    }
    for (size_t i = 0; i < nvr; i++) {
        const cs_variable *v = &table[vr[i]];
        if (c->mem[v->offset] != values[i]) {
            c->mem[v->offset] = values[i];
            c->mem[CS_MEM_FRESH] = 0.0;
        }
    }
    return fmi2OK;
}

fmi2Status fmi2SetReal(fmi2Component component, const fmi2ValueReference vr[], size_t nvr, const fmi2Real value[]) {
    BEGIN(fmi2SetReal);
    if (nvr == 0) return fmi2OK;
    NOT_NULL(vr);
    NOT_NULL(value);
    return set_values(c, FN, "Real", CS_REALS, CS_N_REALS, vr, nvr, value);
}

fmi2Status fmi2SetBoolean(fmi2Component component, const fmi2ValueReference vr[], size_t nvr,
                          const fmi2Boolean value[]) {
    BEGIN(fmi2SetBoolean);
    if (nvr == 0) return fmi2OK;
    NOT_NULL(vr);
    NOT_NULL(value);
    for (size_t i = 0; i < nvr; i++) {   /* one at a time: the host's array needs no copy */
        double v = value[i] != fmi2False ? 1.0 : 0.0;
        fmi2Status s = set_values(c, FN, "Boolean", CS_BOOLEANS, CS_N_BOOLEANS, &vr[i], 1, &v);
        if (s != fmi2OK) return s;
    }
    return fmi2OK;
}

fmi2Status fmi2SetInteger(fmi2Component component, const fmi2ValueReference vr[], size_t nvr,
                          const fmi2Integer value[]) {
    BEGIN(fmi2SetInteger);
    (void)value;
    return no_variables(c, FN, "Integer", vr, nvr);
}

fmi2Status fmi2SetString(fmi2Component component, const fmi2ValueReference vr[], size_t nvr, const fmi2String value[]) {
    BEGIN(fmi2SetString);
    (void)value;
    return no_variables(c, FN, "String", vr, nvr);
}

/* ------------------------------------------------------------------ FMU states */
/* A state is a copy of mem and of the layer's state, held in the instance's list of states it
 * handed out, so that a pointer the instance never gave is refused instead of followed. */
static SavedState **find_saved(Instance *c, const void *state) {
    for (SavedState **p = &c->saved; *p; p = &(*p)->next)
        if (*p == state) return p;
    return NULL;
}

/* The state *state names if it is one of c's (reused, as FMI 2.0 allows), else a new one. */
static SavedState *state_for(Instance *c, fmi2FMUstate *state) {
    SavedState **p = *state ? find_saved(c, *state) : NULL;
    if (p) return *p;
    SavedState *s = malloc(sizeof *s);
    if (!s) return NULL;
    s->next = c->saved;
    c->saved = s;
    *state = s;
    return s;
}

fmi2Status fmi2GetFMUstate(fmi2Component component, fmi2FMUstate *state) {
    BEGIN(fmi2GetFMUstate);
    NOT_NULL(state);
    SavedState *s = state_for(c, state);
    if (!s) return fail(c, "%s: out of memory for a state of %zu bytes", FN, sizeof *s);
    memcpy(s->mem, c->mem, sizeof s->mem);
    s->state = c->state;
    return fmi2OK;
}

fmi2Status fmi2SetFMUstate(fmi2Component component, fmi2FMUstate state) {
    BEGIN(fmi2SetFMUstate);
    NOT_NULL(state);
    SavedState **p = find_saved(c, state);
    if (!p) return fail(c, "%s: %p is not a state of this instance (or it was freed)", FN, state);
    memcpy(c->mem, (*p)->mem, sizeof c->mem);
    c->state = (*p)->state;
    return fmi2OK;
}

fmi2Status fmi2FreeFMUstate(fmi2Component component, fmi2FMUstate *state) {
    BEGIN(fmi2FreeFMUstate);
    NOT_NULL(state);
    if (!*state) return fmi2OK;   /* freed already: FMI 2.0 sets *state to NULL */
    SavedState **p = find_saved(c, *state);
    if (!p) return fail(c, "%s: %p is not a state of this instance (or it was freed)", FN, *state);
    SavedState *s = *p;
    *p = s->next;
    free(s);
    *state = NULL;
    return fmi2OK;
}

/* The serialised state, little-endian: "CSFMU\0\0\0", version, the layer's state, the fmuType,
 * 0, the total size, CS_MEM_SIZE and the hash of CS_GUID, then mem (the doubles' bits), then
 * the FNV-1a hash of all the bytes before it. */
enum { SER_VERSION = 1, SER_HEADER = 48, SER_SIZE = SER_HEADER + 8 * CS_MEM_SIZE + 8 };
static const char SER_MAGIC[8] = {'C', 'S', 'F', 'M', 'U', 0, 0, 0};

static uint64_t fnv1a(const unsigned char *p, size_t n) {
    uint64_t h = 14695981039346656037ULL;
    for (size_t i = 0; i < n; i++) h = (h ^ p[i]) * 1099511628211ULL;
    return h;
}

static void put64(unsigned char *p, uint64_t v) {
    for (int i = 0; i < 8; i++) p[i] = (unsigned char)(v >> (8 * i));
}

static uint64_t get64(const unsigned char *p) {
    uint64_t v = 0;
    for (int i = 7; i >= 0; i--) v = (v << 8) | p[i];
    return v;
}

static void put32(unsigned char *p, uint32_t v) {
    for (int i = 0; i < 4; i++) p[i] = (unsigned char)(v >> (8 * i));
}

static uint32_t get32(const unsigned char *p) { return (uint32_t)p[0] | (uint32_t)p[1] << 8 | (uint32_t)p[2] << 16 | (uint32_t)p[3] << 24; }

static uint64_t guid_hash(void) { return fnv1a((const unsigned char *)CS_GUID, strlen(CS_GUID)); }

fmi2Status fmi2SerializedFMUstateSize(fmi2Component component, fmi2FMUstate state, size_t *size) {
    BEGIN(fmi2SerializedFMUstateSize);
    NOT_NULL(state);
    NOT_NULL(size);
    if (!find_saved(c, state)) return fail(c, "%s: %p is not a state of this instance (or it was freed)", FN, state);
    *size = SER_SIZE;
    return fmi2OK;
}

fmi2Status fmi2SerializeFMUstate(fmi2Component component, fmi2FMUstate state, fmi2Byte serializedState[],
                                 size_t size) {
    BEGIN(fmi2SerializeFMUstate);
    NOT_NULL(state);
    NOT_NULL(serializedState);
    SavedState **p = find_saved(c, state);
    if (!p) return fail(c, "%s: %p is not a state of this instance (or it was freed)", FN, state);
    if (size < SER_SIZE) return fail(c, "%s: the state takes %d bytes, %zu given", FN, SER_SIZE, size);
    unsigned char *b = (unsigned char *)serializedState;
    memcpy(b, SER_MAGIC, 8);
    put32(b + 8, SER_VERSION);
    put32(b + 12, (uint32_t)(*p)->state);
    put32(b + 16, (uint32_t)c->type);
    put32(b + 20, 0);
    put64(b + 24, SER_SIZE);
    put64(b + 32, CS_MEM_SIZE);
    put64(b + 40, guid_hash());
    for (int i = 0; i < CS_MEM_SIZE; i++) {
        uint64_t bits;
        memcpy(&bits, &(*p)->mem[i], 8);
        put64(b + SER_HEADER + 8 * i, bits);
    }
    put64(b + SER_SIZE - 8, fnv1a(b, SER_SIZE - 8));
    return fmi2OK;
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component component, const fmi2Byte serializedState[], size_t size,
                                   fmi2FMUstate *state) {
    BEGIN(fmi2DeSerializeFMUstate);
    NOT_NULL(serializedState);
    NOT_NULL(state);
    const unsigned char *b = (const unsigned char *)serializedState;
    if (size < SER_HEADER + 8)
        return fail(c, "%s: %zu bytes are too few for a state (truncated?): it takes %d", FN, size, SER_SIZE);
    if (memcmp(b, SER_MAGIC, 8) != 0) return fail(c, "%s: these bytes are not a CableStation FMU state", FN);
    if (get32(b + 8) != SER_VERSION)
        return fail(c, "%s: a state of version %u, this FMU reads version %d", FN, get32(b + 8), SER_VERSION);
    if (get64(b + 32) != CS_MEM_SIZE)
        return fail(c, "%s: a state of a model of %llu values, this one has %d", FN,
                    (unsigned long long)get64(b + 32), CS_MEM_SIZE);
    if (get64(b + 24) != SER_SIZE || size != SER_SIZE)
        return fail(c, "%s: %zu bytes given, a state takes %d (truncated or padded?)", FN, size, SER_SIZE);
    if (get64(b + 40) != guid_hash()) return fail(c, "%s: a state of another FMU (its GUID differs)", FN);
    if (get64(b + SER_SIZE - 8) != fnv1a(b, SER_SIZE - 8))
        return fail(c, "%s: the state's checksum does not match its bytes (altered or corrupted)", FN);
    uint32_t saved_state = get32(b + 12), type = get32(b + 16);
    if (type != (uint32_t)c->type)
        return fail(c, "%s: a state of a %s instance, this one is %s", FN,
                    type == fmi2ModelExchange ? "Model Exchange" : "Co-Simulation",
                    c->type == fmi2ModelExchange ? "Model Exchange" : "Co-Simulation");
    uint32_t modes = Instantiated | InitializationMode | Terminated |
                     (c->type == fmi2ModelExchange ? EventMode | ContinuousTimeMode : StepComplete);
    if (!(saved_state & modes) || (saved_state & (saved_state - 1)))
        return fail(c, "%s: the state's mode %u is not one a state is saved in", FN, saved_state);
    SavedState *s = state_for(c, state);
    if (!s) return fail(c, "%s: out of memory for a state of %zu bytes", FN, sizeof *s);
    s->state = (int)saved_state;
    for (int i = 0; i < CS_MEM_SIZE; i++) {
        uint64_t bits = get64(b + SER_HEADER + 8 * i);
        memcpy(&s->mem[i], &bits, 8);
    }
    return fmi2OK;
}

fmi2Status fmi2GetDirectionalDerivative(fmi2Component component, const fmi2ValueReference vUnknown_ref[],
                                        size_t nUnknown, const fmi2ValueReference vKnown_ref[], size_t nKnown,
                                        const fmi2Real dvKnown[], fmi2Real dvUnknown[]) {
    BEGIN(fmi2GetDirectionalDerivative);
    (void)vUnknown_ref, (void)nUnknown, (void)vKnown_ref, (void)nKnown, (void)dvKnown, (void)dvUnknown;
    return fail(c, "%s: not supported (providesDirectionalDerivative is false)", FN);
}

/* ------------------------------------------------------------------ FMI 2.0 co-simulation */
fmi2Status fmi2SetRealInputDerivatives(fmi2Component component, const fmi2ValueReference vr[], size_t nvr,
                                       const fmi2Integer order[], const fmi2Real value[]) {
    BEGIN(fmi2SetRealInputDerivatives);
    (void)vr, (void)nvr, (void)order, (void)value;
    return fail(c, "%s: not supported (canInterpolateInputs is false)", FN);
}

fmi2Status fmi2GetRealOutputDerivatives(fmi2Component component, const fmi2ValueReference vr[], size_t nvr,
                                        const fmi2Integer order[], fmi2Real value[]) {
    BEGIN(fmi2GetRealOutputDerivatives);
    (void)vr, (void)nvr, (void)order, (void)value;
    return fail(c, "%s: not supported (maxOutputDerivativeOrder is 0)", FN);
}

fmi2Status fmi2DoStep(fmi2Component component, fmi2Real currentCommunicationPoint, fmi2Real communicationStepSize,
                      fmi2Boolean noSetFMUStatePriorToCurrentPoint) {
    BEGIN(fmi2DoStep);
    (void)noSetFMUStatePriorToCurrentPoint;
    double t = c->mem[CS_MEM_T], t0 = currentCommunicationPoint, h = communicationStepSize;
    if (!isfinite(t0)) return fail(c, "%s: currentCommunicationPoint must be finite, got %g", FN, t0);
    if (!isfinite(h) || h < 0.0) return fail(c, "%s: communicationStepSize must be finite and >= 0, got %g", FN, h);
    if (h > CS_MAX_STEP)
        return fail(c, "%s: communicationStepSize %g s is longer than this FMU's cap of %g s: step in parts", FN, h,
                    CS_MAX_STEP);
    if (fabs(t0 - t) > CS_TIME_RTOL * (fabs(t) > 1.0 ? fabs(t) : 1.0))
        return fail(c, "%s: currentCommunicationPoint %.17g is not the FMU's time %.17g", FN, t0, t);
    if (h == 0.0) return fmi2OK;
    double t1 = t0 + h;
    fmi2Status status = core(c, FN, CS_OP_DO_STEP, t1, 1, NULL);
    if (status <= fmi2Warning) c->mem[CS_MEM_T] = t1;
    return status;
}

fmi2Status fmi2CancelStep(fmi2Component component) {
    BEGIN(fmi2CancelStep);
    return fail(c, "%s: no step to cancel (fmi2DoStep never returns fmi2Pending)", FN);
}

/* FMI 2.0.2, 4.2.3: fmi2DoStep never returns fmi2Pending, so the statuses defined are the
 * last successful time and whether the slave has terminated. */
static fmi2Status no_status(Instance *c, const char *fn, fmi2StatusKind s, const char *available) {
    logf_(c, fmi2Discard, "%s: no status of kind %d (this FMU answers %s)", fn, (int)s, available);
    return fmi2Discard;
}

fmi2Status fmi2GetStatus(fmi2Component component, const fmi2StatusKind s, fmi2Status *value) {
    BEGIN(fmi2GetStatus);
    (void)value;
    return no_status(c, FN, s, "none: fmi2DoStep never returns fmi2Pending");
}

fmi2Status fmi2GetRealStatus(fmi2Component component, const fmi2StatusKind s, fmi2Real *value) {
    BEGIN(fmi2GetRealStatus);
    NOT_NULL(value);
    if (s != fmi2LastSuccessfulTime) return no_status(c, FN, s, "fmi2LastSuccessfulTime");
    *value = c->mem[CS_MEM_T];
    return fmi2OK;
}

fmi2Status fmi2GetIntegerStatus(fmi2Component component, const fmi2StatusKind s, fmi2Integer *value) {
    BEGIN(fmi2GetIntegerStatus);
    (void)value;
    return no_status(c, FN, s, "none: no integer status is defined");
}

fmi2Status fmi2GetBooleanStatus(fmi2Component component, const fmi2StatusKind s, fmi2Boolean *value) {
    BEGIN(fmi2GetBooleanStatus);
    NOT_NULL(value);
    if (s != fmi2Terminated) return no_status(c, FN, s, "fmi2Terminated");
    *value = c->state == Terminated ? fmi2True : fmi2False;
    return fmi2OK;
}

fmi2Status fmi2GetStringStatus(fmi2Component component, const fmi2StatusKind s, fmi2String *value) {
    BEGIN(fmi2GetStringStatus);
    (void)value;
    return no_status(c, FN, s, "none: fmi2DoStep never returns fmi2Pending");
}

/* ------------------------------------------------------------------ FMI 2.0 model exchange */
fmi2Status fmi2EnterEventMode(fmi2Component component) {
    BEGIN(fmi2EnterEventMode);
    c->state = EventMode;
    return fmi2OK;
}

fmi2Status fmi2NewDiscreteStates(fmi2Component component, fmi2EventInfo *eventInfo) {
    BEGIN(fmi2NewDiscreteStates);
    NOT_NULL(eventInfo);
    int64_t flags = 0;
    fmi2Status status = core(c, FN, CS_OP_EVENT_UPDATE, c->mem[CS_MEM_T], 0, &flags);
    if (status > fmi2Warning) return status;
    eventInfo->newDiscreteStatesNeeded = fmi2False;
    eventInfo->terminateSimulation = fmi2False;
    eventInfo->nominalsOfContinuousStatesChanged = fmi2False;
    eventInfo->valuesOfContinuousStatesChanged = (flags & CS_STATES_CHANGED) ? fmi2True : fmi2False;
    eventInfo->nextEventTimeDefined = fmi2False;
    eventInfo->nextEventTime = 0.0;
    return status;
}

fmi2Status fmi2EnterContinuousTimeMode(fmi2Component component) {
    BEGIN(fmi2EnterContinuousTimeMode);
    fmi2Status status = core(c, FN, CS_OP_ENTER_CONTINUOUS, c->mem[CS_MEM_T], 0, NULL);
    if (status <= fmi2Warning) c->state = ContinuousTimeMode;
    return status;
}

fmi2Status fmi2CompletedIntegratorStep(fmi2Component component, fmi2Boolean noSetFMUStatePriorToCurrentPoint,
                                       fmi2Boolean *enterEventMode, fmi2Boolean *terminateSimulation) {
    BEGIN(fmi2CompletedIntegratorStep);
    (void)noSetFMUStatePriorToCurrentPoint;
    NOT_NULL(enterEventMode);
    NOT_NULL(terminateSimulation);
    *enterEventMode = fmi2False;   /* no step events: the slack kinks are state events */
    *terminateSimulation = fmi2False;
    return fmi2OK;
}

fmi2Status fmi2SetTime(fmi2Component component, fmi2Real time) {
    BEGIN(fmi2SetTime);
    if (!isfinite(time)) return fail(c, "%s: time must be finite, got %g", FN, time);
    c->mem[CS_MEM_T] = time;
    c->mem[CS_MEM_FRESH] = 0.0;
    return fmi2OK;
}

/* In initialisation mode the states in mem are the start values' only once the core has
 * computed the outputs of the current state (a parameter set since clears CS_MEM_FRESH). */
static fmi2Status initial_state(Instance *c, const char *fn) {
    return c->state == InitializationMode ? refresh_outputs(c, fn) : fmi2OK;
}

static int wrong_count(Instance *c, const char *fn, const char *what, size_t n, int expected) {
    if (n == (size_t)expected) return 0;
    fail(c, "%s: %zu %s asked for, the model has %d", fn, n, what, expected);
    return 1;
}

fmi2Status fmi2SetContinuousStates(fmi2Component component, const fmi2Real x[], size_t nx) {
    BEGIN(fmi2SetContinuousStates);
    if (wrong_count(c, FN, "states", nx, CS_N_STATES)) return fmi2Error;
    if (nx) NOT_NULL(x);
    for (size_t i = 0; i < nx; i++)
        if (!isfinite(x[i])) return fail(c, "%s: state %zu must be finite, got %g", FN, i, x[i]);
    memcpy(&c->mem[CS_MEM_X], x, nx * sizeof *x);
    c->mem[CS_MEM_FRESH] = 0.0;
    return fmi2OK;
}

fmi2Status fmi2GetDerivatives(fmi2Component component, fmi2Real derivatives[], size_t nx) {
    BEGIN(fmi2GetDerivatives);
    if (wrong_count(c, FN, "derivatives", nx, CS_N_STATES)) return fmi2Error;
    if (nx) NOT_NULL(derivatives);
    fmi2Status status = c->state == Error ? fmi2OK : core(c, FN, CS_OP_DERIVATIVES, c->mem[CS_MEM_T], 1, NULL);
    if (status > fmi2Warning) return status;
    memcpy(derivatives, &c->mem[CS_MEM_DX], nx * sizeof *derivatives);
    return status;
}

fmi2Status fmi2GetEventIndicators(fmi2Component component, fmi2Real eventIndicators[], size_t ni) {
    BEGIN(fmi2GetEventIndicators);
    if (wrong_count(c, FN, "event indicators", ni, CS_N_EVENT_INDICATORS)) return fmi2Error;
    if (ni) NOT_NULL(eventIndicators);
    fmi2Status status = initial_state(c, FN);
    if (status > fmi2Warning) return status;
    if (c->state != Error) status = core(c, FN, CS_OP_EVENT_INDICATORS, c->mem[CS_MEM_T], 1, NULL);
    if (status > fmi2Warning) return status;
    memcpy(eventIndicators, &c->mem[CS_MEM_Z], ni * sizeof *eventIndicators);
    return status;
}

fmi2Status fmi2GetContinuousStates(fmi2Component component, fmi2Real x[], size_t nx) {
    BEGIN(fmi2GetContinuousStates);
    if (wrong_count(c, FN, "states", nx, CS_N_STATES)) return fmi2Error;
    if (nx) NOT_NULL(x);
    fmi2Status status = initial_state(c, FN);
    if (status > fmi2Warning) return status;
    memcpy(x, &c->mem[CS_MEM_X], nx * sizeof *x);
    return status;
}

fmi2Status fmi2GetNominalsOfContinuousStates(fmi2Component component, fmi2Real x_nominal[], size_t nx) {
    BEGIN(fmi2GetNominalsOfContinuousStates);
    if (wrong_count(c, FN, "nominals", nx, CS_N_STATES)) return fmi2Error;
    if (nx) NOT_NULL(x_nominal);
    for (size_t i = 0; i < nx; i++) {
#ifdef CS_NOMINALS
        x_nominal[i] = CS_NOMINALS[i];
#else
        x_nominal[i] = 1.0;
#endif
    }
    return fmi2OK;
}
