/* The CableStation FMU's FMI 2.0 co-simulation layer: maps each FMI call onto the Python
 * slave (fmu_src/cablestation_fmu.py, a pythonfmu Fmi2Slave) and nothing more.
 *
 * It replaces pythonfmu 0.7.0's binary, whose behaviour in C/C++ hosts it mends:
 * - libpython is loaded here (dlopen, RTLD_GLOBAL), from the interpreter recorded in
 *   resources/python.json at build time, or from the python named by the environment
 *   variable CABLESTATION_PYTHON. pythonfmu's binary does not link libpython on Linux, so
 *   hosts fail with "undefined symbol: _Py_NoneStruct" unless they preload it
 *   (NTNU-IHB/PythonFMU#202, #187). No Python symbol is linked: every C-API function is
 *   resolved with dlsym into the table `py` below (the build links with --no-undefined).
 * - The interpreter is never finalised and nothing is registered to run at exit: finalising
 *   an embedded interpreter at process exit crashes in extension modules' clean-up (scipy's
 *   _uarray; see also NTNU-IHB/PythonFMU#213 on Py_Finalize and repeated instantiation).
 * - The GIL is released once the interpreter is initialised and taken around every call
 *   (PyGILState_Ensure/Release), so instances may live on any host thread.
 * - Every log message has a category (a NULL category aborts OMSimulator,
 *   OpenModelica/OMSimulator#1323), and '%' is escaped since hosts format the message.
 * - A Python exception becomes fmi2Error with its message logged; fmi2Fatal only when the
 *   instance cannot go on (fmi2Reset could not rebuild the slave).
 * - The host's logger is never called with the GIL held (a logger that waits for another
 *   thread that waits for the GIL would deadlock): messages raised while the GIL is held are
 *   passed on once it is released.
 *
 * Without Python (no GIL), from the arrays the slave shares (its native_layout; layouts NAT_*
 * and CTL_* below and in the slave): fmi2GetReal of the motion outputs, read from the buffer
 * the slave fills at each point; and, on the compiled path while the slave allows it
 * (ctl[CTL_FAST]), fmi2DoStep, as one call of the propagator's C-callable advance
 * (cablestation.compiled.advance_function). Anything else, or a failure, goes to the slave.
 *
 * Slave API used (pythonfmu's): setup_experiment, enter_initialization_mode,
 * exit_initialization_mode, do_step (True -> fmi2OK, False -> fmi2Discard), terminate,
 * get_/set_real, _integer, _boolean, _string (lists of value references), _get_fmu_state,
 * _set_fmu_state, _fmu_state_to_bytes, _fmu_state_from_bytes, the log_queue list of LogMsg,
 * and the attribute t (last successful time).
 */
#define _GNU_SOURCE
#include <Python.h>

#include <dlfcn.h>
#include <errno.h>
#include <fcntl.h>
#include <math.h>
#include <pthread.h>
#include <spawn.h>
#include <stdarg.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/wait.h>
#include <unistd.h>

#include "fmi2Functions.h"

extern char **environ;

/* ------------------------------------------------------------------ the Python C-API table */
#define PY_API(X)                                                                              \
    X(Py_IsInitialized) X(Py_GetVersion) X(PyPreConfig_InitIsolatedConfig) X(Py_PreInitialize) \
    X(PyConfig_InitIsolatedConfig) X(PyConfig_SetBytesString) X(Py_InitializeFromConfig)       \
    X(PyConfig_Clear) X(PyStatus_Exception) X(PyEval_SaveThread) X(PyGILState_Ensure)          \
    X(PyGILState_Release) X(PyImport_ImportModule) X(PyObject_GetAttrString)                   \
    X(PyObject_Call) X(PyObject_CallObject) X(Py_VaBuildValue) X(Py_BuildValue) X(PyDict_New)   \
    X(PyDict_SetItemString) X(PyTuple_New) X(PyList_New) X(PyList_SetItem) X(PyList_GetItem)   \
    X(PyList_Size) X(PyList_Insert) X(PyList_SetSlice) X(PySequence_Contains)                  \
    X(PyLong_FromUnsignedLong) X(PyLong_FromLong) X(PyLong_AsLong) X(PyFloat_FromDouble)       \
    X(PyFloat_AsDouble) X(PyBool_FromLong) X(PyUnicode_FromString) X(PyUnicode_AsUTF8AndSize)  \
    X(PyBytes_FromStringAndSize) X(PyBytes_AsStringAndSize) X(PyObject_IsTrue) X(PyObject_Str) \
    X(Py_DecRef) X(PyErr_Occurred) X(PyErr_Fetch) X(PyErr_Restore) X(PyErr_Clear) X(PyLong_AsVoidPtr)

#define PY_DECLARE(name) __typeof__(name) *name;
static struct { PY_API(PY_DECLARE) } py;
#undef PY_DECLARE

/* Python is set up once per process (and again after this library is unloaded and loaded:
 * then the interpreter already runs and only the table is filled in). */
static pthread_mutex_t py_lock = PTHREAD_MUTEX_INITIALIZER;
static int py_ready = 0;
static char py_error[16384] = "";
static char py_warning[1024] = "";   /* logged at each instantiation (a host's Python of another version) */

/* ------------------------------------------------------------------ the slave's shared arrays */
/* native (int64) at slave.native_layout: addresses of ctl, of the motion outputs' buffer and of
 * its value references (int64, -1: none), their number; the compiled advance and its two
 * array arguments (0 until the slave has them). ctl (double): the slave's time; may step
 * without Python; the buffer holds the outputs at that time; energy and H are (Python's). */
enum { NAT_CTL, NAT_OUT, NAT_VRS, NAT_NOUT, NAT_ADVANCE, NAT_ARRAYS, NAT_SCALARS };
enum { CTL_T, CTL_FAST, CTL_FRESH, CTL_INVARIANTS };
/* cablestation.compiled.advance_function's C function and its return codes */
typedef int64_t (*advance_fn)(void **arrays, double *scalars, double t1);
enum { ADVANCE_RAISED = 0, ADVANCE_DONE = 1, ADVANCE_FAILED = 2 };

/* ------------------------------------------------------------------ the instance */
typedef struct {
    fmi2Status status;
    const char *category;  /* one of CATEGORIES */
    char *text;            /* escaped */
} Message;

typedef struct {
    fmi2CallbackFunctions cb;
    char *name;
    char *resources;       /* the resources folder, a path */
    int visible;
    PyObject *cls;         /* the slave class */
    PyObject *slave;       /* NULL once unusable */
    PyObject *queue;       /* slave.log_queue */
    int logging_on;
    unsigned categories;   /* bit i: CATEGORIES[i] enabled */
    char **strings;        /* fmi2GetString's values, valid until the next call */
    size_t nstrings;
    int in_python;         /* > 0 while the GIL is held: messages wait in `held` */
    Message *held;
    size_t nheld, capheld;
    const int64_t *native; /* the slave's shared arrays (NULL: none, all through Python) */
    int32_t *slot;         /* value reference -> index in the outputs' buffer, -1: not there */
    size_t nslot;
} Instance;

static const char *CATEGORIES[] = {"logStatusWarning", "logStatusDiscard", "logStatusError",
                                   "logStatusFatal", "logAll"};
#define NCATEGORIES (sizeof CATEGORIES / sizeof CATEGORIES[0])
static const char *STATUS_CATEGORY[] = {"logAll", "logStatusWarning", "logStatusDiscard",
                                        "logStatusError", "logStatusFatal"};

static int category_index(const char *name) {
    for (size_t i = 0; i < NCATEGORIES; i++)
        if (name && strcmp(name, CATEGORIES[i]) == 0) return (int)i;
    return -1;
}

/* Passes a message to the host's logger. Warnings and worse always go; fmi2OK messages only
 * with logging on and their category enabled. The message is the format string ('%' escaped),
 * as hosts that take no variadic arguments (ctypes loggers) then show it unchanged. */
static void vlog(Instance *c, fmi2Status status, const char *category, const char *fmt, va_list ap) {
    if (!c || !c->cb.logger) return;
    if (status > fmi2Pending || status < fmi2OK) status = fmi2Error;
    int k = category_index(category);
    if (k < 0) category = STATUS_CATEGORY[status <= fmi2Fatal ? status : fmi2Error], k = category_index(category);
    if (status == fmi2OK && !(c->logging_on && (c->categories & (1u << k)))) return;
    char stack[1024], *msg = stack;
    va_list aq;
    va_copy(aq, ap);
    int n = vsnprintf(stack, sizeof stack, fmt, aq);
    va_end(aq);
    if (n < 0) return;
    if ((size_t)n >= sizeof stack) {
        msg = malloc((size_t)n + 1);
        if (!msg) return;
        vsnprintf(msg, (size_t)n + 1, fmt, ap);
    }
    size_t extra = 0;
    for (const char *p = msg; *p; p++) extra += (*p == '%');
    char *escaped = malloc(strlen(msg) + extra + 1);
    if (escaped) {
        char *q = escaped;
        for (const char *p = msg; *p; p++) {
            *q++ = *p;
            if (*p == '%') *q++ = '%';
        }
        *q = '\0';
        category = CATEGORIES[k];
        if (c->in_python > 0 && c->nheld == c->capheld) {
            size_t cap = c->capheld ? 2 * c->capheld : 8;
            Message *bigger = realloc(c->held, cap * sizeof *bigger);
            if (bigger) c->held = bigger, c->capheld = cap;
        }
        if (c->in_python > 0 && c->nheld < c->capheld) {
            c->held[c->nheld++] = (Message){status, category, escaped};
        } else {   /* GIL not held (or no memory to wait in: better now than lost) */
            c->cb.logger(c->cb.componentEnvironment, c->name ? c->name : "", status, category, escaped);
            free(escaped);
        }
    }
    if (msg != stack) free(msg);
}

/* Passes the messages held while the GIL was held to the host's logger (GIL not held). */
static void pass_held(Instance *c) {
    for (size_t i = 0; i < c->nheld; i++) {
        c->cb.logger(c->cb.componentEnvironment, c->name ? c->name : "", c->held[i].status, c->held[i].category,
                     c->held[i].text);
        free(c->held[i].text);
    }
    c->nheld = 0;
}

static void logf_(Instance *c, fmi2Status status, const char *category, const char *fmt, ...) {
    va_list ap;
    va_start(ap, fmt);
    vlog(c, status, category, fmt, ap);
    va_end(ap);
}

/* Logs with the category the host's callbacks would get before an Instance exists. */
static void log_early(const fmi2CallbackFunctions *cb, const char *name, const char *fmt, ...) {
    if (!cb || !cb->logger) return;
    Instance tmp;
    memset(&tmp, 0, sizeof tmp);
    tmp.cb = *cb;
    tmp.name = (char *)(name ? name : "");
    va_list ap;
    va_start(ap, fmt);
    vlog(&tmp, fmi2Error, "logStatusError", fmt, ap);
    va_end(ap);
}

/* ------------------------------------------------------------------ finding Python */
/* The string value of "key" in a flat JSON object (as written by python_info.py: UTF-8,
 * escapes \" \\ \/ and \uXXXX below 0x80 only). Returns 0 if found. */
static int json_string(const char *text, const char *key, char *out, size_t n) {
    char pattern[128];
    snprintf(pattern, sizeof pattern, "\"%s\"", key);
    const char *p = strstr(text, pattern);
    if (!p) return -1;
    p += strlen(pattern);
    while (*p == ' ' || *p == '\n' || *p == '\t' || *p == '\r') p++;
    if (*p++ != ':') return -1;
    while (*p == ' ' || *p == '\n' || *p == '\t' || *p == '\r') p++;
    if (*p++ != '"') return -1;
    size_t i = 0;
    for (; *p && *p != '"'; p++) {
        char ch = *p;
        if (ch == '\\') {
            p++;
            if (*p == 'u') {
                unsigned v = 0;
                if (sscanf(p + 1, "%4x", &v) != 1 || v >= 0x80) return -1;
                ch = (char)v;
                p += 4;
            } else if (*p == '"' || *p == '\\' || *p == '/') {
                ch = *p;
            } else {
                return -1;
            }
        }
        if (i + 1 >= n) return -1;
        out[i++] = ch;
    }
    if (*p != '"') return -1;
    out[i] = '\0';
    return 0;
}

static char *read_file(const char *path) {
    FILE *f = fopen(path, "rb");
    if (!f) return NULL;
    size_t cap = 4096, len = 0;
    char *buf = malloc(cap);
    while (buf) {
        size_t got = fread(buf + len, 1, cap - len - 1, f);
        len += got;
        if (got == 0) break;
        if (len + 1 >= cap) {
            char *bigger = realloc(buf, cap *= 2);
            if (!bigger) free(buf);
            buf = bigger;
        }
    }
    fclose(f);
    if (buf) buf[len] = '\0';
    return buf;
}

/* Runs `python python_info.py` (no shell) and returns its standard output. */
static char *probe_python(const char *python, const char *script) {
    int fd[2];
    if (pipe2(fd, O_CLOEXEC) != 0) return NULL;   /* no leak into a child another thread forks */
    posix_spawn_file_actions_t fa;
    posix_spawn_file_actions_init(&fa);
    posix_spawn_file_actions_adddup2(&fa, fd[1], 1);
    posix_spawn_file_actions_addclose(&fa, fd[0]);
    char *argv[] = {(char *)python, "-I", (char *)script, NULL};
    pid_t pid;
    int rc = posix_spawnp(&pid, python, &fa, NULL, argv, environ);   /* a bare name is looked up on PATH */
    posix_spawn_file_actions_destroy(&fa);
    close(fd[1]);
    if (rc != 0) {
        close(fd[0]);
        return NULL;
    }
    size_t cap = 4096, len = 0;
    char *buf = malloc(cap);
    for (;;) {
        if (!buf) break;
        ssize_t got = read(fd[0], buf + len, cap - len - 1);
        if (got < 0 && errno == EINTR) continue;
        if (got <= 0) break;
        len += (size_t)got;
        if (len + 1 >= cap) {
            char *bigger = realloc(buf, cap *= 2);
            if (!bigger) free(buf);
            buf = bigger;
        }
    }
    close(fd[0]);
    int wstatus = 0;
    while (waitpid(pid, &wstatus, 0) < 0 && errno == EINTR) {}
    if (!buf) return NULL;
    buf[len] = '\0';
    if (!WIFEXITED(wstatus) || WEXITSTATUS(wstatus) != 0) {
        free(buf);
        return NULL;
    }
    return buf;
}

static int resolve_api(void *handle) {
#define PY_RESOLVE(name)                                                                        \
    if (!(*(void **)&py.name = dlsym(handle, #name))) {                                         \
        snprintf(py_error, sizeof py_error, "libpython lacks %s", #name);                       \
        return -1;                                                                              \
    }
    PY_API(PY_RESOLVE)
#undef PY_RESOLVE
    return 0;
}

/* Loads and initialises Python once per process; 0 on success, else py_error says why. */
static int ensure_python(const char *resources) {
    pthread_mutex_lock(&py_lock);
    if (py_ready) {
        pthread_mutex_unlock(&py_lock);
        return 0;
    }
    char path[4096], libpython[4096] = "", executable[4096] = "", source[4200];
    char *info = NULL;
    const char *override = getenv("CABLESTATION_PYTHON");
    void *handle = NULL;
    /* RTLD_DEFAULT is NULL, so whether the process had a libpython is its own flag: loading
     * the recorded one beside it would mix two Python runtimes (a segfault in PyType_Ready). */
    int host_python = 0;
    py_error[0] = '\0';
    /* A Python host, or libpython already loaded by the process: use that one. */
    if (dlsym(RTLD_DEFAULT, "Py_IsInitialized")) {
        host_python = 1;
        handle = RTLD_DEFAULT;
        if (resolve_api(handle) != 0) goto done;
        if (py.Py_IsInitialized()) {
            /* The host's own interpreter runs the slave, with its own numpy and scipy. */
            const char *version = py.Py_GetVersion();
            char expected[16];
            snprintf(expected, sizeof expected, "%d.%d.", PY_MAJOR_VERSION, PY_MINOR_VERSION);
            if (strncmp(version, expected, strlen(expected)) != 0)
                snprintf(py_warning, sizeof py_warning,
                         "the host's Python is %.20s but this FMU's layer was built for Python %d.%d: the slave runs "
                         "in the host's interpreter, with its numpy and scipy; if it fails, run the host with "
                         "Python %d.%d", version, PY_MAJOR_VERSION, PY_MINOR_VERSION, PY_MAJOR_VERSION, PY_MINOR_VERSION);
            py_ready = 1;
            goto done;
        }
    }
    if (override && *override) {
        snprintf(path, sizeof path, "%s/python_info.py", resources);
        info = probe_python(override, path);
        snprintf(source, sizeof source, "CABLESTATION_PYTHON=%s", override);
        if (!info) {
            snprintf(py_error, sizeof py_error, "CABLESTATION_PYTHON=%s: could not run it as `python -I %s`",
                     override, path);
            goto done;
        }
    } else {
        snprintf(path, sizeof path, "%s/python.json", resources);
        info = read_file(path);
        snprintf(source, sizeof source, "%s", path);
        if (!info) {
            snprintf(py_error, sizeof py_error, "cannot read %s", path);
            goto done;
        }
    }
    if (json_string(info, "libpython", libpython, sizeof libpython) != 0 || !*libpython ||
        json_string(info, "executable", executable, sizeof executable) != 0 || !*executable) {
        snprintf(py_error, sizeof py_error,
                 "%s names no shared libpython for its Python (a Python built without --enable-shared?); "
                 "set CABLESTATION_PYTHON to a python that has one", source);
        goto done;
    }
    if (!host_python) {
        handle = dlopen(libpython, RTLD_NOW | RTLD_GLOBAL);
        if (!handle) {
            snprintf(py_error, sizeof py_error,
                     "cannot load %s (from %s): %s; set CABLESTATION_PYTHON to a python with numpy and scipy",
                     libpython, source, dlerror());
            goto done;
        }
        if (resolve_api(handle) != 0) goto done;
    }
    if (!py.Py_IsInitialized()) {
        const char *version = py.Py_GetVersion();
        char expected[16];
        snprintf(expected, sizeof expected, "%d.%d.", PY_MAJOR_VERSION, PY_MINOR_VERSION);
        if (strncmp(version, expected, strlen(expected)) != 0) {
            snprintf(py_error, sizeof py_error,
                     "the libpython loaded (%s) is Python %.20s but this FMU's layer was built for Python %d.%d; "
                     "use a python of that version", host_python ? "by the host" : libpython, version,
                     PY_MAJOR_VERSION, PY_MINOR_VERSION);
            goto done;
        }
        /* Isolated: the host's PYTHONPATH, PYTHONHOME and user site do not apply; no signal
         * handlers, and the process locale is left alone (UTF-8 mode instead). */
        PyPreConfig pre;
        py.PyPreConfig_InitIsolatedConfig(&pre);
        pre.utf8_mode = 1;
        pre.configure_locale = 0;
        PyStatus st = py.Py_PreInitialize(&pre);
        if (py.PyStatus_Exception(st)) {
            snprintf(py_error, sizeof py_error, "Python pre-initialisation failed: %s", st.err_msg ? st.err_msg : "?");
            goto done;
        }
        PyConfig config;
        py.PyConfig_InitIsolatedConfig(&config);
        config.install_signal_handlers = 0;
        /* program_name: Python finds its prefix and a venv's pyvenv.cfg (site-packages) as if
         * this executable were run. */
        st = py.PyConfig_SetBytesString(&config, &config.program_name, executable);
        if (!py.PyStatus_Exception(st)) st = py.Py_InitializeFromConfig(&config);
        py.PyConfig_Clear(&config);
        if (py.PyStatus_Exception(st)) {
            snprintf(py_error, sizeof py_error, "Python initialisation failed (%s): %s", executable,
                     st.err_msg ? st.err_msg : "?");
            goto done;
        }
        py.PyEval_SaveThread(); /* the GIL is taken per call from here on */
    }
    py_ready = 1;
done:
    free(info);
    pthread_mutex_unlock(&py_lock);
    return py_ready ? 0 : -1;
}

/* ------------------------------------------------------------------ calling the slave */
/* Around every use of Python on instance c; messages logged in between wait for GIL_END. */
#define GIL_BEGIN                                 \
    PyGILState_STATE gil_ = py.PyGILState_Ensure(); \
    c->in_python++
#define GIL_END                      \
    c->in_python--;                  \
    py.PyGILState_Release(gil_);     \
    if (!c->in_python) pass_held(c)

/* Passes the slave's queued log messages (pythonfmu LogMsg: status, category, msg) to the
 * host, then empties the queue (GIL held; a pending exception stays pending). */
static void drain_log(Instance *c) {
    if (!c->queue) return;
    PyObject *type, *value, *tb; /* a pending exception (from the call) is kept for the caller */
    py.PyErr_Fetch(&type, &value, &tb);
    Py_ssize_t n = py.PyList_Size(c->queue);
    if (n < 0) py.PyErr_Clear();
    for (Py_ssize_t i = 0; i < n; i++) {
        PyObject *m = py.PyList_GetItem(c->queue, i); /* borrowed */
        PyObject *status = m ? py.PyObject_GetAttrString(m, "status") : NULL;
        PyObject *category = m ? py.PyObject_GetAttrString(m, "category") : NULL;
        PyObject *text = m ? py.PyObject_GetAttrString(m, "msg") : NULL;
        PyObject *text_str = text ? py.PyObject_Str(text) : NULL;
        PyObject *cat_str = category ? py.PyObject_Str(category) : NULL;
        long s = status ? py.PyLong_AsLong(status) : (long)fmi2Error;
        const char *t = text_str ? py.PyUnicode_AsUTF8AndSize(text_str, NULL) : NULL;
        const char *cat = cat_str ? py.PyUnicode_AsUTF8AndSize(cat_str, NULL) : NULL;
        if (py.PyErr_Occurred()) py.PyErr_Clear();
        logf_(c, (fmi2Status)s, cat, "%s", t ? t : "(unreadable log message)");
        py.Py_DecRef(status);
        py.Py_DecRef(category);
        py.Py_DecRef(text);
        py.Py_DecRef(text_str);
        py.Py_DecRef(cat_str);
    }
    if (n > 0 && py.PyList_SetSlice(c->queue, 0, n, NULL) != 0) py.PyErr_Clear();
    py.PyErr_Restore(type, value, tb);
}

/* Logs the pending Python exception as `fn: message` (the slave's CableStationError, meant
 * for users) or `fn: Type: message` (anything else), and clears it (GIL held). */
static void log_exception(Instance *c, const char *fn, fmi2Status status) {
    PyObject *type = NULL, *value = NULL, *tb = NULL;
    py.PyErr_Fetch(&type, &value, &tb);
    PyObject *name = type ? py.PyObject_GetAttrString(type, "__name__") : NULL;
    PyObject *text = value ? py.PyObject_Str(value) : NULL;
    const char *n = name ? py.PyUnicode_AsUTF8AndSize(name, NULL) : NULL;
    const char *t = text ? py.PyUnicode_AsUTF8AndSize(text, NULL) : NULL;
    if (py.PyErr_Occurred()) py.PyErr_Clear();
    if (n && strcmp(n, "CableStationError") == 0)
        logf_(c, status, NULL, "%s: %s", fn, t ? t : "");
    else
        logf_(c, status, NULL, "%s: %s: %s", fn, n ? n : "exception", t ? t : "");
    py.Py_DecRef(name);
    py.Py_DecRef(text);
    py.Py_DecRef(type);
    py.Py_DecRef(value);
    py.Py_DecRef(tb);
}

/* slave.<method>(*args), args built by Py_BuildValue's `fmt` (a tuple format, "(...)").
 * Returns a new reference, or NULL after logging the exception (GIL held). */
static PyObject *call(Instance *c, const char *fn, const char *method, const char *fmt, ...) {
    PyObject *result = NULL;
    va_list ap;
    va_start(ap, fmt);
    PyObject *args = py.Py_VaBuildValue(fmt, ap);
    va_end(ap);
    PyObject *bound = args ? py.PyObject_GetAttrString(c->slave, method) : NULL;
    if (bound) result = py.PyObject_CallObject(bound, args);
    py.Py_DecRef(bound);
    py.Py_DecRef(args);
    drain_log(c);
    if (!result) log_exception(c, fn, fmi2Error);
    return result;
}

/* Every FMI function on an instance starts here: a usable instance, or fmi2Error. */
#define CHECK(c, fn)                                                                           \
    Instance *c = (Instance *)component;                                                      \
    if (!c) return fmi2Error;                                                                  \
    if (!c->slave) {                                                                           \
        logf_(c, fmi2Error, NULL, "%s: the instance is unusable after a fatal error; free it", fn); \
        return fmi2Error;                                                                      \
    }

static PyObject *vr_list(const fmi2ValueReference vr[], size_t nvr) {
    PyObject *list = py.PyList_New((Py_ssize_t)nvr);
    for (size_t i = 0; list && i < nvr; i++) {
        PyObject *v = py.PyLong_FromUnsignedLong(vr[i]);
        if (!v || py.PyList_SetItem(list, (Py_ssize_t)i, v) != 0) {
            py.Py_DecRef(list);
            return NULL;
        }
    }
    return list;
}

/* slave.get_<kind>(vrs) -> a list of nvr values, or NULL after logging (GIL held). */
static PyObject *get_values(Instance *c, const char *fn, const char *method, const fmi2ValueReference vr[],
                            size_t nvr) {
    PyObject *vrs = vr_list(vr, nvr);
    PyObject *values = vrs ? call(c, fn, method, "(O)", vrs) : NULL;
    py.Py_DecRef(vrs);
    if (values && py.PyList_Size(values) != (Py_ssize_t)nvr) {
        if (py.PyErr_Occurred()) py.PyErr_Clear();
        logf_(c, fmi2Error, NULL, "%s: the slave returned no list of %zu values", fn, nvr);
        py.Py_DecRef(values);
        return NULL;
    }
    if (!vrs && py.PyErr_Occurred()) log_exception(c, fn, fmi2Error);
    return values;
}

/* slave.set_<kind>(vrs, values) with `values` a new list (stolen); status of the call. */
static fmi2Status set_values(Instance *c, const char *fn, const char *method, const fmi2ValueReference vr[],
                             size_t nvr, PyObject *values) {
    PyObject *vrs = values ? vr_list(vr, nvr) : NULL;
    PyObject *r = vrs ? call(c, fn, method, "(OO)", vrs, values) : NULL;
    if (!vrs && py.PyErr_Occurred()) log_exception(c, fn, fmi2Error);
    py.Py_DecRef(vrs);
    py.Py_DecRef(values);
    py.Py_DecRef(r);
    return r ? fmi2OK : fmi2Error;
}

static void free_strings(Instance *c) {
    for (size_t i = 0; i < c->nstrings; i++) free(c->strings[i]);
    free(c->strings);
    c->strings = NULL;
    c->nstrings = 0;
}

/* The slave's shared arrays (slave.native_layout) and the value reference -> buffer slot map
 * (GIL held). Without them every call goes through Python, as it may. */
static void read_layout(Instance *c) {
    free(c->slot);
    c->slot = NULL, c->nslot = 0, c->native = NULL;
    PyObject *a = py.PyObject_GetAttrString(c->slave, "native_layout");
    const int64_t *nat = a ? py.PyLong_AsVoidPtr(a) : NULL;
    py.Py_DecRef(a);
    if (py.PyErr_Occurred()) py.PyErr_Clear();
    if (!nat) {
        logf_(c, fmi2Warning, NULL, "the slave shares no arrays (native_layout): every call goes through Python");
        return;
    }
    const int64_t *vrs = (const int64_t *)(intptr_t)nat[NAT_VRS];
    size_t n = (size_t)nat[NAT_NOUT], top = 0;
    for (size_t i = 0; i < n; i++)
        if (vrs[i] >= 0 && (size_t)vrs[i] + 1 > top) top = (size_t)vrs[i] + 1;
    c->slot = malloc((top ? top : 1) * sizeof *c->slot);
    if (!c->slot) return;
    for (size_t v = 0; v < top; v++) c->slot[v] = -1;
    for (size_t i = 0; i < n; i++)
        if (vrs[i] >= 0) c->slot[vrs[i]] = (int32_t)i;
    c->nslot = top;
    c->native = nat;
}

/* A new slave: cls(instance_name=..., resources=..., visible=...), its log queue and its
 * shared arrays. */
static int new_slave(Instance *c, int visible) {
    PyObject *kwargs = py.PyDict_New(), *args = py.PyTuple_New(0);
    PyObject *name = py.PyUnicode_FromString(c->name), *res = py.PyUnicode_FromString(c->resources);
    PyObject *vis = py.PyBool_FromLong(visible);
    PyObject *slave = NULL;
    if (kwargs && args && name && res && vis && py.PyDict_SetItemString(kwargs, "instance_name", name) == 0 &&
        py.PyDict_SetItemString(kwargs, "resources", res) == 0 &&
        py.PyDict_SetItemString(kwargs, "visible", vis) == 0)
        slave = py.PyObject_Call(c->cls, args, kwargs);
    py.Py_DecRef(kwargs), py.Py_DecRef(args), py.Py_DecRef(name), py.Py_DecRef(res), py.Py_DecRef(vis);
    if (!slave) return -1;
    PyObject *queue = py.PyObject_GetAttrString(slave, "log_queue");
    if (!queue) {
        py.Py_DecRef(slave);
        return -1;
    }
    py.Py_DecRef(c->slave);
    py.Py_DecRef(c->queue);
    c->slave = slave;
    c->queue = queue;
    read_layout(c);
    return 0;
}

/* file:///a/b%20c or file:/a/b -> /a/b c (malloc'd), or NULL. */
static char *uri_to_path(const char *uri) {
    if (!uri) return NULL;
    const char *p = uri;
    if (strncmp(p, "file://", 7) == 0) {
        p += 7;
        if (strncmp(p, "localhost/", 10) == 0) p += 9;
    } else if (strncmp(p, "file:", 5) == 0) {
        p += 5;
    }
    if (*p != '/') return NULL;
    char *out = malloc(strlen(p) + 1), *q = out;
    if (!out) return NULL;
    for (; *p; p++) {
        unsigned v;
        if (*p == '%' && sscanf(p + 1, "%2x", &v) == 1) {
            *q++ = (char)v;
            p += 2;
        } else {
            *q++ = *p;
        }
    }
    while (q > out + 1 && q[-1] == '/') q--;
    *q = '\0';
    return out;
}

static void free_instance(Instance *c) {
    free_strings(c);
    pass_held(c);
    free(c->held);
    free(c->slot);
    free(c->name);
    free(c->resources);
    free(c);
}

/* ------------------------------------------------------------------ FMI 2.0 common functions */
const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Status fmi2SetDebugLogging(fmi2Component component, fmi2Boolean loggingOn, size_t nCategories,
                               const fmi2String categories[]) {
    Instance *c = (Instance *)component;
    if (!c) return fmi2Error;
    unsigned mask = nCategories ? 0u : (1u << NCATEGORIES) - 1;
    for (size_t i = 0; i < nCategories; i++) {
        int k = category_index(categories ? categories[i] : NULL);
        if (k < 0) {
            logf_(c, fmi2Error, NULL, "fmi2SetDebugLogging: unknown log category %s",
                  categories && categories[i] ? categories[i] : "(NULL)");
            return fmi2Error;
        }
        mask |= 1u << k;
    }
    c->logging_on = loggingOn != fmi2False;
    c->categories = mask;
    return fmi2OK;
}

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation, const fmi2CallbackFunctions *functions,
                              fmi2Boolean visible, fmi2Boolean loggingOn) {
    if (!functions || !functions->logger) return NULL;
    const char *name = instanceName ? instanceName : "";
    if (fmuType != fmi2CoSimulation) {
        log_early(functions, name, "fmi2Instantiate: this FMU is for co-simulation only");
        return NULL;
    }
    Instance *c = calloc(1, sizeof *c);
    if (!c) return NULL;
    c->cb = *functions;
    c->name = strdup(name);
    c->resources = uri_to_path(fmuResourceLocation);
    c->logging_on = loggingOn != fmi2False;
    c->categories = (1u << NCATEGORIES) - 1;
    c->visible = visible != fmi2False;
    if (!c->name || !c->resources) {
        log_early(functions, name, "fmi2Instantiate: resource location %s is not a file URI",
                  fmuResourceLocation ? fmuResourceLocation : "(NULL)");
        free_instance(c);
        return NULL;
    }
    char path[4096], module[512], cls[256], guid[128];
    snprintf(path, sizeof path, "%s/python.json", c->resources);
    char *info = read_file(path);
    if (!info || json_string(info, "module", module, sizeof module) != 0 ||
        json_string(info, "class", cls, sizeof cls) != 0 || json_string(info, "guid", guid, sizeof guid) != 0) {
        log_early(functions, name, "fmi2Instantiate: cannot read module, class and guid from %s", path);
        free(info);
        free_instance(c);
        return NULL;
    }
    free(info);
    if (!fmuGUID || strcmp(fmuGUID, guid) != 0) {
        log_early(functions, name, "fmi2Instantiate: GUID %s does not match this FMU's %s",
                  fmuGUID ? fmuGUID : "(NULL)", guid);
        free_instance(c);
        return NULL;
    }
    if (ensure_python(c->resources) != 0) {
        log_early(functions, name, "fmi2Instantiate: no Python for the FMU: %s", py_error);
        free_instance(c);
        return NULL;
    }
    if (*py_warning) logf_(c, fmi2Warning, NULL, "fmi2Instantiate: %s", py_warning);
    int ok = 0;
    GIL_BEGIN;
    PyObject *sys = py.PyImport_ImportModule("sys");
    PyObject *sys_path = sys ? py.PyObject_GetAttrString(sys, "path") : NULL;
    PyObject *res = py.PyUnicode_FromString(c->resources);
    int present = (sys_path && res) ? py.PySequence_Contains(sys_path, res) : -1;
    if (present == 0) present = py.PyList_Insert(sys_path, 0, res) == 0 ? 1 : -1;
    PyObject *mod = present == 1 ? py.PyImport_ImportModule(module) : NULL;
    c->cls = mod ? py.PyObject_GetAttrString(mod, cls) : NULL;
    if (c->cls && new_slave(c, c->visible) == 0) {
        drain_log(c);
        ok = 1;
    } else {
        drain_log(c);
        log_exception(c, "fmi2Instantiate", fmi2Error);
    }
    py.Py_DecRef(mod), py.Py_DecRef(res), py.Py_DecRef(sys_path), py.Py_DecRef(sys);
    if (!ok) {
        py.Py_DecRef(c->cls);
        py.Py_DecRef(c->slave);
        py.Py_DecRef(c->queue);
    }
    GIL_END;
    if (!ok) {
        free_instance(c);
        return NULL;
    }
    return c;
}

/* Python's sys.stdout and sys.stderr flushed: the interpreter is never finalised, so what they
 * hold would be lost at process exit (GIL held). */
static void flush_python_streams(void) {
    PyObject *type, *value, *tb;
    py.PyErr_Fetch(&type, &value, &tb);
    PyObject *sys = py.PyImport_ImportModule("sys");
    for (int i = 0; sys && i < 2; i++) {
        PyObject *stream = py.PyObject_GetAttrString(sys, i ? "stderr" : "stdout");
        PyObject *flush = stream ? py.PyObject_GetAttrString(stream, "flush") : NULL;
        PyObject *r = flush ? py.PyObject_CallObject(flush, NULL) : NULL;
        py.Py_DecRef(r), py.Py_DecRef(flush), py.Py_DecRef(stream);
    }
    py.Py_DecRef(sys);
    if (py.PyErr_Occurred()) py.PyErr_Clear();   /* no stream (None) or a closed one: nothing to keep */
    py.PyErr_Restore(type, value, tb);
}

void fmi2FreeInstance(fmi2Component component) {
    Instance *c = (Instance *)component;
    if (!c) return;
    GIL_BEGIN;
    flush_python_streams();
    py.Py_DecRef(c->slave);
    py.Py_DecRef(c->queue);
    py.Py_DecRef(c->cls);
    GIL_END;
    free_instance(c);
}

fmi2Status fmi2SetupExperiment(fmi2Component component, fmi2Boolean toleranceDefined, fmi2Real tolerance,
                               fmi2Real startTime, fmi2Boolean stopTimeDefined, fmi2Real stopTime) {
    CHECK(c, "fmi2SetupExperiment");
    GIL_BEGIN;
    PyObject *stop = stopTimeDefined ? py.PyFloat_FromDouble(stopTime) : py.Py_BuildValue("");
    PyObject *tol = toleranceDefined ? py.PyFloat_FromDouble(tolerance) : py.Py_BuildValue("");
    PyObject *r = (stop && tol) ? call(c, "fmi2SetupExperiment", "setup_experiment", "(dOO)", startTime, stop, tol)
                                : NULL;
    py.Py_DecRef(stop), py.Py_DecRef(tol), py.Py_DecRef(r);
    GIL_END;
    return r ? fmi2OK : fmi2Error;
}

static fmi2Status call_simple(fmi2Component component, const char *fn, const char *method) {
    CHECK(c, fn);
    GIL_BEGIN;
    PyObject *r = call(c, fn, method, "()");
    py.Py_DecRef(r);
    GIL_END;
    return r ? fmi2OK : fmi2Error;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c) {
    return call_simple(c, "fmi2EnterInitializationMode", "enter_initialization_mode");
}
fmi2Status fmi2ExitInitializationMode(fmi2Component c) {
    return call_simple(c, "fmi2ExitInitializationMode", "exit_initialization_mode");
}
fmi2Status fmi2Terminate(fmi2Component component) {
    fmi2Status status = call_simple(component, "fmi2Terminate", "terminate");
    Instance *c = (Instance *)component;
    if (c && c->slave) {
        GIL_BEGIN;
        flush_python_streams();
        GIL_END;
    }
    return status;
}

fmi2Status fmi2Reset(fmi2Component component) {
    Instance *c = (Instance *)component;
    if (!c) return fmi2Error;
    fmi2Status status = fmi2OK;
    GIL_BEGIN;
    if (new_slave(c, c->visible) != 0) {
        log_exception(c, "fmi2Reset", fmi2Fatal);
        py.Py_DecRef(c->slave);
        py.Py_DecRef(c->queue);
        c->slave = c->queue = NULL;
        c->native = NULL;
        status = fmi2Fatal;
    }
    drain_log(c);
    GIL_END;
    return status;
}

/* fmi2GetReal/Integer/Boolean: one call of the slave's getter for all the references; `store`
 * converts item i of its list into the host's array (GIL held). */
typedef void (*store_fn)(void *value, size_t i, PyObject *item);
static void store_real(void *v, size_t i, PyObject *o) { ((fmi2Real *)v)[i] = py.PyFloat_AsDouble(o); }
static void store_integer(void *v, size_t i, PyObject *o) { ((fmi2Integer *)v)[i] = (fmi2Integer)py.PyLong_AsLong(o); }
static void store_boolean(void *v, size_t i, PyObject *o) {
    ((fmi2Boolean *)v)[i] = py.PyObject_IsTrue(o) > 0 ? fmi2True : fmi2False;
}

static fmi2Status get_into(fmi2Component component, const char *fn, const char *method, const fmi2ValueReference vr[],
                           size_t nvr, void *value, store_fn store) {
    CHECK(c, fn);
    if (nvr == 0) return fmi2OK;
    fmi2Status status = fmi2OK;
    GIL_BEGIN;
    PyObject *values = get_values(c, fn, method, vr, nvr);
    for (size_t i = 0; values && i < nvr && !py.PyErr_Occurred(); i++)
        store(value, i, py.PyList_GetItem(values, (Py_ssize_t)i));
    if (!values || py.PyErr_Occurred()) {
        if (values) log_exception(c, fn, fmi2Error);
        status = fmi2Error;
    }
    py.Py_DecRef(values);
    GIL_END;
    return status;
}

/* fmi2GetReal of motion outputs only, at a point whose outputs the buffer holds: from the
 * buffer, without Python. 1 if served. */
static int outputs_from_buffer(const Instance *c, const fmi2ValueReference vr[], size_t nvr, fmi2Real value[]) {
    if (!c->native || !vr || !value) return 0;
    const double *ctl = (const double *)(intptr_t)c->native[NAT_CTL];
    const double *buffer = (const double *)(intptr_t)c->native[NAT_OUT];
    if (ctl[CTL_FRESH] == 0.0) return 0;
    for (size_t i = 0; i < nvr; i++) {
        if (vr[i] >= c->nslot || c->slot[vr[i]] < 0) return 0;
        value[i] = buffer[c->slot[vr[i]]];
    }
    return 1;
}

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Real value[]) {
    const Instance *inst = (const Instance *)c;
    if (inst && inst->slave && outputs_from_buffer(inst, vr, nvr, value)) return fmi2OK;
    return get_into(c, "fmi2GetReal", "get_real", vr, nvr, value, store_real);
}

fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Integer value[]) {
    return get_into(c, "fmi2GetInteger", "get_integer", vr, nvr, value, store_integer);
}

fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Boolean value[]) {
    return get_into(c, "fmi2GetBoolean", "get_boolean", vr, nvr, value, store_boolean);
}

fmi2Status fmi2GetString(fmi2Component component, const fmi2ValueReference vr[], size_t nvr, fmi2String value[]) {
    CHECK(c, "fmi2GetString");
    if (nvr == 0) return fmi2OK;
    fmi2Status status = fmi2OK;
    free_strings(c);
    GIL_BEGIN;
    PyObject *values = get_values(c, "fmi2GetString", "get_string", vr, nvr);
    c->strings = values ? calloc(nvr, sizeof *c->strings) : NULL;
    for (size_t i = 0; c->strings && i < nvr; i++) {
        PyObject *s = py.PyObject_Str(py.PyList_GetItem(values, (Py_ssize_t)i));
        const char *u = s ? py.PyUnicode_AsUTF8AndSize(s, NULL) : NULL;
        c->strings[i] = strdup(u ? u : "");
        c->nstrings = i + 1;
        value[i] = c->strings[i];
        py.Py_DecRef(s);
    }
    if (!values || !c->strings || py.PyErr_Occurred()) {
        if (values) log_exception(c, "fmi2GetString", fmi2Error);
        status = fmi2Error;
    }
    py.Py_DecRef(values);
    GIL_END;
    return status;
}

/* fmi2SetReal/Integer/Boolean/String: the values as one Python list, handed to the slave's
 * setter; `item` converts value i (GIL held; NULL on failure, with the exception set). */
typedef PyObject *(*item_fn)(const void *value, size_t i);
static PyObject *real_item(const void *v, size_t i) { return py.PyFloat_FromDouble(((const fmi2Real *)v)[i]); }
static PyObject *integer_item(const void *v, size_t i) { return py.PyLong_FromLong(((const fmi2Integer *)v)[i]); }
static PyObject *boolean_item(const void *v, size_t i) { return py.PyBool_FromLong(((const fmi2Boolean *)v)[i]); }
static PyObject *string_item(const void *v, size_t i) {
    fmi2String text = ((const fmi2String *)v)[i];
    return py.PyUnicode_FromString(text ? text : "");
}

static fmi2Status set_from(fmi2Component component, const char *fn, const char *method, const fmi2ValueReference vr[],
                           size_t nvr, const void *value, item_fn item) {
    CHECK(c, fn);
    if (nvr == 0) return fmi2OK;
    GIL_BEGIN;
    PyObject *values = py.PyList_New((Py_ssize_t)nvr);
    for (size_t i = 0; values && i < nvr; i++) {
        PyObject *o = item(value, i);
        if (!o) {               /* out of memory: never hand the slave a list with holes */
            py.Py_DecRef(values);
            values = NULL;
            log_exception(c, fn, fmi2Error);
            break;
        }
        py.PyList_SetItem(values, (Py_ssize_t)i, o);
    }
    fmi2Status status = set_values(c, fn, method, vr, nvr, values);
    GIL_END;
    return status;
}

fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Real value[]) {
    return set_from(c, "fmi2SetReal", "set_real", vr, nvr, value, real_item);
}

fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Integer value[]) {
    return set_from(c, "fmi2SetInteger", "set_integer", vr, nvr, value, integer_item);
}

fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Boolean value[]) {
    return set_from(c, "fmi2SetBoolean", "set_boolean", vr, nvr, value, boolean_item);
}

fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2String value[]) {
    return set_from(c, "fmi2SetString", "set_string", vr, nvr, value, string_item);
}

/* FMU states are the slave's state objects (JSON-serialisable dicts), held by reference. */
fmi2Status fmi2GetFMUstate(fmi2Component component, fmi2FMUstate *state) {
    CHECK(c, "fmi2GetFMUstate");
    if (!state) return fmi2Error;
    GIL_BEGIN;
    PyObject *s = call(c, "fmi2GetFMUstate", "_get_fmu_state", "()");
    if (s) *state = s;   /* *state is an output here, possibly uninitialised: never released */
    GIL_END;
    return s ? fmi2OK : fmi2Error;
}

fmi2Status fmi2SetFMUstate(fmi2Component component, fmi2FMUstate state) {
    CHECK(c, "fmi2SetFMUstate");
    if (!state) {
        logf_(c, fmi2Error, NULL, "fmi2SetFMUstate: no state given");
        return fmi2Error;
    }
    GIL_BEGIN;
    PyObject *r = call(c, "fmi2SetFMUstate", "_set_fmu_state", "(O)", (PyObject *)state);
    py.Py_DecRef(r);
    GIL_END;
    return r ? fmi2OK : fmi2Error;
}

fmi2Status fmi2FreeFMUstate(fmi2Component component, fmi2FMUstate *state) {
    Instance *c = (Instance *)component;
    if (!c || !state) return fmi2Error;
    if (*state) {
        GIL_BEGIN;
        py.Py_DecRef((PyObject *)*state);
        GIL_END;
        *state = NULL;
    }
    return fmi2OK;
}

/* The serialised state: slave._fmu_state_to_bytes(state), a bytes object (new reference). */
static PyObject *state_bytes(Instance *c, const char *fn, fmi2FMUstate state, char **data, Py_ssize_t *size) {
    PyObject *b = state ? call(c, fn, "_fmu_state_to_bytes", "(O)", (PyObject *)state) : NULL;
    if (b && py.PyBytes_AsStringAndSize(b, data, size) != 0) {
        log_exception(c, fn, fmi2Error);
        py.Py_DecRef(b);
        b = NULL;
    }
    return b;
}

fmi2Status fmi2SerializedFMUstateSize(fmi2Component component, fmi2FMUstate state, size_t *size) {
    CHECK(c, "fmi2SerializedFMUstateSize");
    char *data;
    Py_ssize_t n = 0;
    GIL_BEGIN;
    PyObject *b = state_bytes(c, "fmi2SerializedFMUstateSize", state, &data, &n);
    if (b && size) *size = (size_t)n;
    py.Py_DecRef(b);
    GIL_END;
    return b && size ? fmi2OK : fmi2Error;
}

fmi2Status fmi2SerializeFMUstate(fmi2Component component, fmi2FMUstate state, fmi2Byte serializedState[],
                                 size_t size) {
    CHECK(c, "fmi2SerializeFMUstate");
    char *data;
    Py_ssize_t n = 0;
    fmi2Status status = fmi2Error;
    GIL_BEGIN;
    PyObject *b = state_bytes(c, "fmi2SerializeFMUstate", state, &data, &n);
    if (b && (size_t)n <= size && serializedState) {
        memcpy(serializedState, data, (size_t)n);
        status = fmi2OK;
    } else if (b) {
        logf_(c, fmi2Error, NULL, "fmi2SerializeFMUstate: the state takes %zd bytes, %zu given", n, size);
    }
    py.Py_DecRef(b);
    GIL_END;
    return status;
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component component, const fmi2Byte serializedState[], size_t size,
                                   fmi2FMUstate *state) {
    CHECK(c, "fmi2DeSerializeFMUstate");
    if (!state || !serializedState) return fmi2Error;
    GIL_BEGIN;
    PyObject *b = py.PyBytes_FromStringAndSize(serializedState, (Py_ssize_t)size);
    PyObject *s = b ? call(c, "fmi2DeSerializeFMUstate", "_fmu_state_from_bytes", "(O)", b) : NULL;
    if (!b) log_exception(c, "fmi2DeSerializeFMUstate", fmi2Error);
    py.Py_DecRef(b);
    if (s) {
        py.Py_DecRef((PyObject *)*state);
        *state = s;
    }
    GIL_END;
    return s ? fmi2OK : fmi2Error;
}

static fmi2Status unsupported(fmi2Component component, const char *fn, const char *why) {
    CHECK(c, fn);
    logf_(c, fmi2Error, NULL, "%s: not supported (%s)", fn, why);
    return fmi2Error;
}

fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference vUnknown_ref[], size_t nUnknown,
                                        const fmi2ValueReference vKnown_ref[], size_t nKnown,
                                        const fmi2Real dvKnown[], fmi2Real dvUnknown[]) {
    (void)vUnknown_ref, (void)nUnknown, (void)vKnown_ref, (void)nKnown, (void)dvKnown, (void)dvUnknown;
    return unsupported(c, "fmi2GetDirectionalDerivative", "providesDirectionalDerivative is false");
}

/* ------------------------------------------------------------------ FMI 2.0 co-simulation */
fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                       const fmi2Integer order[], const fmi2Real value[]) {
    (void)vr, (void)nvr, (void)order, (void)value;
    return unsupported(c, "fmi2SetRealInputDerivatives", "canInterpolateInputs is false");
}

fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                        const fmi2Integer order[], fmi2Real value[]) {
    (void)vr, (void)nvr, (void)order, (void)value;
    return unsupported(c, "fmi2GetRealOutputDerivatives", "maxOutputDerivativeOrder is 0");
}

/* The step as one call of the compiled advance, without Python, when the slave allows it and
 * the step is one it would take (from its time, of a finite positive size; otherwise it says
 * why). Returns the compiled advance's code, or -1 if not taken. */
static int64_t step_natively(const Instance *c, double t0, double h) {
    const int64_t *nat = c->native;
    if (!nat || !nat[NAT_ADVANCE]) return -1;
    double *ctl = (double *)(intptr_t)nat[NAT_CTL];
    double t = ctl[CTL_T], scale = fabs(t) > 1.0 ? fabs(t) : 1.0;   /* the slave's own test */
    if (ctl[CTL_FAST] == 0.0 || !isfinite(t0) || !isfinite(h) || !(h > 0.0) || fabs(t0 - t) > 1e-9 * scale)
        return -1;
    double t1 = t0 + h;
    int64_t code = ((advance_fn)(intptr_t)nat[NAT_ADVANCE])((void **)(intptr_t)nat[NAT_ARRAYS],
                                                            (double *)(intptr_t)nat[NAT_SCALARS], t1);
    if (code == ADVANCE_DONE) {
        ctl[CTL_T] = t1;
        ctl[CTL_FRESH] = 1.0;
        ctl[CTL_INVARIANTS] = 0.0;
    }
    return code;
}

fmi2Status fmi2DoStep(fmi2Component component, fmi2Real currentCommunicationPoint, fmi2Real communicationStepSize,
                      fmi2Boolean noSetFMUStatePriorToCurrentPoint) {
    (void)noSetFMUStatePriorToCurrentPoint;
    CHECK(c, "fmi2DoStep");
    int64_t code = step_natively(c, currentCommunicationPoint, communicationStepSize);
    if (code == ADVANCE_DONE) return fmi2OK;
    fmi2Status status = fmi2Error;
    GIL_BEGIN;
    /* not taken: the slave steps; failed or raised: the slave says why (and stays at t0) */
    PyObject *r = code < 0 ? call(c, "fmi2DoStep", "do_step", "(dd)", currentCommunicationPoint, communicationStepSize)
                           : call(c, "fmi2DoStep", "_native_failed", "(ddL)", currentCommunicationPoint,
                                  communicationStepSize, (long long)code);
    if (r) {
        int t = py.PyObject_IsTrue(r);
        if (t < 0) log_exception(c, "fmi2DoStep", fmi2Error);
        else status = t ? fmi2OK : fmi2Discard; /* False: the slave stays at the last good point */
    }
    py.Py_DecRef(r);
    GIL_END;
    return status;
}

fmi2Status fmi2CancelStep(fmi2Component c) {
    return unsupported(c, "fmi2CancelStep", "fmi2DoStep never returns fmi2Pending");
}

/* FMI 2.0.2, 4.2.3: the statuses this slave gives (fmi2DoStep never returns fmi2Pending, so none
 * of a pending step); any other is answered fmi2Discard. One row per getter. */
enum { Q_STATUS, Q_REAL, Q_INTEGER, Q_BOOLEAN, Q_STRING };
static const struct {
    const char *fn;
    int kind; /* the one fmi2StatusKind answered, -1: none */
    const char *available;
} STATUS_QUERIES[] = {
    [Q_STATUS] = {"fmi2GetStatus", -1, "none (fmi2DoStep never returns fmi2Pending)"},
    [Q_REAL] = {"fmi2GetRealStatus", fmi2LastSuccessfulTime, "fmi2LastSuccessfulTime"},
    [Q_INTEGER] = {"fmi2GetIntegerStatus", -1, "none (no integer status is defined)"},
    [Q_BOOLEAN] = {"fmi2GetBooleanStatus", fmi2Terminated, "fmi2Terminated"},
    [Q_STRING] = {"fmi2GetStringStatus", -1, "none (fmi2DoStep never returns fmi2Pending)"},
};

/* fmi2OK if getter q can answer kind s into value, else the status it returns (logged). */
static fmi2Status status_query(fmi2Component component, int q, fmi2StatusKind s, const void *value) {
    CHECK(c, STATUS_QUERIES[q].fn);
    if ((int)s == STATUS_QUERIES[q].kind && value) return fmi2OK;
    logf_(c, fmi2Discard, NULL, "%s: no such status (available: %s)", STATUS_QUERIES[q].fn,
          STATUS_QUERIES[q].available);
    return fmi2Discard;
}

fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *value) {
    return status_query(c, Q_STATUS, s, value);
}

fmi2Status fmi2GetRealStatus(fmi2Component component, const fmi2StatusKind s, fmi2Real *value) {
    fmi2Status status = status_query(component, Q_REAL, s, value);
    Instance *c = (Instance *)component;
    if (status != fmi2OK) return status;
    if (c->native) {   /* the slave's time, as it shares it */
        *value = ((const double *)(intptr_t)c->native[NAT_CTL])[CTL_T];
        return fmi2OK;
    }
    GIL_BEGIN;
    PyObject *t = py.PyObject_GetAttrString(c->slave, "t");
    double v = t ? py.PyFloat_AsDouble(t) : 0.0;
    if (!t || py.PyErr_Occurred()) {
        log_exception(c, "fmi2GetRealStatus", fmi2Error);
        status = fmi2Error;
    } else {
        *value = v;
    }
    py.Py_DecRef(t);
    GIL_END;
    return status;
}

fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer *value) {
    return status_query(c, Q_INTEGER, s, value);
}

fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *value) {
    fmi2Status status = status_query(c, Q_BOOLEAN, s, value);
    if (status == fmi2OK) *value = fmi2False; /* the slave never asks to end the simulation */
    return status;
}

fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *value) {
    return status_query(c, Q_STRING, s, value);
}
