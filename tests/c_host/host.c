/* A minimal FMI 2.0 co-simulation host in C: loads an extracted FMU's binary, runs it for
 * a number of 0.1 s steps and prints the last separation. Used by tests/test_fmu.py to check
 * the README's host notes (libpython preloaded; PYTHONMALLOC=malloc at exit). */
#include <dlfcn.h>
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

static void logger(void *env, const char *name, fmi2Status s, const char *cat, const char *msg, ...) {
    fprintf(stderr, "[%s %d] %s\n", cat ? cat : "", s, msg);
}

int main(int argc, char **argv) {
    if (argc < 6) { fprintf(stderr, "usage: host LIB GUID RESOURCE_URI VR_SEPARATION NSTEPS\n"); return 2; }
    void *lib = dlopen(argv[1], RTLD_NOW | RTLD_LOCAL);
    if (!lib) { fprintf(stderr, "dlopen: %s\n", dlerror()); return 3; }
    fmi2Component (*inst)(const char *, int, const char *, const char *, const fmi2CallbackFunctions *, int, int) =
        dlsym(lib, "fmi2Instantiate");
    fmi2Status (*setup)(fmi2Component, int, double, double, int, double) = dlsym(lib, "fmi2SetupExperiment");
    fmi2Status (*enter)(fmi2Component) = dlsym(lib, "fmi2EnterInitializationMode");
    fmi2Status (*exit_)(fmi2Component) = dlsym(lib, "fmi2ExitInitializationMode");
    fmi2Status (*step)(fmi2Component, double, double, int) = dlsym(lib, "fmi2DoStep");
    fmi2Status (*getReal)(fmi2Component, const fmi2ValueReference *, size_t, double *) = dlsym(lib, "fmi2GetReal");
    fmi2Status (*term)(fmi2Component) = dlsym(lib, "fmi2Terminate");
    void (*freeInst)(fmi2Component) = dlsym(lib, "fmi2FreeInstance");
    fmi2CallbackFunctions cb = {logger, calloc, free, NULL, NULL};
    fmi2Component c = inst("host", 1, argv[2], argv[3], &cb, 0, 1);
    if (!c) { fprintf(stderr, "instantiate failed\n"); return 4; }
    if (setup(c, 0, 0.0, 0.0, 0, 0.0) || enter(c) || exit_(c)) { fprintf(stderr, "init failed\n"); return 5; }
    int n = atoi(argv[5]);
    for (int k = 0; k < n; k++) {
        if (step(c, 0.1 * k, 0.1, 1)) { fprintf(stderr, "doStep failed at %d\n", k); return 6; }
    }
    fmi2ValueReference vr = (fmi2ValueReference)atoi(argv[4]);
    double sep = 0.0;
    getReal(c, &vr, 1, &sep);
    printf("separation %.17g\n", sep);
    fflush(stdout);
    term(c);
    freeInst(c);
    return 0;
}
