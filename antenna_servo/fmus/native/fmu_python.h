/* Native FMI layer under pythonfmu blocks: the parts that do not depend on the FMI version.
 *
 *   python_runtime.c  finds, loads and starts a Python runtime; the GIL per call
 *   fmu_core.c        one Python Adapter per instance (fmi2_adapter.py, embedded), its
 *                     value buffer, messages, and the framed (versioned, checked) state bytes
 *   fmu_calls.c       the version-neutral operations over the core: life-cycle calls, value
 *                     reference checks, the FMU state (calls_*, state_*)
 *   fmi2_python.c     the FMI 2.0 co-simulation functions and their state machine
 *   fmi3_python.c     the FMI 3.0 co-simulation functions and their state machine
 *   child_core.c      the same core operations in a child process, for a host that runs
 *                     another Python version (child_serve.c runs them there, child_main.c
 *                     is its executable, child_link.h the wire between the two)
 *
 * Each FMI edition is only signatures, per-function state masks, transitions and types over
 * the same core.
 *
 * Python's C API is never linked: every function is resolved at run time (PY.f_<name>) from
 * the host's interpreter or from the libpython recorded at build time, so that one binary
 * runs in Python hosts (fmpy, libcosimpy, ecospy) and in hosts that have no Python at all.
 * Python.h is included for its types only.
 */
#ifndef FMU_PYTHON_H
#define FMU_PYTHON_H

#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <stddef.h>
#include <stdint.h>

#define HIDDEN __attribute__((visibility("hidden")))

/* ------------------------------------------------------------------ Python runtime */
#define PY_FUNCTIONS(X) \
    X(int, Py_IsInitialized, (void)) \
    X(const char *, Py_GetVersion, (void)) \
    X(PyGILState_STATE, PyGILState_Ensure, (void)) \
    X(void, PyGILState_Release, (PyGILState_STATE)) \
    X(PyThreadState *, PyGILState_GetThisThreadState, (void)) \
    X(PyThreadState *, PyEval_SaveThread, (void)) \
    X(void, Py_IncRef, (PyObject *)) \
    X(void, Py_DecRef, (PyObject *)) \
    X(PyObject *, PyImport_ImportModule, (const char *)) \
    X(PyObject *, PyObject_GetAttrString, (PyObject *, const char *)) \
    X(PyObject *, PyObject_CallObject, (PyObject *, PyObject *)) \
    X(PyObject *, PyObject_CallNoArgs, (PyObject *)) \
    X(PyObject *, PyObject_CallOneArg, (PyObject *, PyObject *)) \
    X(PyObject *, PyObject_Vectorcall, (PyObject *, PyObject *const *, size_t, PyObject *)) \
    X(PyObject *, PyObject_Str, (PyObject *)) \
    X(int, PyObject_GetBuffer, (PyObject *, Py_buffer *, int)) \
    X(void, PyBuffer_Release, (Py_buffer *)) \
    X(PyObject *, PyFloat_FromDouble, (double)) \
    X(PyObject *, PyLong_FromLong, (long)) \
    X(long, PyLong_AsLong, (PyObject *)) \
    X(PyObject *, PyUnicode_FromString, (const char *)) \
    X(const char *, PyUnicode_AsUTF8, (PyObject *)) \
    X(PyObject *, PyBytes_FromStringAndSize, (const char *, Py_ssize_t)) \
    X(int, PyBytes_AsStringAndSize, (PyObject *, char **, Py_ssize_t *)) \
    X(PyObject *, PyTuple_New, (Py_ssize_t)) \
    X(int, PyTuple_SetItem, (PyObject *, Py_ssize_t, PyObject *)) \
    X(PyObject *, PyTuple_GetItem, (PyObject *, Py_ssize_t)) \
    X(PyObject *, PyList_New, (Py_ssize_t)) \
    X(int, PyList_SetItem, (PyObject *, Py_ssize_t, PyObject *)) \
    X(PyObject *, PyList_GetItem, (PyObject *, Py_ssize_t)) \
    X(Py_ssize_t, PyList_Size, (PyObject *)) \
    X(PyObject *, PyDict_New, (void)) \
    X(int, PyDict_SetItemString, (PyObject *, const char *, PyObject *)) \
    X(PyObject *, PyDict_GetItemString, (PyObject *, const char *)) \
    X(PyObject *, PyEval_GetBuiltins, (void)) \
    X(PyObject *, Py_CompileString, (const char *, const char *, int)) \
    X(PyObject *, PyEval_EvalCode, (PyObject *, PyObject *, PyObject *)) \
    X(PyObject *, PyErr_Occurred, (void)) \
    X(void, PyErr_Fetch, (PyObject **, PyObject **, PyObject **)) \
    X(void, PyErr_NormalizeException, (PyObject **, PyObject **, PyObject **)) \
    X(void, PyErr_Clear, (void)) \
    X(void, PyPreConfig_InitIsolatedConfig, (PyPreConfig *)) \
    X(PyStatus, Py_PreInitialize, (const PyPreConfig *)) \
    X(void, PyConfig_InitIsolatedConfig, (PyConfig *)) \
    X(PyStatus, PyConfig_SetBytesString, (PyConfig *, wchar_t **, const char *)) \
    X(PyStatus, PyWideStringList_Append, (PyWideStringList *, const wchar_t *)) \
    X(PyStatus, Py_InitializeFromConfig, (const PyConfig *)) \
    X(void, PyConfig_Clear, (PyConfig *)) \
    X(int, PyStatus_Exception, (PyStatus)) \
    X(wchar_t *, Py_DecodeLocale, (const char *, size_t *)) \
    X(void, PyMem_RawFree, (void *))

#define PY_MEMBER(ret, name, args) ret (*f_##name) args;
typedef struct {
    PY_FUNCTIONS(PY_MEMBER)
    PyObject *none;                 /* Py_None */
    int (*is_finalizing)(void);     /* Py_IsFinalizing (3.13+) or _Py_IsFinalizing */
} PyApi;
#undef PY_MEMBER

extern PyApi PY HIDDEN;

/* Start (once) or join a Python runtime.  0 on success; otherwise -1 and a one-line reason
 * in `why`.  Never finalizes anything.  When the host runs an interpreter of another
 * version, nothing is loaded and runtime_foreign() tells the instances to run their Python
 * side in a child process. */
HIDDEN int runtime_start(char *why, size_t size);
/* The host's Python version ("3.13.0") when it is not the build's, else NULL. */
HIDDEN const char *runtime_foreign(void);
/* Mark this process as a child serving one instance (it never delegates again). */
HIDDEN void runtime_serving(void);
/* The module folders recorded at build time (a host's own interpreter may lack them). */
HIDDEN const char *const *runtime_search_path(void);
/* Whether Python may still be called (not finalizing): checked before releasing objects
 * from fmi2FreeInstance, which a host may call at process exit. */
HIDDEN int runtime_alive(void);

typedef struct { PyGILState_STATE state; } Gil;
HIDDEN void gil_take(Gil *gil);
HIDDEN void gil_give(Gil *gil);

/* ------------------------------------------------------------------ instance core */
enum { LOG_OK = 0, LOG_WARNING, LOG_DISCARD, LOG_ERROR, LOG_FATAL };

/* Flags per value reference, set by the adapter (fmi2_adapter.py). */
enum {
    VAR_TYPE = 7, VAR_REAL = 1, VAR_INTEGER = 2, VAR_BOOLEAN = 3, VAR_STRING = 4,
    VAR_SET_INIT = 8, VAR_SET_STEP = 16, VAR_REFRESH = 32, VAR_GET = 64
};

typedef void (*CoreLogger)(void *host, int status, const char *category, const char *message);

typedef struct ChildLink ChildLink;     /* child_core.c: the instance runs in a child process */
/* A saved FMU state: the block's state object (in process) and/or its serialized bytes. */
typedef struct {
    PyObject *object;
    unsigned char *bytes;           /* the block's serialization (not framed), made on demand */
    size_t size;
} CoreState;

typedef struct {
    char *name;
    char *guid;
    char *resources;                /* file system path of the resources folder */
    CoreLogger log;
    void *host;                     /* passed back to `log` */
    PyObject *adapter;
    PyObject *m_do_step, *m_refresh; /* bound methods of the hot path */
    Py_buffer values_view, dirty_view;
    double *values;                 /* indexed by value reference */
    uint32_t *dirty;                /* [count, vr, ...] set since the last call into Python */
    uint8_t *marked;                /* whether a vr is in `dirty` */
    uint8_t *flags;
    size_t count;                   /* number of value references */
    int stale;                      /* an input changed since the on-demand outputs were computed */
    char **strings;                 /* the last fmi2GetString's values, kept for the host */
    size_t nstrings;
    ChildLink *child;               /* not NULL: every operation is a round trip to the child */
} FmuCore;

/* Log through the host (printf-style, one line). */
HIDDEN void core_log(FmuCore *core, int status, const char *category, const char *fmt, ...)
    __attribute__((format(printf, 4, 5)));
/* Create the Python side of an instance; 0 or an FMI status (>= LOG_ERROR) after logging why. */
HIDDEN int core_create(FmuCore *core, int visible);
/* Release the Python side (safe if never created, and when Python is finalizing). */
HIDDEN void core_destroy(FmuCore *core);
/* Call adapter.<method>(*args) (the caller holds the GIL; `args` is a tuple or NULL, and is
 * consumed); returns its FMI status after forwarding
 * the slave's messages.  `result`, if given, receives the second item of a (status, value)
 * reply (a new reference, or NULL). */
HIDDEN int core_call(FmuCore *core, const char *method, PyObject *args, PyObject **result);
/* doStep: one Python call (takes the GIL itself, like core_refresh). */
HIDDEN int core_do_step(FmuCore *core, double t, double h);
/* Recompute on-demand outputs if an input changed since they were last computed. */
HIDDEN int core_refresh(FmuCore *core);
/* The operations a front end calls (none needs Python's API or the GIL); each returns its
 * FMI status after logging why.  setup_experiment(start, stop or None, tolerance or None): */
HIDDEN int core_setup_experiment(FmuCore *core, double start, int has_stop, double stop,
                                 int has_tolerance, double tolerance);
/* A method without arguments: enter_initialization_mode, exit_initialization_mode, terminate. */
HIDDEN int core_simple(FmuCore *core, const char *method);
/* String values; `out` points into the core's storage until the next core_get_string. */
HIDDEN int core_get_string(FmuCore *core, const uint32_t *vr, size_t n, const char **out);
HIDDEN int core_set_string(FmuCore *core, const uint32_t *vr, size_t n, const char *const *values);
/* The block's whole state as a new CoreState, and back (into any instance of the FMU). */
HIDDEN int core_state_get(FmuCore *core, CoreState **out);
HIDDEN int core_state_set(FmuCore *core, CoreState *state);
/* The state's bytes (serialized on first request, kept in the state). */
HIDDEN int core_state_bytes(FmuCore *core, CoreState *state);
/* A CoreState of bytes from core_state_bytes (of this FMU). */
HIDDEN int core_state_from_bytes(FmuCore *core, const unsigned char *bytes, size_t size,
                                 CoreState **out);
HIDDEN void core_state_free(CoreState *state);

/* child_core.c: the same operations as round trips to a child process. */
HIDDEN int child_create(FmuCore *core, int visible);
HIDDEN void child_destroy(FmuCore *core);
HIDDEN int child_do_step(FmuCore *core, double t, double h);
HIDDEN int child_refresh(FmuCore *core);
HIDDEN int child_setup_experiment(FmuCore *core, double start, int has_stop, double stop,
                                  int has_tolerance, double tolerance);
HIDDEN int child_simple(FmuCore *core, const char *method);
HIDDEN int child_get_string(FmuCore *core, const uint32_t *vr, size_t n, const char **out);
HIDDEN int child_set_string(FmuCore *core, const uint32_t *vr, size_t n, const char *const *values);
HIDDEN int child_state_get(FmuCore *core, CoreState **out);
HIDDEN int child_state_set(FmuCore *core, CoreState *state);
/* Keep `n` strings (copies) as the core's string values; 0, or -1 out of memory. */
HIDDEN int core_keep_strings(FmuCore *core, const char *const *values, size_t n);

/* Record that vr was set (the value is already in core->values). */
static inline void core_mark(FmuCore *core, uint32_t vr)
{
    if (!core->marked[vr]) {
        core->marked[vr] = 1;
        core->dirty[++core->dirty[0]] = vr;
    }
    core->stale = 1;
}

/* ------------------------------------------------------------------ version-neutral calls
 * Each FMI edition keeps its own state numbering; these take its state (a bit), mask and names. */
/* 0 if `state` is in `mask`; otherwise -1 after logging "<fn> is not allowed in state ..". */
HIDDEN int calls_enter(FmuCore *core, int state, int mask, const char *state_name, const char *fn);
/* The instance's state after a call's status: `fatal` on LOG_FATAL, `on_error` (if not 0) on
 * LOG_ERROR; returns the status. */
HIDDEN int calls_settle(int *state, int status, int on_error, int fatal);
/* Start (or join) the runtime and create the Python side; 0, or -1 after logging why. */
HIDDEN int calls_start(FmuCore *core, int visible);
/* Release the Python side and the names (core->name, guid, resources). */
HIDDEN void calls_free(FmuCore *core);
/* A fresh Python side for the instance; a status. */
HIDDEN int calls_reset(FmuCore *core, int visible);
/* An adapter method without arguments (enter/exit initialization, terminate). */
HIDDEN int calls_simple(FmuCore *core, const char *method);
/* setup_experiment(start, stop or None, tolerance or None). */
HIDDEN int calls_setup(FmuCore *core, double start, int stop_defined, double stop,
                       int tolerance_defined, double tolerance);
/* 0 if vr is a variable of `type` (VAR_*); otherwise -1 after logging, naming it. */
HIDDEN int calls_check(FmuCore *core, uint32_t vr, int type, const char *type_name, const char *fn);
/* Get n values of `type` into `out` (double, int32_t, or the edition's boolean of
 * `boolean_size` bytes), refreshing on-demand outputs first; `time_vr` (if a Real) reads
 * `time`.  A status (LOG_ERROR after logging). */
HIDDEN int calls_get(FmuCore *core, const uint32_t vr[], size_t n, int type, const char *type_name,
                     const char *fn, void *out, size_t boolean_size, uint32_t time_vr, double time);
/* Set n values if every vr[] is of `type` and has the flag `need` (VAR_SET_INIT or
 * VAR_SET_STEP; `state` names the instance's FMI state in the message); a status. */
HIDDEN int calls_set(FmuCore *core, const uint32_t vr[], size_t n, int type, const char *type_name,
                     int need, const char *state, const char *fn, const void *in,
                     size_t boolean_size);
HIDDEN char *calls_copy(const char *s);

/* FMU states: the adapter's state object with the instance's FMI state and time.  Each
 * function checks its arguments (NULL, a state of this layer) and logs under `fn`. */
/* Save into *io (reused if it is one of ours, else a new state); a status. */
HIDDEN int state_get(FmuCore *core, int machine, double time, void **io, const char *fn);
/* Restore; on success *machine and *time are the saved ones. */
HIDDEN int state_set(FmuCore *core, void *state, int *machine, double *time, const char *fn);
HIDDEN int state_free(FmuCore *core, void **state, const char *fn);
HIDDEN int state_size(FmuCore *core, void *state, size_t *size, const char *fn);
HIDDEN int state_serialize(FmuCore *core, void *state, unsigned char *out, size_t size, const char *fn);
/* A new state from serialized bytes saved in one of the `usable` FMI states (a mask). */
HIDDEN int state_deserialize(FmuCore *core, const unsigned char *in, size_t size, int usable,
                             void **out, const char *fn);

/* Serialized state: a frame around the adapter's bytes. */
HIDDEN size_t frame_size(const char *guid, size_t payload);
HIDDEN void frame_write(unsigned char *out, const char *guid, uint32_t machine_state,
                        double time, const unsigned char *payload, size_t payload_size);
/* 0 and (payload, size, machine state) if `data` is a well-formed frame of this FMU;
 * otherwise -1 and a reason. */
HIDDEN int frame_read(const unsigned char *data, size_t size, const char *guid,
                      const unsigned char **payload, size_t *payload_size,
                      uint32_t *machine_state, double *time, const char **why);

#endif
