/* The FMI operations that do not depend on the FMI version, over the instance core: the
 * life-cycle calls into the adapter, the checks of value references, and the FMU state
 * (saved objects, their framed serialized bytes).  fmi2_python.c and fmi3_python.c are their
 * signatures, state machines and types over these.  See fmu_python.h. */
#include "fmu_python.h"

#include <stdlib.h>
#include <string.h>

int calls_simple(FmuCore *core, const char *method)
{
    Gil gil;
    gil_take(&gil);
    int status = core_call(core, method, NULL, NULL);
    core->stale = 1;          /* the call may have changed on-demand outputs */
    gil_give(&gil);
    return status;
}

int calls_setup(FmuCore *core, double start, int stop_defined, double stop,
                int tolerance_defined, double tolerance)
{
    Gil gil;
    gil_take(&gil);
    PyObject *args = PY.f_PyTuple_New(3);
    PY.f_PyTuple_SetItem(args, 0, PY.f_PyFloat_FromDouble(start));
    PyObject *s = stop_defined ? PY.f_PyFloat_FromDouble(stop) : (PY.f_Py_IncRef(PY.none), PY.none);
    PY.f_PyTuple_SetItem(args, 1, s);
    PyObject *t = tolerance_defined ? PY.f_PyFloat_FromDouble(tolerance) : (PY.f_Py_IncRef(PY.none), PY.none);
    PY.f_PyTuple_SetItem(args, 2, t);
    int status = core_call(core, "setup_experiment", args, NULL);
    gil_give(&gil);
    return status;
}

/* ---------------------------------------------------------------- values */
int calls_check(FmuCore *core, uint32_t vr, int type, const char *type_name, const char *fn)
{
    if (vr >= core->count || (core->flags[vr] & VAR_TYPE) != type) {
        core_log(core, LOG_ERROR, "logStatusError",
                 "%s: %s: valueReference %u is not a %s variable", core->name, fn,
                 (unsigned)vr, type_name);
        return -1;
    }
    return 0;
}

int calls_before_get(FmuCore *core, const uint32_t vr[], size_t n)
{
    if (!core->stale) return LOG_OK;
    for (size_t i = 0; i < n; i++)
        if (vr[i] < core->count && (core->flags[vr[i]] & VAR_REFRESH)) return core_refresh(core);
    return LOG_OK;
}

int calls_settable(FmuCore *core, const uint32_t vr[], size_t n, int type, const char *type_name,
                   int need, const char *state, const char *fn)
{
    for (size_t i = 0; i < n; i++) {
        if (calls_check(core, vr[i], type, type_name, fn)) return -1;
        if (!(core->flags[vr[i]] & need)) {
            core_log(core, LOG_ERROR, "logStatusError", "%s: %s: valueReference %u cannot be "
                     "set in state '%s'%s", core->name, fn, (unsigned)vr[i], state,
                     need == VAR_SET_STEP ? " (only inputs and tunable parameters can)" :
                     " (not an input or parameter)");
            return -1;
        }
    }
    return 0;
}

/* ---------------------------------------------------------------- FMU state */
#define STATE_MAGIC 0x46535450u    /* "PTSF" */
struct FmuState {
    uint32_t magic;
    PyObject *object;              /* the adapter's state object */
    int machine;                   /* the instance's FMI state when it was saved */
    double time;
    unsigned char *bytes;          /* serialized form, made on first request */
    size_t size;
};

FmuState *state_of(FmuCore *core, void *s, const char *fn)
{
    FmuState *st = s;
    if (!st || st->magic != STATE_MAGIC) {
        core_log(core, LOG_ERROR, "logStatusError", "%s: %s: not an FMU state of this FMU",
                 core->name, fn);
        return NULL;
    }
    return st;
}

static void drop_state(FmuState *st)
{
    if (st->object && runtime_alive()) {
        Gil gil;
        gil_take(&gil);
        PY.f_Py_DecRef(st->object);
        gil_give(&gil);
    }
    st->object = NULL;
    free(st->bytes);
    st->bytes = NULL;
    st->size = 0;
}

static FmuState *new_state(PyObject *obj, int machine, double time, FmuState *reuse)
{
    FmuState *st = reuse && reuse->magic == STATE_MAGIC ? reuse : calloc(1, sizeof *st);
    if (st == reuse) drop_state(st);
    st->magic = STATE_MAGIC;
    st->object = obj;
    st->machine = machine;
    st->time = time;
    return st;
}

int state_get(FmuCore *core, int machine, double time, void **io)
{
    Gil gil;
    gil_take(&gil);
    PyObject *obj = NULL;
    int status = core_call(core, "get_state", NULL, &obj);
    if (status >= LOG_ERROR && obj) PY.f_Py_DecRef(obj);
    gil_give(&gil);
    if (status < LOG_ERROR) *io = new_state(obj, machine, time, *io);   /* reuses the host's */
    return status;
}

int state_set(FmuCore *core, FmuState *st, int *machine, double *time)
{
    Gil gil;
    gil_take(&gil);
    PY.f_Py_IncRef(st->object);
    PyObject *args = PY.f_PyTuple_New(1);
    PY.f_PyTuple_SetItem(args, 0, st->object);
    int status = core_call(core, "set_state", args, NULL);
    core->stale = 0;
    gil_give(&gil);
    if (status < LOG_ERROR) {
        /* the instance continues from where the state was saved, initialized or not */
        *machine = st->machine;
        *time = st->time;
    }
    return status;
}

void state_free(FmuState *st)
{
    drop_state(st);
    st->magic = 0;
    free(st);
}

static int serialize(FmuCore *core, FmuState *st)
{
    if (st->bytes) return LOG_OK;
    Gil gil;
    gil_take(&gil);
    PY.f_Py_IncRef(st->object);
    PyObject *args = PY.f_PyTuple_New(1), *blob = NULL;
    PY.f_PyTuple_SetItem(args, 0, st->object);
    int status = core_call(core, "serialize", args, &blob);
    char *data = NULL;
    Py_ssize_t n = 0;
    if (status < LOG_ERROR && blob && PY.f_PyBytes_AsStringAndSize(blob, &data, &n) == 0) {
        st->size = frame_size(core->guid, (size_t)n);
        st->bytes = malloc(st->size);
        frame_write(st->bytes, core->guid, (uint32_t)st->machine, st->time,
                    (const unsigned char *)data, (size_t)n);
    } else if (status < LOG_ERROR) {
        PY.f_PyErr_Clear();
        core_log(core, LOG_ERROR, "logStatusError", "%s: the state did not serialize to bytes",
                 core->name);
        status = LOG_ERROR;
    }
    if (blob) PY.f_Py_DecRef(blob);
    gil_give(&gil);
    return status;
}

int state_size(FmuCore *core, FmuState *st, size_t *size)
{
    int status = serialize(core, st);
    if (status < LOG_ERROR) *size = st->size;
    return status;
}

int state_serialize(FmuCore *core, FmuState *st, unsigned char *out, size_t size, const char *fn)
{
    int status = serialize(core, st);
    if (status >= LOG_ERROR) return status;
    if (size < st->size) {
        core_log(core, LOG_ERROR, "logStatusError", "%s: %s: buffer of %zu bytes, the state "
                 "needs %zu", core->name, fn, size, st->size);
        return LOG_ERROR;
    }
    memcpy(out, st->bytes, st->size);
    return LOG_OK;
}

int state_deserialize(FmuCore *core, const unsigned char *in, size_t size, int usable,
                      void **out, const char *fn)
{
    const unsigned char *payload;
    size_t n;
    uint32_t machine;
    double time;
    const char *why = "";
    if (frame_read(in, size, core->guid, &payload, &n, &machine, &time, &why) ||
        !(machine & (uint32_t)usable)) {
        core_log(core, LOG_ERROR, "logStatusError", "%s: %s: %s", core->name, fn,
                 *why ? why : "saved in an unusable state");
        return LOG_ERROR;
    }
    Gil gil;
    gil_take(&gil);
    PyObject *args = PY.f_PyTuple_New(1), *obj = NULL;
    PY.f_PyTuple_SetItem(args, 0, PY.f_PyBytes_FromStringAndSize((const char *)payload, (Py_ssize_t)n));
    int status = core_call(core, "deserialize", args, &obj);
    if (status >= LOG_ERROR && obj) PY.f_Py_DecRef(obj);
    gil_give(&gil);
    if (status < LOG_ERROR) *out = new_state(obj, (int)machine, time, NULL);
    return status;
}

/* ---------------------------------------------------------------- names */
char *calls_copy(const char *s) { return strdup(s ? s : ""); }
