/* What the compiled core (numba's code, emitted by llvmlite) needs besides numba's runtime
 * (nrt.cpp) and libm, in a library that has no Python:
 *
 * - numba's helpers the core calls: numba_nextafter, numba_attempt_nocopy_reshape;
 * - the names on numba's exception paths (numba_gil_ensure, numba_do_raise, PyErr_SetString ...).
 *   The core is written never to raise, so these must never be reached. If one is, it records
 *   the fact for the calling thread and returns; the FMI layer asks cs_shim_fault() after each
 *   call of the core, logs the fault and fails the call (fmi2Error).
 * - numba's runtime started when the library is loaded (NRT_MemSys_init: libc's allocator).
 *
 * None of these names is exported: the library's only exports are the fmi2 functions.
 */
#include <math.h>
#include <stddef.h>
#include <stdint.h>

#if defined(_WIN32)
#define CS_HIDDEN
#else
#define CS_HIDDEN __attribute__((visibility("hidden")))
#endif

static _Thread_local const char *cs_fault;

/* Whether a fault was recorded on this thread since the last call (1) or not (0); clears it. */
CS_HIDDEN int cs_shim_fault(void) {
    int faulted = cs_fault != NULL;
    cs_fault = NULL;
    return faulted;
}

static void fault(const char *what) {
    if (cs_fault == NULL) cs_fault = what;
}

/* ---- numba's helpers (numba/_helperlib.c) */
CS_HIDDEN double numba_nextafter(double a, double b) { return nextafter(a, b); }

/* numba/_helperlib.c's numba_attempt_nocopy_reshape, for the reshapes the core makes: of
 * C-contiguous arrays into C order. Anything else needs a copy (returns 0), which numba turns
 * into an exception: a fault. */
CS_HIDDEN int numba_attempt_nocopy_reshape(intptr_t nd, const intptr_t *dims, const intptr_t *strides,
                                           intptr_t newnd, const intptr_t *newdims, intptr_t *newstrides,
                                           intptr_t itemsize, int is_f_order) {
    intptr_t size = 1, newsize = 1, expect = itemsize, i;
    for (i = nd - 1; i >= 0; i--) {
        if (dims[i] != 1 && strides[i] != expect) return 0;
        expect *= dims[i];
        size *= dims[i];
    }
    for (i = 0; i < newnd; i++) newsize *= newdims[i];
    if (size != newsize || is_f_order) return 0;
    expect = itemsize;
    for (i = newnd - 1; i >= 0; i--) {
        newstrides[i] = expect;
        expect *= newdims[i];
    }
    return 1;
}

/* ---- numba's exception paths: never reached by design */
static char cs_dummy_object[64];
CS_HIDDEN void *PyExc_RuntimeError = cs_dummy_object;
CS_HIDDEN void *PyExc_SystemError = cs_dummy_object;
CS_HIDDEN void *PyExc_StopIteration = cs_dummy_object;
CS_HIDDEN void numba_gil_ensure(void *state) { (void)state; fault("an exception was raised"); }
CS_HIDDEN void numba_gil_release(void *state) { (void)state; }
CS_HIDDEN void numba_do_raise(void *excinfo) { (void)excinfo; fault("an exception was raised"); }
CS_HIDDEN void *numba_unpickle(const char *data, int n, const char *hashed) {
    (void)data; (void)n; (void)hashed;
    fault("an exception was raised");
    return cs_dummy_object;
}
CS_HIDDEN void *numba_runtime_build_excinfo_struct(void *a, void *b) {
    (void)a; (void)b;
    fault("an exception was raised");
    return cs_dummy_object;
}
CS_HIDDEN void PyErr_SetString(void *type, const char *message) { (void)type; (void)message; fault("an error was set"); }
CS_HIDDEN void PyErr_SetNone(void *type) { (void)type; fault("an error was set"); }
CS_HIDDEN void PyErr_Clear(void) {}
CS_HIDDEN void PyErr_WriteUnraisable(void *obj) { (void)obj; fault("an exception was raised"); }
CS_HIDDEN void *PyErr_Occurred(void) { return NULL; }
CS_HIDDEN void Py_DecRef(void *obj) { (void)obj; }
CS_HIDDEN void Py_IncRef(void *obj) { (void)obj; }
CS_HIDDEN void *PyUnicode_FromString(const char *s) { (void)s; return cs_dummy_object; }
CS_HIDDEN void *PyBytes_FromStringAndSize(const char *s, intptr_t n) { (void)s; (void)n; return cs_dummy_object; }
CS_HIDDEN void *PyUnicode_FromKindAndData(int kind, const void *data, intptr_t n) {
    (void)kind; (void)data; (void)n;
    return cs_dummy_object;
}
CS_HIDDEN intptr_t PyObject_Hash(void *obj) { (void)obj; return 0; }
CS_HIDDEN void *PyTuple_Pack(intptr_t n, ...) { (void)n; fault("an exception was raised"); return cs_dummy_object; }
CS_HIDDEN int PyGILState_Ensure(void) { fault("an exception was raised"); return 0; }
CS_HIDDEN void PyGILState_Release(int state) { (void)state; }

/* ---- glibc's symbol versions. glibc 2.29 gave exp, exp2, log, log2 and pow new versions; the
 * Linux library is linked with --wrap for them (fmu/native.py), and each wrapper calls the
 * GLIBC_2.2.5 version (the same computation with the old error handling), so that the library
 * needs nothing newer than glibc 2.17 (manylinux2014's floor). */
#if defined(__linux__) && defined(__x86_64__) && defined(CS_GLIBC_COMPAT)
#define CS_OLD(name, args, params)                                              \
    double cs_old_##name args;                                                  \
    __asm__(".symver cs_old_" #name "," #name "@GLIBC_2.2.5");                  \
    CS_HIDDEN double __wrap_##name args { return cs_old_##name params; }
CS_OLD(exp, (double x), (x))
CS_OLD(exp2, (double x), (x))
CS_OLD(log, (double x), (x))
CS_OLD(log2, (double x), (x))
CS_OLD(pow, (double x, double y), (x, y))
#endif

/* ---- numba's runtime, started once when the library is loaded */
void NRT_MemSys_init(void);
__attribute__((constructor)) static void cs_runtime_start(void) { NRT_MemSys_init(); }
