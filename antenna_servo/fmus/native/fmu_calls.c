/* The FMI operations that do not depend on the FMI version, over the instance core: the
 * life-cycle calls into the adapter, the checks of value references, and the FMU state
 * (saved objects, their framed serialized bytes).  fmi2_python.c and fmi3_python.c are their
 * signatures, state machines and types over these.  See fmu_python.h. */
#include "fmu_python.h"

#include <stdlib.h>
#include <string.h>

int calls_enter(FmuCore *core, int state, int mask, const char *state_name, const char *fn)
{
    if (state & mask) return 0;
    core_log(core, LOG_ERROR, "logStatusError", "%s: %s is not allowed in state '%s'",
             core->name, fn, state_name);
    return -1;
}

int calls_settle(int *state, int status, int on_error, int fatal)
{
    if (status == LOG_FATAL) *state = fatal;
    else if (status == LOG_ERROR && on_error) *state = on_error;
    return status;
}

int calls_start(FmuCore *core, int visible)
{
    char why[1200];
    if (runtime_start(why, sizeof why)) {
        core_log(core, LOG_ERROR, "logStatusError", "%s: %s", core->name, why);
        return -1;
    }
    return core_create(core, visible) == LOG_OK ? 0 : -1;
}

void calls_free(FmuCore *core)
{
    core_destroy(core);
    free(core->name);
    free(core->guid);
    free(core->resources);
    core->name = core->guid = core->resources = NULL;
}

int calls_reset(FmuCore *core, int visible)
{
    core_destroy(core);
    return core_create(core, visible) == LOG_OK ? LOG_OK : LOG_ERROR;
}

int calls_simple(FmuCore *core, const char *method)
{
    return core_simple(core, method);
}

int calls_setup(FmuCore *core, double start, int stop_defined, double stop,
                int tolerance_defined, double tolerance)
{
    return core_setup_experiment(core, start, stop_defined, stop, tolerance_defined, tolerance);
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

static int before_get(FmuCore *core, const uint32_t vr[], size_t n)
{
    if (!core->stale) return LOG_OK;
    for (size_t i = 0; i < n; i++)
        if (vr[i] < core->count && (core->flags[vr[i]] & VAR_REFRESH)) return core_refresh(core);
    return LOG_OK;
}

int calls_get(FmuCore *core, const uint32_t vr[], size_t n, int type, const char *type_name,
              const char *fn, void *out, size_t boolean_size, uint32_t time_vr, double time)
{
    int status = before_get(core, vr, n);
    if (status >= LOG_ERROR) return status;
    for (size_t i = 0; i < n; i++) {
        if (type == VAR_REAL && vr[i] == time_vr) {        /* the independent variable */
            ((double *)out)[i] = time;
            continue;
        }
        if (calls_check(core, vr[i], type, type_name, fn)) return LOG_ERROR;
        double v = core->values[vr[i]];
        if (type == VAR_REAL) ((double *)out)[i] = v;
        else if (type == VAR_INTEGER) ((int32_t *)out)[i] = (int32_t)v;
        else if (boolean_size == 1) ((unsigned char *)out)[i] = v != 0.0;
        else ((int *)out)[i] = v != 0.0;
    }
    return LOG_OK;
}

int calls_set(FmuCore *core, const uint32_t vr[], size_t n, int type, const char *type_name,
              int need, const char *state, const char *fn, const void *in, size_t boolean_size)
{
    for (size_t i = 0; i < n; i++) {
        if (calls_check(core, vr[i], type, type_name, fn)) return LOG_ERROR;
        if (!(core->flags[vr[i]] & need)) {
            core_log(core, LOG_ERROR, "logStatusError", "%s: %s: valueReference %u cannot be "
                     "set in state '%s'%s", core->name, fn, (unsigned)vr[i], state,
                     need == VAR_SET_STEP ? " (only inputs and tunable parameters can)" :
                     " (not an input or parameter)");
            return LOG_ERROR;
        }
    }
    for (size_t i = 0; i < n; i++) {
        double v;
        if (type == VAR_REAL) v = ((const double *)in)[i];
        else if (type == VAR_INTEGER) v = ((const int32_t *)in)[i];
        else if (boolean_size == 1) v = ((const unsigned char *)in)[i] ? 1.0 : 0.0;
        else v = ((const int *)in)[i] ? 1.0 : 0.0;
        core->values[vr[i]] = v;
        core_mark(core, vr[i]);
    }
    return LOG_OK;
}

/* ---------------------------------------------------------------- FMU state */
#define STATE_MAGIC 0x46535450u    /* "PTSF" */
typedef struct FmuState {
    uint32_t magic;
    CoreState *object;             /* the block's state (in process or in a child) */
    int machine;                   /* the instance's FMI state when it was saved */
    double time;
    unsigned char *bytes;          /* framed serialized form, made on first request */
    size_t size;
} FmuState;

static FmuState *state_of(FmuCore *core, void *s, const char *fn)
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
    core_state_free(st->object);
    st->object = NULL;
    free(st->bytes);
    st->bytes = NULL;
    st->size = 0;
}

static FmuState *new_state(CoreState *obj, int machine, double time, FmuState *reuse)
{
    FmuState *st = reuse && reuse->magic == STATE_MAGIC ? reuse : calloc(1, sizeof *st);
    if (st == reuse) drop_state(st);
    st->magic = STATE_MAGIC;
    st->object = obj;
    st->machine = machine;
    st->time = time;
    return st;
}

static int null_argument(FmuCore *core, const char *fn)
{
    core_log(core, LOG_ERROR, "logStatusError", "%s: %s: NULL argument", core->name, fn);
    return LOG_ERROR;
}

int state_get(FmuCore *core, int machine, double time, void **io, const char *fn)
{
    if (!io) return null_argument(core, fn);
    CoreState *obj = NULL;
    int status = core_state_get(core, &obj);
    if (status < LOG_ERROR) *io = new_state(obj, machine, time, *io);   /* reuses the host's */
    return status;
}

int state_set(FmuCore *core, void *s, int *machine, double *time, const char *fn)
{
    FmuState *st = state_of(core, s, fn);
    if (!st) return LOG_ERROR;
    int status = core_state_set(core, st->object);
    if (status < LOG_ERROR) {
        /* the instance continues from where the state was saved, initialized or not */
        *machine = st->machine;
        *time = st->time;
    }
    return status;
}

int state_free(FmuCore *core, void **s, const char *fn)
{
    if (!s || !*s) return LOG_OK;
    FmuState *st = state_of(core, *s, fn);
    if (!st) return LOG_ERROR;
    drop_state(st);
    st->magic = 0;
    free(st);
    *s = NULL;
    return LOG_OK;
}

static int serialize(FmuCore *core, FmuState *st)
{
    if (st->bytes) return LOG_OK;
    int status = core_state_bytes(core, st->object);
    if (status < LOG_ERROR) {
        CoreState *cs = st->object;
        st->size = frame_size(core->guid, cs->size);
        st->bytes = malloc(st->size);
        frame_write(st->bytes, core->guid, (uint32_t)st->machine, st->time, cs->bytes, cs->size);
    }
    return status;
}

int state_size(FmuCore *core, void *s, size_t *size, const char *fn)
{
    if (!size) return null_argument(core, fn);
    FmuState *st = state_of(core, s, fn);
    if (!st) return LOG_ERROR;
    int status = serialize(core, st);
    if (status < LOG_ERROR) *size = st->size;
    return status;
}

int state_serialize(FmuCore *core, void *s, unsigned char *out, size_t size, const char *fn)
{
    if (!out) return null_argument(core, fn);
    FmuState *st = state_of(core, s, fn);
    if (!st) return LOG_ERROR;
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
    if (!out) return null_argument(core, fn);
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
    CoreState *obj = NULL;
    int status = core_state_from_bytes(core, payload, n, &obj);
    if (status < LOG_ERROR) *out = new_state(obj, (int)machine, time, NULL);
    return status;
}

/* ---------------------------------------------------------------- names */
char *calls_copy(const char *s) { return strdup(s ? s : ""); }
