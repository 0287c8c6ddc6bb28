/* A minimal FMI 2.0 co-simulation host in C, run by tests/test_fmu.py: it loads an extracted
 * FMU's binary (RTLD_NOW | RTLD_LOCAL, as FMI Library does) and runs NTHREADS instances at
 * once, each on its own thread, for NSTEPS steps of 0.1 s. Instance i first sets the Real
 * parameter VR_PARAM to i * PARAM_STEP (if given). It prints each instance's last value of
 * VR_OUT, frees everything, unloads the library and returns from main: a normal exit.
 *
 *     host LIB GUID RESOURCE_URI NSTEPS NTHREADS VR_OUT [VR_PARAM PARAM_STEP]
 */
#include <dlfcn.h>
#include <pthread.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

typedef void *fmi2Component;
typedef unsigned int fmi2ValueReference;
typedef int fmi2Status;
typedef void (*loggerT)(void *, const char *, fmi2Status, const char *, const char *, ...);
typedef struct {
    loggerT logger;
    void *(*allocateMemory)(size_t, size_t);
    void (*freeMemory)(void *);
    void *stepFinished;
    void *componentEnvironment;
} fmi2CallbackFunctions;

static fmi2Component (*inst)(const char *, int, const char *, const char *, const fmi2CallbackFunctions *, int, int);
static fmi2Status (*setup)(fmi2Component, int, double, double, int, double);
static fmi2Status (*enter)(fmi2Component);
static fmi2Status (*exit_)(fmi2Component);
static fmi2Status (*step)(fmi2Component, double, double, int);
static fmi2Status (*getReal)(fmi2Component, const fmi2ValueReference *, size_t, double *);
static fmi2Status (*setReal)(fmi2Component, const fmi2ValueReference *, size_t, const double *);
static fmi2Status (*term)(fmi2Component);
static void (*freeInst)(fmi2Component);

static const char *guid, *uri;
static int nsteps, has_param;
static fmi2ValueReference vr_out, vr_param;
static double param_step;

/* Formats the message, as FMI hosts do; a NULL category would be a bug in the FMU. */
static void logger(void *env, const char *name, fmi2Status s, const char *cat, const char *msg, ...) {
    (void)env;
    char text[4096];
    va_list ap;
    va_start(ap, msg);
    vsnprintf(text, sizeof text, msg, ap);
    va_end(ap);
    fprintf(stderr, "[%s %s %d] %s\n", name, cat ? cat : "NULL-CATEGORY", s, text);
}

typedef struct {
    int index;
    double result;
    int error;
} Job;

static void *run(void *arg) {
    Job *job = arg;
    char name[32];
    snprintf(name, sizeof name, "host%d", job->index);
    fmi2CallbackFunctions cb = {logger, calloc, free, NULL, NULL};
    fmi2Component c = inst(name, 1, guid, uri, &cb, 0, 0);
    if (!c) {
        job->error = 4;
        return NULL;
    }
    double value = job->index * param_step;
    if (setup(c, 0, 0.0, 0.0, 0, 0.0) || enter(c) || (has_param && setReal(c, &vr_param, 1, &value)) || exit_(c)) {
        job->error = 5;
    }
    for (int k = 0; !job->error && k < nsteps; k++)
        if (step(c, 0.1 * k, 0.1, 1)) job->error = 6;
    if (!job->error && getReal(c, &vr_out, 1, &job->result)) job->error = 7;
    term(c);
    freeInst(c);
    return NULL;
}

int main(int argc, char **argv) {
    if (argc < 7) {
        fprintf(stderr, "usage: host LIB GUID RESOURCE_URI NSTEPS NTHREADS VR_OUT [VR_PARAM PARAM_STEP]\n");
        return 2;
    }
    void *lib = dlopen(argv[1], RTLD_NOW | RTLD_LOCAL);
    if (!lib) {
        fprintf(stderr, "dlopen: %s\n", dlerror());
        return 3;
    }
    *(void **)&inst = dlsym(lib, "fmi2Instantiate");
    *(void **)&setup = dlsym(lib, "fmi2SetupExperiment");
    *(void **)&enter = dlsym(lib, "fmi2EnterInitializationMode");
    *(void **)&exit_ = dlsym(lib, "fmi2ExitInitializationMode");
    *(void **)&step = dlsym(lib, "fmi2DoStep");
    *(void **)&getReal = dlsym(lib, "fmi2GetReal");
    *(void **)&setReal = dlsym(lib, "fmi2SetReal");
    *(void **)&term = dlsym(lib, "fmi2Terminate");
    *(void **)&freeInst = dlsym(lib, "fmi2FreeInstance");
    guid = argv[2];
    uri = argv[3];
    nsteps = atoi(argv[4]);
    int nthreads = atoi(argv[5]);
    vr_out = (fmi2ValueReference)atoi(argv[6]);
    has_param = argc >= 9;
    if (has_param) {
        vr_param = (fmi2ValueReference)atoi(argv[7]);
        param_step = atof(argv[8]);
    }
    Job jobs[64];
    pthread_t threads[64];
    if (nthreads < 1 || nthreads > 64) return 2;
    for (int i = 0; i < nthreads; i++) {
        jobs[i] = (Job){i, 0.0, 0};
        pthread_create(&threads[i], NULL, run, &jobs[i]);
    }
    int rc = 0;
    for (int i = 0; i < nthreads; i++) {
        pthread_join(threads[i], NULL);
        if (jobs[i].error) {
            fprintf(stderr, "instance %d failed (%d)\n", i, jobs[i].error);
            rc = jobs[i].error;
        } else {
            printf("instance %d %.17g\n", i, jobs[i].result);
        }
    }
    fflush(stdout);
    dlclose(lib);
    return rc;
}
