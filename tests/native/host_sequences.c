/* A C host for the FMI layer built with the mock core (tests/native): loads the FMU's binary
 * and checks that each illegal call sequence answers fmi2Error with a logged message and no
 * crash, that the legal ones give the mock's results, and that instances on several threads
 * give the same bits as one alone. Builds for Linux (cc) and win64 (mingw, run under wine).
 *
 *   host_sequences LIBRARY checks    one line per check, "ok NAME" or "FAIL NAME: why"; exit 1 on a failure
 *   host_sequences LIBRARY run       a CS run and ME samples, %.17g, for comparing platforms
 *   host_sequences LIBRARY threads   4 instances on 4 threads against one alone
 */
#define CS_MODEL_OFFSETS_ONLY
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "cs_model.h"
#include "fmi2Functions.h"

#ifdef _WIN32
#include <windows.h>
typedef HMODULE library;
static library open_library(const char *path) { return LoadLibraryA(path); }
static void *symbol(library lib, const char *name) { return (void *)(intptr_t)GetProcAddress(lib, name); }
#else
#include <dlfcn.h>
#include <pthread.h>
typedef void *library;
static library open_library(const char *path) { return dlopen(path, RTLD_NOW | RTLD_LOCAL); }
static void *symbol(library lib, const char *name) { return dlsym(lib, name); }
#endif

/* ------------------------------------------------------------------ the FMU's functions */
#define FMI_FUNCTIONS(X)                                                                                      \
    X(Instantiate) X(FreeInstance) X(SetupExperiment) X(EnterInitializationMode) X(ExitInitializationMode)   \
    X(Terminate) X(Reset) X(GetReal) X(GetInteger) X(GetBoolean) X(GetString) X(SetReal) X(SetInteger)          \
    X(SetBoolean) X(GetFMUstate) X(SetFMUstate) X(FreeFMUstate) X(SerializedFMUstateSize) X(SerializeFMUstate) \
    X(DeSerializeFMUstate) X(GetDirectionalDerivative) X(DoStep) X(CancelStep) X(GetStatus) X(GetRealStatus)    \
    X(GetBooleanStatus) X(EnterEventMode) X(NewDiscreteStates) X(EnterContinuousTimeMode)                      \
    X(CompletedIntegratorStep) X(SetTime) X(SetContinuousStates) X(GetDerivatives) X(GetEventIndicators)        \
    X(GetContinuousStates) X(GetNominalsOfContinuousStates) X(SetDebugLogging)

#define DECLARE(name) fmi2##name##TYPE *name;
static struct { FMI_FUNCTIONS(DECLARE) } fmu;

static int load(const char *path) {
    library lib = open_library(path);
    if (!lib) {
        fprintf(stderr, "host_sequences: cannot load %s\n", path);
        return 1;
    }
#define LOAD(name)                                                                \
    if (!(*(void **)&fmu.name = symbol(lib, "fmi2" #name))) {                     \
        fprintf(stderr, "host_sequences: %s has no fmi2" #name "\n", path);       \
        return 1;                                                                 \
    }
    FMI_FUNCTIONS(LOAD)
    return 0;
}

/* ------------------------------------------------------------------ the logger */
typedef struct {
    char text[16384];   /* every message, one a line: "STATUS CATEGORY: message" */
    int count[5];       /* messages by status */
    int null_category;
} Log;

static void logger(fmi2ComponentEnvironment env, fmi2String name, fmi2Status status, fmi2String category,
                   fmi2String message, ...) {
    Log *log = (Log *)env;
    (void)name;
    if (!category) log->null_category++;
    char line[2048];
    va_list ap;
    va_start(ap, message);
    vsnprintf(line, sizeof line, message, ap);
    va_end(ap);
    size_t n = strlen(log->text);
    snprintf(log->text + n, sizeof log->text - n, "%d %s: %s\n", (int)status, category ? category : "(NULL)", line);
    if (status >= fmi2OK && status <= fmi2Pending) log->count[status < 5 ? status : 4]++;
}

typedef struct {
    fmi2Component c;
    Log log;
    fmi2CallbackFunctions cb;
} Host;

static Host *instantiate(fmi2Type type, int logging_on) {
    Host *h = calloc(1, sizeof *h);
    h->cb = (fmi2CallbackFunctions){logger, NULL, NULL, NULL, &h->log};
    h->c = fmu.Instantiate("mock", type, CS_GUID, "file:///nowhere", &h->cb, fmi2False, logging_on);
    return h;
}

static void release(Host *h) {
    if (h->c) fmu.FreeInstance(h->c);
    free(h);
}

/* instantiate, set up at t = 0, initialise */
static Host *ready(fmi2Type type) {
    Host *h = instantiate(type, fmi2False);
    if (h->c && fmu.SetupExperiment(h->c, fmi2True, 1e-8, 0.0, fmi2False, 0.0) == fmi2OK &&
        fmu.EnterInitializationMode(h->c) == fmi2OK && fmu.ExitInitializationMode(h->c) == fmi2OK)
        return h;
    fprintf(stderr, "host_sequences: cannot initialise the mock: %s\n", h->log.text);
    exit(2);
}

/* ------------------------------------------------------------------ checks */
static int failures = 0;
static const char *current = "";
static char why[20000];

#define CHECK(cond, ...)                                       \
    do {                                                       \
        if (!(cond)) {                                         \
            snprintf(why, sizeof why, __VA_ARGS__);            \
            return 0;                                          \
        }                                                      \
    } while (0)

/* status == expected and, for an error, a message holding `text` logged as an error */
static int expect(Host *h, fmi2Status status, fmi2Status expected, const char *text) {
    if (status != expected) {
        snprintf(why, sizeof why, "status %d, expected %d; log:\n%s", (int)status, (int)expected, h->log.text);
        return 0;
    }
    if (text && !strstr(h->log.text, text)) {
        snprintf(why, sizeof why, "no message with \"%s\" in the log:\n%s", text, h->log.text);
        return 0;
    }
    if (h->log.null_category) {
        snprintf(why, sizeof why, "a message with a NULL category");
        return 0;
    }
    return 1;
}

#define EXPECT(h, call, expected, text)                           \
    do {                                                          \
        if (!expect(h, call, expected, text)) return 0;           \
    } while (0)

static const fmi2ValueReference VR_M1 = 0, VR_K2 = 3, VR_C2 = 5, VR_X1_0 = 6, VR_MAX_STEP = 8, VR_FAULT = 9,
                                 VR_FORCE = 10, VR_OMEGA1 = 11, VR_X1 = 12, VR_X2 = 13, VR_ENERGY = 20, VR_CUT = 0,
                                 VR_IS_CUT = 1;

static double get(Host *h, fmi2ValueReference vr) {
    double v = NAN;
    if (fmu.GetReal(h->c, &vr, 1, &v) != fmi2OK) return NAN;
    return v;
}

static int dostep_before_initialisation(void) {
    Host *h = instantiate(fmi2CoSimulation, fmi2False);
    EXPECT(h, fmu.DoStep(h->c, 0.0, 0.1, fmi2True), fmi2Error, "fmi2DoStep: Illegal call sequence");
    release(h);
    h = instantiate(fmi2CoSimulation, fmi2False);
    fmu.EnterInitializationMode(h->c);
    EXPECT(h, fmu.DoStep(h->c, 0.0, 0.1, fmi2True), fmi2Error, "called in state initializationMode");
    release(h);
    return 1;
}

static int initialisation_out_of_order(void) {
    Host *h = ready(fmi2CoSimulation);
    EXPECT(h, fmu.ExitInitializationMode(h->c), fmi2Error, "fmi2ExitInitializationMode: Illegal call sequence");
    release(h);
    h = ready(fmi2CoSimulation);
    EXPECT(h, fmu.DoStep(h->c, 0.0, 1.0, fmi2True), fmi2OK, NULL);
    double x1 = get(h, VR_X1);
    EXPECT(h, fmu.ExitInitializationMode(h->c), fmi2Error, "Illegal call sequence");
    CHECK(get(h, VR_X1) == x1, "ExitInitializationMode after a step moved x1 from %.17g to %.17g", x1, get(h, VR_X1));
    release(h);
    h = instantiate(fmi2CoSimulation, fmi2False);
    EXPECT(h, fmu.EnterInitializationMode(h->c), fmi2OK, NULL);
    EXPECT(h, fmu.EnterInitializationMode(h->c), fmi2Error, "fmi2EnterInitializationMode: Illegal call sequence");
    release(h);
    h = instantiate(fmi2CoSimulation, fmi2False);
    EXPECT(h, fmu.ExitInitializationMode(h->c), fmi2Error, "called in state instantiated");
    release(h);
    h = ready(fmi2CoSimulation);
    EXPECT(h, fmu.EnterInitializationMode(h->c), fmi2Error, "called in state stepComplete");
    EXPECT(h, fmu.DoStep(h->c, 0.0, 0.1, fmi2True), fmi2Error, "called in state error");
    release(h);
    return 1;
}

static int setup_experiment_after_initialisation(void) {
    Host *h = ready(fmi2CoSimulation);
    EXPECT(h, fmu.SetupExperiment(h->c, fmi2False, 0.0, 5.0, fmi2False, 0.0), fmi2Error,
           "fmi2SetupExperiment: Illegal call sequence");
    double t = -1.0;
    fmu.GetRealStatus(h->c, fmi2LastSuccessfulTime, &t);
    CHECK(t == 0.0, "the FMU's time moved to %g", t);
    release(h);
    h = instantiate(fmi2CoSimulation, fmi2False);
    fmu.EnterInitializationMode(h->c);
    EXPECT(h, fmu.SetupExperiment(h->c, fmi2False, 0.0, 5.0, fmi2False, 0.0), fmi2Error, "Illegal call sequence");
    release(h);
    return 1;
}

static int tolerance_zero(void) {
    Host *h = instantiate(fmi2CoSimulation, fmi2False);
    EXPECT(h, fmu.SetupExperiment(h->c, fmi2True, 0.0, 0.0, fmi2False, 0.0), fmi2OK,
           "tolerance 0 is not > 0: taken as not defined");
    CHECK(h->log.count[fmi2Warning] == 1 && strstr(h->log.text, "1 logStatusWarning"),
          "expected one warning under logStatusWarning:\n%s", h->log.text);
    EXPECT(h, fmu.EnterInitializationMode(h->c), fmi2OK, NULL);
    EXPECT(h, fmu.ExitInitializationMode(h->c), fmi2OK, NULL);
    release(h);
    h = instantiate(fmi2CoSimulation, fmi2False);
    EXPECT(h, fmu.SetupExperiment(h->c, fmi2True, 1e-6, 0.0, fmi2False, 0.0), fmi2OK, NULL);
    CHECK(h->log.text[0] == '\0', "a defined tolerance logged:\n%s", h->log.text);
    release(h);
    return 1;
}

/* the serialised bytes of the instance's current state, or NULL */
static fmi2Byte *serialise(Host *h, size_t *size) {
    fmi2FMUstate s = NULL;
    if (fmu.GetFMUstate(h->c, &s) != fmi2OK || fmu.SerializedFMUstateSize(h->c, s, size) != fmi2OK) return NULL;
    fmi2Byte *b = malloc(*size);
    if (fmu.SerializeFMUstate(h->c, s, b, *size) != fmi2OK) return NULL;
    fmu.FreeFMUstate(h->c, &s);
    return b;
}

static unsigned long long fnv1a(const unsigned char *p, size_t n) {
    unsigned long long x = 14695981039346656037ULL;
    for (size_t i = 0; i < n; i++) x = (x ^ p[i]) * 1099511628211ULL;
    return x;
}

static void put64(unsigned char *p, unsigned long long v) {
    for (int i = 0; i < 8; i++) p[i] = (unsigned char)(v >> (8 * i));
}

static void reseal(fmi2Byte *b, size_t size) { put64((unsigned char *)b + size - 8, fnv1a((unsigned char *)b, size - 8)); }

static int refuse_bytes(const fmi2Byte *b, size_t size, const char *text) {
    Host *h = ready(fmi2CoSimulation);
    fmi2FMUstate s = NULL;
    EXPECT(h, fmu.DeSerializeFMUstate(h->c, b, size, &s), fmi2Error, text);
    CHECK(s == NULL, "a state was handed out for refused bytes");
    release(h);
    return 1;
}

static int deserialise_bad_bytes(void) {
    Host *h = ready(fmi2CoSimulation);
    fmu.DoStep(h->c, 0.0, 1.0, fmi2True);
    size_t n;
    fmi2Byte *b = serialise(h, &n), *copy = malloc(n);
    CHECK(b != NULL, "cannot serialise: %s", h->log.text);
    char garbage[600];
    for (size_t i = 0; i < sizeof garbage; i++) garbage[i] = (char)(i * 7 + 3);
    if (!refuse_bytes(garbage, sizeof garbage, "not a CableStation FMU state")) return 0;
    if (!refuse_bytes(b, 20, "too few for a state")) return 0;
    if (!refuse_bytes(b, n - 1, "truncated or padded")) return 0;
    /* one digit changed in t: 1.0 -> 7.0 */
    memcpy(copy, b, n);
    double t;
    memcpy(&t, copy + 48 + 8 * CS_MEM_T, 8);
    CHECK(t == 1.0, "the serialised t is %g, expected 1 (the layout of fmi2.c)", t);
    t = 7.0;
    memcpy(copy + 48 + 8 * CS_MEM_T, &t, 8);
    if (!refuse_bytes(copy, n, "checksum does not match")) return 0;
    /* consistent bytes of another FMU, another size, another version */
    memcpy(copy, b, n);
    copy[40] ^= 1;
    reseal(copy, n);
    if (!refuse_bytes(copy, n, "another FMU")) return 0;
    memcpy(copy, b, n);
    put64((unsigned char *)copy + 32, CS_MEM_SIZE + 1);
    reseal(copy, n);
    if (!refuse_bytes(copy, n, "a model of 357 values, this one has 356")) return 0;
    memcpy(copy, b, n);
    copy[12] = 4;   /* the layer's eventMode, in the bytes of a Co-Simulation instance */
    reseal(copy, n);
    if (!refuse_bytes(copy, n, "the state's mode 4 is not one a state is saved in")) return 0;
    memcpy(copy, b, n);
    copy[8] = 9;
    reseal(copy, n);
    if (!refuse_bytes(copy, n, "version 9")) return 0;
    /* the bytes as they are restore the state bit for bit, in another instance */
    Host *g = ready(fmi2CoSimulation);
    fmi2FMUstate s = NULL;
    EXPECT(g, fmu.DeSerializeFMUstate(g->c, b, n, &s), fmi2OK, NULL);
    EXPECT(g, fmu.SetFMUstate(g->c, s), fmi2OK, NULL);
    fmu.DoStep(h->c, 1.0, 0.5, fmi2True);
    EXPECT(g, fmu.DoStep(g->c, 1.0, 0.5, fmi2True), fmi2OK, NULL);
    double a = get(h, VR_X2), c = get(g, VR_X2);
    CHECK(memcmp(&a, &c, 8) == 0, "restored run x2 %.17g, original %.17g", c, a);
    fmu.FreeFMUstate(g->c, &s);
    release(g), release(h), free(b), free(copy);
    return 1;
}

static int fmu_states(void) {
    Host *h = ready(fmi2CoSimulation);
    EXPECT(h, fmu.SetFMUstate(h->c, NULL), fmi2Error, "argument state is NULL");
    release(h);
    h = ready(fmi2CoSimulation);
    fmi2FMUstate s = NULL, stale;
    EXPECT(h, fmu.GetFMUstate(h->c, &s), fmi2OK, NULL);
    stale = s;
    double x1 = get(h, VR_X1);
    fmu.DoStep(h->c, 0.0, 2.0, fmi2True);
    EXPECT(h, fmu.SetFMUstate(h->c, s), fmi2OK, NULL);
    CHECK(get(h, VR_X1) == x1, "restored x1 %.17g, saved %.17g", get(h, VR_X1), x1);
    EXPECT(h, fmu.DoStep(h->c, 0.0, 0.1, fmi2True), fmi2OK, NULL);
    EXPECT(h, fmu.FreeFMUstate(h->c, &s), fmi2OK, NULL);
    CHECK(s == NULL, "fmi2FreeFMUstate left the pointer set");
    EXPECT(h, fmu.FreeFMUstate(h->c, &s), fmi2OK, NULL);   /* twice: *state is NULL */
    EXPECT(h, fmu.FreeFMUstate(h->c, &stale), fmi2Error, "is not a state of this instance");
    release(h);
    h = ready(fmi2CoSimulation);
    EXPECT(h, fmu.SetFMUstate(h->c, stale), fmi2Error, "is not a state of this instance");
    release(h);
    return 1;
}

static int unknown_value_reference(void) {
    fmi2ValueReference vr = 999;
    double v = 0.0;
    fmi2Boolean b = fmi2False;
    fmi2Integer i = 0;
    Host *h = ready(fmi2CoSimulation);
    EXPECT(h, fmu.GetReal(h->c, &vr, 1, &v), fmi2Error, "unknown value reference 999 (the Real variables are 0..20)");
    release(h);
    h = ready(fmi2CoSimulation);
    EXPECT(h, fmu.SetReal(h->c, &vr, 1, &v), fmi2Error, "unknown value reference 999");
    release(h);
    h = ready(fmi2CoSimulation);
    vr = 2;
    EXPECT(h, fmu.GetBoolean(h->c, &vr, 1, &b), fmi2Error, "unknown value reference 2 (the Boolean variables are 0..1)");
    release(h);
    h = ready(fmi2CoSimulation);
    vr = 0;
    EXPECT(h, fmu.GetInteger(h->c, &vr, 1, &i), fmi2Error, "this model has no Integer variables");
    release(h);
    return 1;
}

static int bad_steps(void) {
    static const struct {
        double t0, h;
        const char *text;
    } cases[] = {
        {0.0, NAN, "communicationStepSize must be finite and >= 0, got nan"},
        {0.0, -0.1, "communicationStepSize must be finite and >= 0, got -0.1"},
        {0.0, INFINITY, "must be finite and >= 0, got inf"},
        {0.0, 1e300, "longer than this FMU's cap of 1e+07 s"},
        {NAN, 0.1, "currentCommunicationPoint must be finite, got nan"},
        {0.5, 0.1, "currentCommunicationPoint 0.5 is not the FMU's time 0"},
        {1e-8, 0.1, "is not the FMU's time"},
    };
    for (size_t k = 0; k < sizeof cases / sizeof cases[0]; k++) {
        Host *h = ready(fmi2CoSimulation);
        EXPECT(h, fmu.DoStep(h->c, cases[k].t0, cases[k].h, fmi2True), fmi2Error, cases[k].text);
        release(h);
    }
    Host *h = ready(fmi2CoSimulation);   /* within 1e-9 relative of the FMU's time, and a step of 0 */
    EXPECT(h, fmu.DoStep(h->c, 1e-10, 0.1, fmi2True), fmi2OK, NULL);
    EXPECT(h, fmu.DoStep(h->c, 0.1 + 1e-10, 0.0, fmi2True), fmi2OK, NULL);
    double t;
    fmu.GetRealStatus(h->c, fmi2LastSuccessfulTime, &t);   /* the host's time: its point plus its step */
    CHECK(t == 1e-10 + 0.1, "time %.17g after a step of 0.1 from 1e-10 and one of 0", t);
    release(h);
    return 1;
}

static int terminate_once(void) {
    Host *h = ready(fmi2CoSimulation);
    EXPECT(h, fmu.DoStep(h->c, 0.0, 0.5, fmi2True), fmi2OK, NULL);
    EXPECT(h, fmu.Terminate(h->c), fmi2OK, NULL);
    fmi2Boolean terminated = fmi2False;
    EXPECT(h, fmu.GetBooleanStatus(h->c, fmi2Terminated, &terminated), fmi2OK, NULL);
    CHECK(terminated == fmi2True, "fmi2Terminated is false after fmi2Terminate");
    CHECK(isfinite(get(h, VR_X1)) && isfinite(get(h, VR_ENERGY)), "outputs after terminate not readable");
    double f = 1.0;
    fmi2ValueReference vr = VR_FORCE;
    EXPECT(h, fmu.SetReal(h->c, &vr, 1, &f), fmi2Error, "fmi2SetReal: Illegal call sequence: called in state terminated");
    release(h);
    h = ready(fmi2CoSimulation);
    fmu.Terminate(h->c);
    EXPECT(h, fmu.Terminate(h->c), fmi2Error, "fmi2Terminate: Illegal call sequence");
    release(h);
    h = ready(fmi2CoSimulation);
    fmu.Terminate(h->c);
    EXPECT(h, fmu.DoStep(h->c, 0.0, 0.1, fmi2True), fmi2Error, "fmi2DoStep: Illegal call sequence");
    release(h);
    return 1;
}

static int after_error_only_allowed(void) {
    Host *h = ready(fmi2CoSimulation);
    fmi2FMUstate s = NULL;
    fmu.DoStep(h->c, 0.0, 0.5, fmi2True);
    fmu.GetFMUstate(h->c, &s);
    double saved_x1 = get(h, VR_X1);
    EXPECT(h, fmu.DoStep(h->c, 3.0, 0.5, fmi2True), fmi2Error, "is not the FMU's time");
    double v = 1.0, x1 = NAN;
    fmi2ValueReference vr = VR_FORCE, out = VR_X1;
    EXPECT(h, fmu.GetReal(h->c, &out, 1, &x1), fmi2OK, NULL);   /* getters stay */
    CHECK(x1 == saved_x1, "x1 read in the error state %.17g, expected %.17g", x1, saved_x1);
    EXPECT(h, fmu.SetReal(h->c, &vr, 1, &v), fmi2Error, "fmi2SetReal: Illegal call sequence: called in state error");
    EXPECT(h, fmu.DoStep(h->c, 0.5, 0.5, fmi2True), fmi2Error, "fmi2DoStep: Illegal call sequence: called in state error");
    EXPECT(h, fmu.Terminate(h->c), fmi2Error, "fmi2Terminate: Illegal call sequence");
    EXPECT(h, fmu.EnterInitializationMode(h->c), fmi2Error, "fmi2EnterInitializationMode: Illegal call sequence");
    fmi2FMUstate t = NULL;
    EXPECT(h, fmu.GetFMUstate(h->c, &t), fmi2Error, "fmi2GetFMUstate: Illegal call sequence");
    EXPECT(h, fmu.SetFMUstate(h->c, s), fmi2OK, NULL);   /* a state saved earlier: stepComplete at 0.5 */
    EXPECT(h, fmu.DoStep(h->c, 0.5, 0.5, fmi2True), fmi2OK, NULL);
    EXPECT(h, fmu.FreeFMUstate(h->c, &s), fmi2OK, NULL);
    EXPECT(h, fmu.DoStep(h->c, 7.0, 0.5, fmi2True), fmi2Error, NULL);
    EXPECT(h, fmu.Reset(h->c), fmi2OK, NULL);
    EXPECT(h, fmu.EnterInitializationMode(h->c), fmi2OK, NULL);
    EXPECT(h, fmu.ExitInitializationMode(h->c), fmi2OK, NULL);
    CHECK(get(h, VR_X1) == 1.0, "x1 after reset and initialisation %.17g, x1_0 = 1", get(h, VR_X1));
    release(h);
    return 1;
}

static int setting_variables(void) {
    fmi2ValueReference vr;
    double v;
    Host *h = ready(fmi2CoSimulation);
    vr = VR_M1, v = 2.0;
    EXPECT(h, fmu.SetReal(h->c, &vr, 1, &v), fmi2Error, "m1 = 2: a fixed parameter cannot be changed after initialisation");
    release(h);
    h = ready(fmi2CoSimulation);
    vr = VR_M1, v = 1.0;   /* the value it has: hosts replay input files */
    EXPECT(h, fmu.SetReal(h->c, &vr, 1, &v), fmi2OK, NULL);
    vr = VR_C2, v = 0.2;   /* tunable */
    EXPECT(h, fmu.SetReal(h->c, &vr, 1, &v), fmi2OK, NULL);
    vr = VR_X1, v = 0.0;
    EXPECT(h, fmu.SetReal(h->c, &vr, 1, &v), fmi2Error, "x1 = 0: an output cannot be set");
    release(h);
    h = ready(fmi2CoSimulation);
    vr = VR_OMEGA1, v = 1.0;
    EXPECT(h, fmu.SetReal(h->c, &vr, 1, &v), fmi2Error, "omega1 = 1: a calculated parameter cannot be set");
    release(h);
    h = instantiate(fmi2CoSimulation, fmi2False);
    vr = VR_K2, v = NAN;
    EXPECT(h, fmu.SetReal(h->c, &vr, 1, &v), fmi2Error, "k2 = nan: must be finite");
    release(h);
    h = ready(fmi2CoSimulation);
    vr = VR_FORCE, v = INFINITY;
    EXPECT(h, fmu.SetReal(h->c, &vr, 1, &v), fmi2Error, "force = inf: must be finite");
    release(h);
    /* several at once: one refused, none written */
    h = instantiate(fmi2CoSimulation, fmi2False);
    fmi2ValueReference vrs[2] = {VR_X1_0, VR_X1};
    double vs[2] = {3.0, 0.0};
    EXPECT(h, fmu.SetReal(h->c, vrs, 2, vs), fmi2Error, "x1 = 0: an output cannot be set");
    CHECK(get(h, VR_X1) == 1.0, "x1 %.17g after a refused SetReal, expected x1_0 = 1 untouched", get(h, VR_X1));
    release(h);
    return 1;
}

static int initialisation_problems(void) {
    Host *h = instantiate(fmi2CoSimulation, fmi2False);
    fmi2ValueReference vr[2] = {VR_M1, VR_K2};
    double v[2] = {-1.0, -5.0};
    EXPECT(h, fmu.SetReal(h->c, vr, 2, v), fmi2OK, NULL);
    fmu.EnterInitializationMode(h->c);
    EXPECT(h, fmu.ExitInitializationMode(h->c), fmi2Error,
           "3 logStatusError: fmi2ExitInitializationMode: initialisation failed: mock2dof: m1: must be > 0, got -1\n");
    EXPECT(h, fmi2OK, fmi2OK, "initialisation failed: mock2dof: k2: must be >= 0, got -5\n");
    CHECK(h->log.count[fmi2Error] == 2, "expected 2 error lines, one per problem:\n%s", h->log.text);
    EXPECT(h, fmu.DoStep(h->c, 0.0, 0.1, fmi2True), fmi2Error, "called in state error");
    EXPECT(h, fmu.Reset(h->c), fmi2OK, NULL);
    CHECK(get(h, VR_M1) == 1.0, "m1 %g after reset, start 1", get(h, VR_M1));
    release(h);
    return 1;
}

/* the mock's outputs at its start values: x1 = x1_0 = 1, x2 = x2_0 = -0.5, at rest, so
 * energy = k1 x1^2 / 2 + k2 (x1 - x2)^2 / 2 = 2 + 2.25 (cs_model.h's start values) */
static int outputs_before_initialisation(void) {
    Host *h = instantiate(fmi2CoSimulation, fmi2False);
    CHECK(get(h, VR_X1) == 1.0 && get(h, VR_X2) == -0.5, "x1, x2 = %.17g, %.17g", get(h, VR_X1), get(h, VR_X2));
    CHECK(get(h, VR_ENERGY) == 4.25, "energy %.17g, expected 4.25", get(h, VR_ENERGY));
    fmu.EnterInitializationMode(h->c);
    fmi2ValueReference vr = VR_X1_0;
    double v = 2.0;
    fmu.SetReal(h->c, &vr, 1, &v);
    CHECK(get(h, VR_X1) == 2.0, "x1 %.17g in initialisation mode after x1_0 = 2", get(h, VR_X1));
    CHECK(get(h, VR_ENERGY) == 0.5 * 4.0 * 4.0 + 0.5 * 2.0 * 2.5 * 2.5, "energy %.17g", get(h, VR_ENERGY));
    release(h);
    return 1;
}

static int failed_step_rolls_back(void) {
    Host *h = ready(fmi2CoSimulation);
    fmu.DoStep(h->c, 0.0, 0.3, fmi2True);
    double before[2] = {get(h, VR_X1), get(h, VR_ENERGY)};
    fmi2ValueReference vr = VR_MAX_STEP;
    double v = 0.05;
    EXPECT(h, fmu.SetReal(h->c, &vr, 1, &v), fmi2OK, NULL);
    EXPECT(h, fmu.DoStep(h->c, 0.3, 0.1, fmi2True), fmi2Discard, "a step of 0.1 s is longer than max_step = 0.05 s");
    CHECK(strstr(h->log.text, "2 logStatusDiscard: fmi2DoStep: "), "the discard's category:\n%s", h->log.text);
    double t = -1.0, after[2] = {get(h, VR_X1), get(h, VR_ENERGY)};
    fmu.GetRealStatus(h->c, fmi2LastSuccessfulTime, &t);
    CHECK(fabs(t - 0.3) < 1e-15 && memcmp(before, after, sizeof before) == 0, "the failed step moved the FMU (t %g)", t);
    EXPECT(h, fmu.DoStep(h->c, 0.3, 0.05, fmi2True), fmi2OK, NULL);   /* still stepComplete: retried shorter */
    release(h);
    return 1;
}

static int core_warning_names_a_field(void) {
    Host *h = ready(fmi2CoSimulation);
    fmi2ValueReference vr = VR_FORCE;
    double v = 2e6;
    fmu.SetReal(h->c, &vr, 1, &v);
    EXPECT(h, fmu.DoStep(h->c, 0.0, 0.01, fmi2True), fmi2Warning,
           "1 logStatusWarning: fmi2DoStep: force = 2e+06 N is beyond the 1000000 N the mock is meant for\n");
    double t;
    fmu.GetRealStatus(h->c, fmi2LastSuccessfulTime, &t);
    CHECK(t == 0.01, "a step with a warning ends at %.17g, not 0.01", t);
    EXPECT(h, fmu.DoStep(h->c, 0.01, 0.01, fmi2True), fmi2Warning, NULL);   /* a warning is no error state */
    release(h);
    return 1;
}

static int core_fault(void) {
    Host *h = instantiate(fmi2CoSimulation, fmi2False);
    fmi2ValueReference vr = VR_FAULT;
    double v = CS_OP_DO_STEP;
    fmu.SetReal(h->c, &vr, 1, &v);
    fmu.EnterInitializationMode(h->c);
    EXPECT(h, fmu.ExitInitializationMode(h->c), fmi2OK, NULL);
    EXPECT(h, fmu.DoStep(h->c, 0.0, 0.1, fmi2True), fmi2Error,
           "fmi2DoStep: internal error in the compiled core (do_step)");
    release(h);
    return 1;
}

static int reset_gives_a_fresh_instance(void) {
    Host *a = ready(fmi2CoSimulation), *b = ready(fmi2CoSimulation);
    fmi2ValueReference vr = VR_CUT;
    fmi2Boolean cut = fmi2True;
    fmu.SetBoolean(a->c, &vr, 1, &cut);
    for (int k = 0; k < 10; k++) fmu.DoStep(a->c, 0.1 * k, 0.1, fmi2True);
    EXPECT(a, fmu.Reset(a->c), fmi2OK, NULL);
    fmu.EnterInitializationMode(a->c);
    fmu.ExitInitializationMode(a->c);
    for (int k = 0; k < 10; k++) {
        fmu.DoStep(a->c, 0.1 * k, 0.1, fmi2True);
        fmu.DoStep(b->c, 0.1 * k, 0.1, fmi2True);
    }
    double xa = get(a, VR_X2), xb = get(b, VR_X2);
    CHECK(memcmp(&xa, &xb, 8) == 0, "after reset x2 %.17g, a fresh instance %.17g", xa, xb);
    release(a), release(b);
    return 1;
}

static int logging(void) {
    for (int on = 0; on < 2; on++) {
        Host *h = instantiate(fmi2CoSimulation, on ? fmi2True : fmi2False);
        fmu.EnterInitializationMode(h->c);
        fmu.ExitInitializationMode(h->c);
        fmi2ValueReference vr = VR_CUT;
        fmi2Boolean cut = fmi2True;
        fmu.SetBoolean(h->c, &vr, 1, &cut);
        EXPECT(h, fmu.DoStep(h->c, 0.0, 0.25, fmi2True), fmi2OK, NULL);
        int logged = strstr(h->log.text, "0 logAll: fmi2DoStep: the coupling is cut at t = 0 s") != NULL;
        CHECK(logged == on, "loggingOn %d, the cut's fmi2OK message %s:\n%s", on, logged ? "logged" : "not logged",
              h->log.text);
        fmi2Boolean is_cut = fmi2False;
        vr = VR_IS_CUT;
        fmu.GetBoolean(h->c, &vr, 1, &is_cut);
        CHECK(is_cut == fmi2True, "is_cut false after the step that cut");
        if (on) {
            const fmi2String categories[] = {"logStatusError", "noSuchCategory"};
            EXPECT(h, fmu.SetDebugLogging(h->c, fmi2True, 2, categories), fmi2Error,
                   "unknown log category noSuchCategory");
        }
        release(h);
    }
    return 1;
}

/* ------------------------------------------------------------------ Model Exchange */
static Host *me_ready(void) { return ready(fmi2ModelExchange); }

static int me_illegal_sequences(void) {
    double x[4], dx[4], z[1];
    fmi2Boolean enter, terminate;
    fmi2EventInfo info;
    Host *h = instantiate(fmi2ModelExchange, fmi2False);
    EXPECT(h, fmu.GetDerivatives(h->c, dx, 4), fmi2Error, "fmi2GetDerivatives: Illegal call sequence: called in state instantiated");
    release(h);
    h = instantiate(fmi2ModelExchange, fmi2False);
    fmu.EnterInitializationMode(h->c);
    EXPECT(h, fmu.GetDerivatives(h->c, dx, 4), fmi2Error, "called in state initializationMode");
    release(h);
    h = me_ready();   /* event mode */
    EXPECT(h, fmu.CompletedIntegratorStep(h->c, fmi2True, &enter, &terminate), fmi2Error,
           "fmi2CompletedIntegratorStep: Illegal call sequence: called in state eventMode");
    release(h);
    h = me_ready();
    EXPECT(h, fmu.SetContinuousStates(h->c, x, 4), fmi2Error, "fmi2SetContinuousStates: Illegal call sequence");
    release(h);
    h = me_ready();
    fmu.EnterContinuousTimeMode(h->c);
    EXPECT(h, fmu.NewDiscreteStates(h->c, &info), fmi2Error,
           "fmi2NewDiscreteStates: Illegal call sequence: called in state continuousTimeMode");
    release(h);
    h = me_ready();
    fmu.EnterContinuousTimeMode(h->c);
    EXPECT(h, fmu.EnterContinuousTimeMode(h->c), fmi2Error, "fmi2EnterContinuousTimeMode: Illegal call sequence");
    release(h);
    h = me_ready();
    EXPECT(h, fmu.DoStep(h->c, 0.0, 0.1, fmi2True), fmi2Error, "a Model Exchange instance has no fmi2DoStep");
    release(h);
    h = ready(fmi2CoSimulation);
    EXPECT(h, fmu.SetTime(h->c, 1.0), fmi2Error, "a Co-Simulation instance has no fmi2SetTime");
    release(h);
    h = instantiate(fmi2ModelExchange, fmi2False);
    EXPECT(h, fmu.EnterEventMode(h->c), fmi2Error, "fmi2EnterEventMode: Illegal call sequence");
    release(h);
    h = me_ready();
    fmu.EnterContinuousTimeMode(h->c);
    fmi2ValueReference vr = VR_C2;
    double v = 0.3;
    EXPECT(h, fmu.SetReal(h->c, &vr, 1, &v), fmi2Error, "c2 = 0.29999999999999999: a tunable parameter can only be changed in event mode");
    release(h);
    h = me_ready();
    EXPECT(h, fmu.GetEventIndicators(h->c, z, 2), fmi2Error, "2 event indicators asked for, the model has 1");
    release(h);
    h = me_ready();
    fmu.EnterContinuousTimeMode(h->c);
    x[0] = 0.0, x[1] = NAN, x[2] = 0.0, x[3] = 0.0;
    EXPECT(h, fmu.SetContinuousStates(h->c, x, 4), fmi2Error, "state 1 must be finite, got nan");
    release(h);
    h = me_ready();
    fmu.Terminate(h->c);
    EXPECT(h, fmu.GetDerivatives(h->c, dx, 4), fmi2OK, NULL);   /* allowed after terminate */
    EXPECT(h, fmu.SetTime(h->c, 1.0), fmi2Error, "fmi2SetTime: Illegal call sequence: called in state terminated");
    release(h);
    return 1;
}

/* The derivatives and the event indicator at states the host sets, against the mock's
 * equations; a cut through the event iteration; a state saved in continuous time restored. */
static int me_flow(void) {
    Host *h = me_ready();
    fmi2EventInfo info;
    EXPECT(h, fmu.NewDiscreteStates(h->c, &info), fmi2OK, NULL);
    CHECK(!info.newDiscreteStatesNeeded && !info.valuesOfContinuousStatesChanged && !info.nextEventTimeDefined,
          "event info after initialisation");
    EXPECT(h, fmu.EnterContinuousTimeMode(h->c), fmi2OK, NULL);
    double x[4] = {0.3, -0.2, 0.5, -0.7}, dx[4], z[1], nominal[4];
    EXPECT(h, fmu.SetTime(h->c, 0.25), fmi2OK, NULL);
    EXPECT(h, fmu.SetContinuousStates(h->c, x, 4), fmi2OK, NULL);
    EXPECT(h, fmu.GetDerivatives(h->c, dx, 4), fmi2OK, NULL);
    /* m1 = 1, m2 = 0.5, k1 = 4, k2 = 2, c1 = 0.1, c2 = 0.05 (cs_model.h's start values) */
    double f12 = 2.0 * (0.3 + 0.2) + 0.05 * (0.5 + 0.7);
    double expected[4] = {0.5, -0.7, (-4.0 * 0.3 - 0.1 * 0.5 - f12) / 1.0, f12 / 0.5};
    for (int i = 0; i < 4; i++)
        CHECK(fabs(dx[i] - expected[i]) <= 1e-15 * fabs(expected[i]), "dx[%d] %.17g, expected %.17g", i, dx[i],
              expected[i]);
    EXPECT(h, fmu.GetEventIndicators(h->c, z, 1), fmi2OK, NULL);
    CHECK(z[0] == 0.3, "event indicator %.17g, expected x1 = 0.3", z[0]);
    CHECK(get(h, VR_X1) == 0.3, "output x1 %.17g after SetContinuousStates", get(h, VR_X1));
    EXPECT(h, fmu.GetNominalsOfContinuousStates(h->c, nominal, 4), fmi2OK, NULL);
    CHECK(nominal[0] == 1.0 && nominal[1] == 1.0 && nominal[2] == 2.0 && nominal[3] == 2.0,
          "nominals %g %g %g %g, cs_model.h's CS_NOMINALS 1 1 2 2", nominal[0], nominal[1], nominal[2], nominal[3]);
    fmi2FMUstate saved = NULL;
    EXPECT(h, fmu.GetFMUstate(h->c, &saved), fmi2OK, NULL);
    fmi2Boolean enter = fmi2True, terminate = fmi2True;
    EXPECT(h, fmu.CompletedIntegratorStep(h->c, fmi2True, &enter, &terminate), fmi2OK, NULL);
    CHECK(!enter && !terminate, "CompletedIntegratorStep asks for an event or the end");
    /* a cut set in continuous time (fmpy does) changes nothing until the event iteration,
     * which says so */
    fmi2ValueReference vr = VR_CUT;
    fmi2Boolean cut = fmi2True;
    EXPECT(h, fmu.SetBoolean(h->c, &vr, 1, &cut), fmi2OK, NULL);
    EXPECT(h, fmu.GetDerivatives(h->c, dx, 4), fmi2OK, NULL);
    CHECK(dx[3] == expected[3], "the cut acted before the event: dv2 %.17g, coupled %.17g", dx[3], expected[3]);
    EXPECT(h, fmu.EnterEventMode(h->c), fmi2OK, NULL);
    EXPECT(h, fmu.NewDiscreteStates(h->c, &info), fmi2OK, NULL);
    CHECK(info.valuesOfContinuousStatesChanged && !info.newDiscreteStatesNeeded, "event info of the cut");
    EXPECT(h, fmu.NewDiscreteStates(h->c, &info), fmi2OK, NULL);
    CHECK(!info.valuesOfContinuousStatesChanged, "a second iteration reports a change again");
    EXPECT(h, fmu.EnterContinuousTimeMode(h->c), fmi2OK, NULL);
    EXPECT(h, fmu.GetDerivatives(h->c, dx, 4), fmi2OK, NULL);
    CHECK(dx[3] == 0.0 && dx[2] == -4.0 * 0.3 - 0.1 * 0.5, "derivatives after the cut %.17g %.17g", dx[2], dx[3]);
    /* back to the saved state: continuous time, coupled */
    EXPECT(h, fmu.SetFMUstate(h->c, saved), fmi2OK, NULL);
    EXPECT(h, fmu.GetDerivatives(h->c, dx, 4), fmi2OK, NULL);
    CHECK(dx[3] == expected[3], "derivatives after restoring %.17g, expected %.17g", dx[3], expected[3]);
    EXPECT(h, fmu.SetContinuousStates(h->c, x, 4), fmi2OK, NULL);   /* in continuousTimeMode again */
    size_t n;
    fmi2Byte *b = serialise(h, &n);
    Host *cs = ready(fmi2CoSimulation);
    fmi2FMUstate s = NULL;
    EXPECT(cs, fmu.DeSerializeFMUstate(cs->c, b, n, &s), fmi2Error, "a state of a Model Exchange instance, this one is Co-Simulation");
    release(cs), free(b);
    fmu.FreeFMUstate(h->c, &saved);
    release(h);
    return 1;
}

/* ------------------------------------------------------------------ runs */
/* 10 s of the mock at 0.01 s with a cut at 5 s; x1..v2 and energy at the end */
static void cs_run(double out[5]) {
    Host *h = ready(fmi2CoSimulation);
    fmi2ValueReference vrs[5] = {12, 13, 14, 15, VR_ENERGY}, vr = VR_CUT;
    fmi2Boolean cut = fmi2True;
    for (int k = 0; k < 1000; k++) {
        if (k == 500) fmu.SetBoolean(h->c, &vr, 1, &cut);
        if (fmu.DoStep(h->c, 0.01 * k, 0.01, fmi2True) != fmi2OK) {
            fprintf(stderr, "host_sequences: step %d failed: %s\n", k, h->log.text);
            exit(2);
        }
    }
    fmu.GetReal(h->c, vrs, 5, out);
    release(h);
}

static int run(void) {
    double out[5];
    cs_run(out);
    printf("cs");
    for (int i = 0; i < 5; i++) printf(" %.17g", out[i]);
    printf("\n");
    Host *h = me_ready();
    fmu.EnterContinuousTimeMode(h->c);
    for (int k = 0; k < 5; k++) {
        double x[4] = {0.1 * k, -0.3 + 0.2 * k, 1.0 / (k + 1), -0.5}, dx[4], z[1];
        fmu.SetTime(h->c, 0.5 * k);
        fmu.SetContinuousStates(h->c, x, 4);
        fmu.GetDerivatives(h->c, dx, 4);
        fmu.GetEventIndicators(h->c, z, 1);
        printf("me %.17g %.17g %.17g %.17g %.17g %.17g\n", dx[0], dx[1], dx[2], dx[3], z[0], get(h, VR_ENERGY));
    }
    release(h);
    return 0;
}

typedef struct {
    double out[5];
} Job;

#ifdef _WIN32
static DWORD WINAPI job(LPVOID p) {
    cs_run(((Job *)p)->out);
    return 0;
}
#else
static void *job(void *p) {
    cs_run(((Job *)p)->out);
    return NULL;
}
#endif

static int threads(void) {
    Job jobs[4], alone;
    cs_run(alone.out);
#ifdef _WIN32
    HANDLE t[4];
    for (int i = 0; i < 4; i++) t[i] = CreateThread(NULL, 0, job, &jobs[i], 0, NULL);
    WaitForMultipleObjects(4, t, TRUE, INFINITE);
#else
    pthread_t t[4];
    for (int i = 0; i < 4; i++) pthread_create(&t[i], NULL, job, &jobs[i]);
    for (int i = 0; i < 4; i++) pthread_join(t[i], NULL);
#endif
    int same = 1;
    for (int i = 0; i < 4; i++) same &= memcmp(jobs[i].out, alone.out, sizeof alone.out) == 0;
    printf("%s threads: 4 instances on 4 threads %s one alone (x1 %.17g)\n", same ? "ok" : "FAIL",
           same ? "equal bit for bit to" : "differ from", alone.out[0]);
    return same ? 0 : 1;
}

/* ------------------------------------------------------------------ main */
static const struct {
    const char *name;
    int (*check)(void);
} CHECKS[] = {
    {"dostep_before_initialisation", dostep_before_initialisation},
    {"initialisation_out_of_order", initialisation_out_of_order},
    {"setup_experiment_after_initialisation", setup_experiment_after_initialisation},
    {"tolerance_zero", tolerance_zero},
    {"deserialise_bad_bytes", deserialise_bad_bytes},
    {"fmu_states", fmu_states},
    {"unknown_value_reference", unknown_value_reference},
    {"bad_steps", bad_steps},
    {"terminate_once", terminate_once},
    {"after_error_only_allowed", after_error_only_allowed},
    {"setting_variables", setting_variables},
    {"initialisation_problems", initialisation_problems},
    {"outputs_before_initialisation", outputs_before_initialisation},
    {"failed_step_rolls_back", failed_step_rolls_back},
    {"core_warning_names_a_field", core_warning_names_a_field},
    {"core_fault", core_fault},
    {"reset_gives_a_fresh_instance", reset_gives_a_fresh_instance},
    {"logging", logging},
    {"me_illegal_sequences", me_illegal_sequences},
    {"me_flow", me_flow},
};

int main(int argc, char **argv) {
    if (argc != 3 || load(argv[1])) {
        fprintf(stderr, "usage: host_sequences LIBRARY checks|run|threads\n");
        return 2;
    }
    if (strcmp(argv[2], "run") == 0) return run();
    if (strcmp(argv[2], "threads") == 0) return threads();
    for (size_t i = 0; i < sizeof CHECKS / sizeof CHECKS[0]; i++) {
        current = CHECKS[i].name;
        why[0] = '\0';
        if (CHECKS[i].check()) {
            printf("ok %s\n", current);
        } else {
            printf("FAIL %s: %s\n", current, why);
            failures++;
        }
        fflush(stdout);
    }
    return failures ? 1 : 0;
}
