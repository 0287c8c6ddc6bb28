/* A minimal FMI 2.0 co-simulation host for benchmarks/bench_fmu.py, compiled by it with the
 * system's cc: what a C host pays for the FMU, without any host's own overhead. It loads an
 * extracted FMU's binary once, then runs REPEATS simulations from 0 to STOP at steps STEP,
 * each doStep followed by one fmi2GetReal of the outputs VR..., and prints one line per run:
 *
 *     run TOTAL INIT LOOP      seconds: fmi2Instantiate to fmi2FreeInstance; up to the end of
 *                              initialisation; the doStep + getReal loop
 *
 * then, on a last run, the loop's parts: "dostep S" (a loop of fmi2DoStep alone, seconds per
 * call), "getreal S" (fmi2GetReal of the outputs at one point, per call) and "parameter S"
 * (fmi2GetReal of the parameter VR_PARAM, which the slave answers in Python, per call).
 * The outputs of the first run (time, then VR... at each point) go to OUTFILE as doubles.
 * Exit status 0 on success, else the number of the step that failed (messages on stderr).
 *
 *     fmu_host LIB GUID RESOURCE_URI STOP STEP REPEATS OUTFILE VR_PARAM VR...
 */
#define _POSIX_C_SOURCE 200809L
#include <dlfcn.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <time.h>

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
    (void)env;
    char text[4096];
    va_list ap;
    va_start(ap, msg);
    vsnprintf(text, sizeof text, msg, ap);
    va_end(ap);
    if (s > 0) fprintf(stderr, "[%s %s %d] %s\n", name, cat ? cat : "NULL-CATEGORY", s, text);
}

static double now(void) {
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return ts.tv_sec + 1e-9 * ts.tv_nsec;
}

static void *sym(void *lib, const char *name) {
    void *f = dlsym(lib, name);
    if (!f) {
        fprintf(stderr, "fmu_host: %s not found\n", name);
        exit(90);
    }
    return f;
}

int main(int argc, char **argv) {
    if (argc < 10) {
        fprintf(stderr, "usage: fmu_host LIB GUID RESOURCE_URI STOP STEP REPEATS OUTFILE VR_PARAM VR...\n");
        return 2;
    }
    void *lib = dlopen(argv[1], RTLD_NOW | RTLD_LOCAL);
    if (!lib) {
        fprintf(stderr, "fmu_host: %s\n", dlerror());
        return 3;
    }
    fmi2Component (*inst)(const char *, int, const char *, const char *, const fmi2CallbackFunctions *, int, int) =
        sym(lib, "fmi2Instantiate");
    fmi2Status (*setup)(fmi2Component, int, double, double, int, double) = sym(lib, "fmi2SetupExperiment");
    fmi2Status (*enter)(fmi2Component) = sym(lib, "fmi2EnterInitializationMode");
    fmi2Status (*exit_)(fmi2Component) = sym(lib, "fmi2ExitInitializationMode");
    fmi2Status (*step)(fmi2Component, double, double, int) = sym(lib, "fmi2DoStep");
    fmi2Status (*getReal)(fmi2Component, const fmi2ValueReference *, size_t, double *) = sym(lib, "fmi2GetReal");
    fmi2Status (*term)(fmi2Component) = sym(lib, "fmi2Terminate");
    void (*freeInst)(fmi2Component) = sym(lib, "fmi2FreeInstance");

    const char *guid = argv[2], *uri = argv[3], *outfile = argv[7];
    double stop = atof(argv[4]), h = atof(argv[5]);
    int repeats = atoi(argv[6]);
    fmi2ValueReference param = (fmi2ValueReference)strtoul(argv[8], NULL, 10);
    size_t nvr = (size_t)(argc - 9);
    fmi2ValueReference *vr = malloc(nvr * sizeof *vr);
    for (size_t i = 0; i < nvr; i++) vr[i] = (fmi2ValueReference)strtoul(argv[9 + i], NULL, 10);
    long nsteps = (long)(stop / h + 0.5);
    double *rows = malloc((size_t)(nsteps + 1) * (nvr + 1) * sizeof *rows);
    fmi2CallbackFunctions cb = {logger, calloc, free, NULL, NULL};

    for (int r = 0; r <= repeats; r++) {   /* run `repeats` is the one split into parts */
        double t0 = now();
        fmi2Component c = inst("bench", 1, guid, uri, &cb, 0, 0);
        if (!c || setup(c, 1, 1e-10, 0.0, 0, 0.0) || enter(c) || exit_(c)) {
            fprintf(stderr, "fmu_host: initialisation failed\n");
            return 4;
        }
        double t1 = now();
        double *row = rows;
        if (r < repeats) {
            row[0] = 0.0;
            if (getReal(c, vr, nvr, row + 1)) return 5;
            for (long k = 0; k < nsteps; k++) {
                if (step(c, k * h, h, 1)) return (int)(k + 1 > 100 ? 100 : k + 1);
                row += nvr + 1;
                row[0] = (k + 1) * h;
                if (getReal(c, vr, nvr, row + 1)) return 6;
            }
            double t2 = now();
            term(c);
            freeInst(c);
            double t3 = now();
            printf("run %.9f %.9f %.9f\n", t3 - t0, t1 - t0, t2 - t1);
            if (r == 0) {
                FILE *f = fopen(outfile, "wb");
                if (!f || fwrite(rows, sizeof *rows, (size_t)(nsteps + 1) * (nvr + 1), f) == 0) return 7;
                fclose(f);
            }
        } else {
            double a = now();
            for (long k = 0; k < nsteps; k++)
                if (step(c, k * h, h, 1)) return 8;
            double b = now();
            for (long k = 0; k < nsteps; k++)
                if (getReal(c, vr, nvr, rows)) return 9;
            double d = now();
            double value;
            for (long k = 0; k < 1000; k++)
                if (getReal(c, &param, 1, &value)) return 10;
            double e = now();
            printf("dostep %.9g\ngetreal %.9g\nparameter %.9g\n", (b - a) / nsteps, (d - b) / nsteps, (e - d) / 1000);
            term(c);
            freeInst(c);
        }
    }
    free(rows);
    free(vr);
    dlclose(lib);
    return 0;
}
