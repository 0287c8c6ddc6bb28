/* A portable FMI 2.0 co-simulation host for tests: loads an extracted FMU's binary (dlopen on
 * Linux, LoadLibrary on Windows, so the same source built by MinGW-w64 runs under wine), sets
 * Real start values, runs one instance from 0 to STOP in steps of STEP and prints, at every
 * communication point, the time and the Real outputs asked for with full precision.
 *
 *     run_cs LIB GUID RESOURCE_URI STOP STEP "VR_OUT,VR_OUT,..." ["VR=VALUE,VR=VALUE,..."]
 *
 * Exit status: 0 when the run reached STOP, 3 when a call failed (its status and the FMU's log
 * go to stderr), 2 on bad arguments, 4 when the library or its functions cannot be loaded.
 */
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#ifdef _WIN32
#include <windows.h>
#define LOAD(path) ((void *)LoadLibraryA(path))
#define SYM(lib, name) ((void *)GetProcAddress((HMODULE)(lib), name))
#define UNLOAD(lib) FreeLibrary((HMODULE)(lib))
#else
#include <dlfcn.h>
#define LOAD(path) dlopen(path, RTLD_NOW | RTLD_LOCAL)
#define SYM(lib, name) dlsym(lib, name)
#define UNLOAD(lib) dlclose(lib)
#endif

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

static void logger(void *env, const char *name, fmi2Status status, const char *category, const char *message, ...) {
    (void)env;
    char text[4096];
    va_list ap;
    va_start(ap, message);
    vsnprintf(text, sizeof text, message, ap);
    va_end(ap);
    fprintf(stderr, "LOG %s %d %s %s\n", name, status, category ? category : "NULL-CATEGORY", text);
}

static int parse_list(const char *s, fmi2ValueReference *vr, double *values, int max) {
    int n = 0;
    while (s && *s && n < max) {
        char *end;
        vr[n] = (fmi2ValueReference)strtoul(s, &end, 10);
        if (values) {
            if (*end != '=') return -1;
            values[n] = strtod(end + 1, &end);
        }
        n++;
        s = *end == ',' ? end + 1 : end;
    }
    return n;
}

int main(int argc, char **argv) {
    if (argc < 7) {
        fprintf(stderr, "usage: run_cs LIB GUID RESOURCE_URI STOP STEP VR_OUTS [VR=VALUE,...]\n");
        return 2;
    }
    void *lib = LOAD(argv[1]);
    if (!lib) {
        fprintf(stderr, "cannot load %s\n", argv[1]);
        return 4;
    }
    fmi2Component (*inst)(const char *, int, const char *, const char *, const fmi2CallbackFunctions *, int, int) =
        (fmi2Component (*)(const char *, int, const char *, const char *, const fmi2CallbackFunctions *, int, int))
            SYM(lib, "fmi2Instantiate");
    fmi2Status (*setup)(fmi2Component, int, double, double, int, double) =
        (fmi2Status (*)(fmi2Component, int, double, double, int, double))SYM(lib, "fmi2SetupExperiment");
    fmi2Status (*enter)(fmi2Component) = (fmi2Status (*)(fmi2Component))SYM(lib, "fmi2EnterInitializationMode");
    fmi2Status (*exit_)(fmi2Component) = (fmi2Status (*)(fmi2Component))SYM(lib, "fmi2ExitInitializationMode");
    fmi2Status (*step)(fmi2Component, double, double, int) =
        (fmi2Status (*)(fmi2Component, double, double, int))SYM(lib, "fmi2DoStep");
    fmi2Status (*getReal)(fmi2Component, const fmi2ValueReference *, size_t, double *) =
        (fmi2Status (*)(fmi2Component, const fmi2ValueReference *, size_t, double *))SYM(lib, "fmi2GetReal");
    fmi2Status (*setReal)(fmi2Component, const fmi2ValueReference *, size_t, const double *) =
        (fmi2Status (*)(fmi2Component, const fmi2ValueReference *, size_t, const double *))SYM(lib, "fmi2SetReal");
    fmi2Status (*term)(fmi2Component) = (fmi2Status (*)(fmi2Component))SYM(lib, "fmi2Terminate");
    void (*freeInst)(fmi2Component) = (void (*)(fmi2Component))SYM(lib, "fmi2FreeInstance");
    if (!inst || !setup || !enter || !exit_ || !step || !getReal || !setReal || !term || !freeInst) {
        fprintf(stderr, "missing fmi2 functions in %s\n", argv[1]);
        return 4;
    }
    double stop = atof(argv[4]), h = atof(argv[5]);
    fmi2ValueReference out[256], in[256];
    double values[256], got[256];
    int nout = parse_list(argv[6], out, NULL, 256), nin = argc > 7 ? parse_list(argv[7], in, values, 256) : 0;
    if (nout <= 0 || nin < 0 || !(h > 0)) {
        fprintf(stderr, "bad arguments\n");
        return 2;
    }
    fmi2CallbackFunctions cb = {logger, calloc, free, NULL, NULL};
    fmi2Component c = inst("run_cs", 1 /* fmi2CoSimulation */, argv[2], argv[3], &cb, 0, 0);
    if (!c) return 3;
    int status = 0;
    if ((status = setup(c, 0, 0.0, 0.0, 0, 0.0)) > 1 || (nin && (status = setReal(c, in, nin, values)) > 1)
        || (status = enter(c)) > 1 || (status = exit_(c)) > 1) {
        fprintf(stderr, "initialisation failed with status %d\n", status);
        freeInst(c);
        return 3;
    }
    long nsteps = (long)(stop / h + 0.5);
    for (long k = 0; k <= nsteps; k++) {
        double t = k * h;
        if (k > 0 && (status = step(c, (k - 1) * h, h, 1)) > 1) {
            fprintf(stderr, "fmi2DoStep at t = %.17g returned %d\n", (k - 1) * h, status);
            freeInst(c);
            return 3;
        }
        if ((status = getReal(c, out, nout, got)) > 1) {
            fprintf(stderr, "fmi2GetReal returned %d\n", status);
            freeInst(c);
            return 3;
        }
        printf("%.17g", t);
        for (int i = 0; i < nout; i++) printf(" %.17g", got[i]);
        printf("\n");
    }
    term(c);
    freeInst(c);
    UNLOAD(lib);
    return 0;
}
