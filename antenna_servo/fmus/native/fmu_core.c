/* One instance's Python side: the Adapter (fmi2_adapter.py, embedded at build time), its value
 * buffer, messages, errors as one line, and the framed state bytes.  See fmu_python.h. */
#include "fmu_python.h"

#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "adapter_source.h"     /* generated: static const char ADAPTER_SOURCE[] */

static PyObject *adapter_create;   /* create() of the adapter namespace, once per library */

void core_log(FmuCore *core, int status, const char *category, const char *fmt, ...)
{
    char text[2048];
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(text, sizeof text, fmt, ap);
    va_end(ap);
    if (core->log) core->log(core->host, status, category, text);
}

/* The pending Python exception as "Type: message" on one line (cleared). */
static void error_line(char *out, size_t size)
{
    PyObject *type = NULL, *value = NULL, *tb = NULL;
    PY.f_PyErr_Fetch(&type, &value, &tb);
    PY.f_PyErr_NormalizeException(&type, &value, &tb);
    const char *tname = "error";
    PyObject *name = type ? PY.f_PyObject_GetAttrString(type, "__name__") : NULL;
    if (name) tname = PY.f_PyUnicode_AsUTF8(name);
    PyObject *text = value ? PY.f_PyObject_Str(value) : NULL;
    const char *msg = text ? PY.f_PyUnicode_AsUTF8(text) : NULL;
    if (!tname) tname = "error";
    snprintf(out, size, "%s: %s", tname, msg ? msg : "");
    for (char *c = out; *c; c++)
        if (*c == '\n' || *c == '\r') *c = ' ';
    PY.f_PyErr_Clear();
    if (text) PY.f_Py_DecRef(text);
    if (name) PY.f_Py_DecRef(name);
    if (type) PY.f_Py_DecRef(type);
    if (value) PY.f_Py_DecRef(value);
    if (tb) PY.f_Py_DecRef(tb);
}

/* Forward the slave's queued messages to the host logger (GIL held). */
static void forward_messages(FmuCore *core)
{
    PyObject *fn = PY.f_PyObject_GetAttrString(core->adapter, "messages");
    PyObject *list = fn ? PY.f_PyObject_CallNoArgs(fn) : NULL;
    if (fn) PY.f_Py_DecRef(fn);
    if (!list) {
        char line[1024];
        error_line(line, sizeof line);
        core_log(core, LOG_ERROR, "logStatusError", "%s: cannot read its messages (%s)", core->name, line);
        return;
    }
    Py_ssize_t n = PY.f_PyList_Size(list);
    for (Py_ssize_t i = 0; i < n; i++) {
        PyObject *item = PY.f_PyList_GetItem(list, i);
        int status = (int)PY.f_PyLong_AsLong(PY.f_PyTuple_GetItem(item, 0));
        const char *category = PY.f_PyUnicode_AsUTF8(PY.f_PyTuple_GetItem(item, 1));
        const char *text = PY.f_PyUnicode_AsUTF8(PY.f_PyTuple_GetItem(item, 2));
        if (!category || !text) { PY.f_PyErr_Clear(); continue; }
        core_log(core, status, category, "%s", text);
    }
    PY.f_Py_DecRef(list);
}

/* The reply of an adapter method: its status (forwarding messages), and its value. */
static int reply(FmuCore *core, const char *method, PyObject *r, PyObject **result)
{
    if (result) *result = NULL;
    if (!r) {
        char line[1024];
        error_line(line, sizeof line);
        core_log(core, LOG_ERROR, "logStatusError", "%s: %s: %s", core->name, method, line);
        return LOG_ERROR;
    }
    PyObject *code = r;
    if (result) {
        code = PY.f_PyTuple_GetItem(r, 0);
        PyObject *value = PY.f_PyTuple_GetItem(r, 1);
        if (!code || !value) {
            PY.f_PyErr_Clear();
            PY.f_Py_DecRef(r);
            core_log(core, LOG_ERROR, "logStatusError", "%s: %s: malformed reply", core->name, method);
            return LOG_ERROR;
        }
        PY.f_Py_IncRef(value);
        *result = value;
    }
    long status = PY.f_PyLong_AsLong(code);
    PY.f_Py_DecRef(r);
    if (status & 8) forward_messages(core);
    return (int)(status & 7);
}

/* The adapter consumes the dirty list on every call: clear the marks that kept it unique. */
static void unmark(FmuCore *core)
{
    for (uint32_t i = 1; i <= core->dirty[0]; i++) core->marked[core->dirty[i]] = 0;
}

int core_call(FmuCore *core, const char *method, PyObject *args, PyObject **result)
{
    unmark(core);
    PyObject *fn = PY.f_PyObject_GetAttrString(core->adapter, method);
    PyObject *r = NULL;
    if (fn) {
        r = PY.f_PyObject_CallObject(fn, args);
        PY.f_Py_DecRef(fn);
    }
    if (args) PY.f_Py_DecRef(args);
    return reply(core, method, r, result);
}

int core_do_step(FmuCore *core, double t, double h)
{
    if (core->child) return child_do_step(core, t, h);
    Gil gil;
    gil_take(&gil);
    unmark(core);
    PyObject *args[2] = {PY.f_PyFloat_FromDouble(t), PY.f_PyFloat_FromDouble(h)};
    PyObject *r = PY.f_PyObject_Vectorcall(core->m_do_step, args, 2, NULL);
    PY.f_Py_DecRef(args[0]);
    PY.f_Py_DecRef(args[1]);
    int status = reply(core, "doStep", r, NULL);
    core->dirty[0] = 0;     /* consumed (a block stepping from the buffer reads all inputs) */
    core->stale = 0;
    gil_give(&gil);
    return status;
}

int core_refresh(FmuCore *core)
{
    if (!core->stale) return LOG_OK;
    if (core->child) return child_refresh(core);
    Gil gil;
    gil_take(&gil);
    unmark(core);
    int status = reply(core, "refresh", PY.f_PyObject_CallNoArgs(core->m_refresh), NULL);
    core->stale = 0;
    gil_give(&gil);
    return status;
}

/* The adapter namespace's create(), compiled once (GIL held). */
static PyObject *creator(char *why, size_t size)
{
    if (adapter_create) return adapter_create;
    PyObject *code = PY.f_Py_CompileString(ADAPTER_SOURCE, "fmi2_adapter.py", Py_file_input);
    PyObject *ns = code ? PY.f_PyDict_New() : NULL;
    if (ns) {
        PY.f_PyDict_SetItemString(ns, "__builtins__", PY.f_PyEval_GetBuiltins());
        PyObject *name = PY.f_PyUnicode_FromString("fmi2_adapter");
        PY.f_PyDict_SetItemString(ns, "__name__", name);
        PY.f_Py_DecRef(name);
        PyObject *done = PY.f_PyEval_EvalCode(code, ns, ns);
        if (done) {
            PY.f_Py_DecRef(done);
            adapter_create = PY.f_PyDict_GetItemString(ns, "create");
            if (adapter_create) PY.f_Py_IncRef(adapter_create);   /* kept for the process */
        }
    }
    if (!adapter_create) error_line(why, size);
    if (code) PY.f_Py_DecRef(code);
    if (ns) PY.f_Py_DecRef(ns);
    return adapter_create;
}

static int view(PyObject *adapter, const char *attr, Py_buffer *out, size_t itemsize)
{
    PyObject *obj = PY.f_PyObject_GetAttrString(adapter, attr);
    if (!obj) return -1;
    int rc = PY.f_PyObject_GetBuffer(obj, out, PyBUF_WRITABLE | PyBUF_FORMAT);
    PY.f_Py_DecRef(obj);   /* the view keeps the array alive */
    if (rc == 0 && (size_t)out->itemsize != itemsize) {
        PY.f_PyBuffer_Release(out);
        return -1;
    }
    return rc;
}

int core_create(FmuCore *core, int visible)
{
    if (runtime_foreign()) return child_create(core, visible);
    Gil gil;
    char line[1024] = "";
    int status = LOG_OK;
    gil_take(&gil);
    PyObject *create = creator(line, sizeof line);
    if (!create) {
        core_log(core, LOG_ERROR, "logStatusError", "%s: the FMI adapter failed to load (%s)",
                 core->name, line);
        gil_give(&gil);
        return LOG_ERROR;
    }
    const char *const *paths = runtime_search_path();
    Py_ssize_t npaths = 0;
    while (paths[npaths]) npaths++;
    PyObject *search = PY.f_PyList_New(npaths);
    for (Py_ssize_t i = 0; i < npaths; i++)
        PY.f_PyList_SetItem(search, i, PY.f_PyUnicode_FromString(paths[i]));
    PyObject *args = PY.f_PyTuple_New(4);
    PY.f_PyTuple_SetItem(args, 0, PY.f_PyUnicode_FromString(core->resources));
    PY.f_PyTuple_SetItem(args, 1, PY.f_PyUnicode_FromString(core->name));
    PY.f_PyTuple_SetItem(args, 2, PY.f_PyLong_FromLong(visible));
    PY.f_PyTuple_SetItem(args, 3, search);
    core->adapter = PY.f_PyObject_CallObject(create, args);
    PY.f_Py_DecRef(args);
    if (!core->adapter) {
        error_line(line, sizeof line);
        core_log(core, LOG_ERROR, "logStatusError", "%s: cannot instantiate the block from %s (%s)",
                 core->name, core->resources, line);
        gil_give(&gil);
        return LOG_ERROR;
    }
    PyObject *flags = PY.f_PyObject_GetAttrString(core->adapter, "flags");
    char *fbytes = NULL;
    Py_ssize_t fsize = 0;
    if (!flags || PY.f_PyBytes_AsStringAndSize(flags, &fbytes, &fsize) ||
        view(core->adapter, "values", &core->values_view, sizeof(double)) ||
        (core->values = core->values_view.buf,
         view(core->adapter, "dirty", &core->dirty_view, sizeof(uint32_t)))) {
        error_line(line, sizeof line);
        core_log(core, LOG_ERROR, "logStatusError", "%s: the adapter's buffers are unusable (%s)",
                 core->name, line);
        status = LOG_ERROR;
    } else {
        core->dirty = core->dirty_view.buf;
        core->count = (size_t)fsize;
        core->flags = malloc(fsize ? fsize : 1);
        core->marked = calloc(fsize ? fsize : 1, 1);
        memcpy(core->flags, fbytes, fsize);
        core->m_do_step = PY.f_PyObject_GetAttrString(core->adapter, "do_step");
        core->m_refresh = PY.f_PyObject_GetAttrString(core->adapter, "refresh");
        if (!core->m_do_step || !core->m_refresh) {
            error_line(line, sizeof line);
            core_log(core, LOG_ERROR, "logStatusError", "%s: %s", core->name, line);
            status = LOG_ERROR;
        }
    }
    if (flags) PY.f_Py_DecRef(flags);
    if (status == LOG_OK) forward_messages(core);   /* anything the block logged while starting */
    gil_give(&gil);
    return status;
}

void core_destroy(FmuCore *core)
{
    core_keep_strings(core, NULL, 0);
    if (core->child) child_destroy(core);
    if (core->adapter && runtime_alive()) {
        Gil gil;
        gil_take(&gil);
        if (core->values_view.obj) PY.f_PyBuffer_Release(&core->values_view);
        if (core->dirty_view.obj) PY.f_PyBuffer_Release(&core->dirty_view);
        if (core->m_do_step) PY.f_Py_DecRef(core->m_do_step);
        if (core->m_refresh) PY.f_Py_DecRef(core->m_refresh);
        PY.f_Py_DecRef(core->adapter);
        gil_give(&gil);
    }
    /* when Python is gone (process exit), its objects went with it: nothing to release */
    memset(&core->values_view, 0, sizeof core->values_view);
    memset(&core->dirty_view, 0, sizeof core->dirty_view);
    core->adapter = core->m_do_step = core->m_refresh = NULL;
    free(core->flags);
    free(core->marked);
    core->flags = core->marked = NULL;
    core->values = NULL;
    core->dirty = NULL;
    core->count = 0;
}

/* ------------------------------------------------------------------ operations */
int core_setup_experiment(FmuCore *core, double start, int has_stop, double stop,
                          int has_tolerance, double tolerance)
{
    if (core->child) return child_setup_experiment(core, start, has_stop, stop, has_tolerance, tolerance);
    Gil gil;
    gil_take(&gil);
    PyObject *args = PY.f_PyTuple_New(3);
    PY.f_PyTuple_SetItem(args, 0, PY.f_PyFloat_FromDouble(start));
    PyObject *s = has_stop ? PY.f_PyFloat_FromDouble(stop) : (PY.f_Py_IncRef(PY.none), PY.none);
    PY.f_PyTuple_SetItem(args, 1, s);
    PyObject *t = has_tolerance ? PY.f_PyFloat_FromDouble(tolerance) : (PY.f_Py_IncRef(PY.none), PY.none);
    PY.f_PyTuple_SetItem(args, 2, t);
    int status = core_call(core, "setup_experiment", args, NULL);
    gil_give(&gil);
    return status;
}

int core_simple(FmuCore *core, const char *method)
{
    core->stale = 1;               /* the call may change on-demand outputs */
    if (core->child) return child_simple(core, method);
    Gil gil;
    gil_take(&gil);
    int status = core_call(core, method, NULL, NULL);
    gil_give(&gil);
    return status;
}

int core_keep_strings(FmuCore *core, const char *const *values, size_t n)
{
    for (size_t i = 0; i < core->nstrings; i++) free(core->strings[i]);
    free(core->strings);
    core->strings = NULL;
    core->nstrings = 0;
    if (!n) return 0;
    core->strings = calloc(n, sizeof *core->strings);
    if (!core->strings) return -1;
    core->nstrings = n;
    for (size_t i = 0; i < n; i++)
        if (!(core->strings[i] = strdup(values[i] ? values[i] : ""))) return -1;
    return 0;
}

int core_get_string(FmuCore *core, const uint32_t *vr, size_t n, const char **out)
{
    if (core->child) return child_get_string(core, vr, n, out);
    Gil gil;
    gil_take(&gil);
    PyObject *list = PY.f_PyList_New((Py_ssize_t)n), *result = NULL;
    for (size_t i = 0; i < n; i++) PY.f_PyList_SetItem(list, (Py_ssize_t)i, PY.f_PyLong_FromLong((long)vr[i]));
    PyObject *args = PY.f_PyTuple_New(1);
    PY.f_PyTuple_SetItem(args, 0, list);
    int status = core_call(core, "get_string", args, &result);
    if (status < LOG_ERROR && result) {
        const char **text = calloc(n ? n : 1, sizeof *text);
        for (size_t i = 0; text && i < n; i++)
            text[i] = PY.f_PyUnicode_AsUTF8(PY.f_PyList_GetItem(result, (Py_ssize_t)i));
        PY.f_PyErr_Clear();
        core_keep_strings(core, text, text ? n : 0);
        free(text);
        for (size_t i = 0; i < n; i++) out[i] = i < core->nstrings ? core->strings[i] : "";
    }
    if (result) PY.f_Py_DecRef(result);
    gil_give(&gil);
    return status;
}

int core_set_string(FmuCore *core, const uint32_t *vr, size_t n, const char *const *values)
{
    if (core->child) return child_set_string(core, vr, n, values);
    Gil gil;
    gil_take(&gil);
    PyObject *vrs = PY.f_PyList_New((Py_ssize_t)n), *vals = PY.f_PyList_New((Py_ssize_t)n);
    for (size_t i = 0; i < n; i++) {
        PY.f_PyList_SetItem(vrs, (Py_ssize_t)i, PY.f_PyLong_FromLong((long)vr[i]));
        PY.f_PyList_SetItem(vals, (Py_ssize_t)i, PY.f_PyUnicode_FromString(values[i] ? values[i] : ""));
    }
    PyObject *args = PY.f_PyTuple_New(2);
    PY.f_PyTuple_SetItem(args, 0, vrs);
    PY.f_PyTuple_SetItem(args, 1, vals);
    int status = core_call(core, "set_string", args, NULL);
    gil_give(&gil);
    return status;
}

int core_state_get(FmuCore *core, CoreState **out)
{
    if (core->child) return child_state_get(core, out);
    Gil gil;
    gil_take(&gil);
    PyObject *obj = NULL;
    int status = core_call(core, "get_state", NULL, &obj);
    if (status >= LOG_ERROR && obj) { PY.f_Py_DecRef(obj); obj = NULL; }
    gil_give(&gil);
    if (status >= LOG_ERROR) return status;
    CoreState *st = calloc(1, sizeof *st);
    st->object = obj;
    *out = st;
    return status;
}

int core_state_set(FmuCore *core, CoreState *st)
{
    int status;
    if (core->child) {
        status = child_state_set(core, st);
    } else if (!st->object) {
        /* bytes only (deserialized in a process whose instances run in children) */
        core_log(core, LOG_ERROR, "logStatusError", "%s: the FMU state holds no state object",
                 core->name);
        return LOG_ERROR;
    } else {
        Gil gil;
        gil_take(&gil);
        PY.f_Py_IncRef(st->object);
        PyObject *args = PY.f_PyTuple_New(1);
        PY.f_PyTuple_SetItem(args, 0, st->object);
        status = core_call(core, "set_state", args, NULL);
        gil_give(&gil);
    }
    core->stale = 0;
    return status;
}

int core_state_bytes(FmuCore *core, CoreState *st)
{
    if (st->bytes) return LOG_OK;
    if (core->child || !st->object) {
        core_log(core, LOG_ERROR, "logStatusError", "%s: the FMU state has no bytes", core->name);
        return LOG_ERROR;
    }
    Gil gil;
    gil_take(&gil);
    PY.f_Py_IncRef(st->object);
    PyObject *args = PY.f_PyTuple_New(1), *blob = NULL;
    PY.f_PyTuple_SetItem(args, 0, st->object);
    int status = core_call(core, "serialize", args, &blob);
    char *data = NULL;
    Py_ssize_t n = 0;
    if (status < LOG_ERROR && blob && PY.f_PyBytes_AsStringAndSize(blob, &data, &n) == 0) {
        st->bytes = malloc(n ? (size_t)n : 1);
        memcpy(st->bytes, data, (size_t)n);
        st->size = (size_t)n;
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

int core_state_from_bytes(FmuCore *core, const unsigned char *bytes, size_t size, CoreState **out)
{
    PyObject *obj = NULL;
    int status = LOG_OK;
    if (!core->child) {     /* a child reads the bytes when the state is set */
        Gil gil;
        gil_take(&gil);
        PyObject *args = PY.f_PyTuple_New(1);
        PY.f_PyTuple_SetItem(args, 0, PY.f_PyBytes_FromStringAndSize((const char *)bytes, (Py_ssize_t)size));
        status = core_call(core, "deserialize", args, &obj);
        if (status >= LOG_ERROR && obj) { PY.f_Py_DecRef(obj); obj = NULL; }
        gil_give(&gil);
        if (status >= LOG_ERROR) return status;
    }
    CoreState *st = calloc(1, sizeof *st);
    st->object = obj;
    st->bytes = malloc(size ? size : 1);
    memcpy(st->bytes, bytes, size);
    st->size = size;
    *out = st;
    return status;
}

void core_state_free(CoreState *st)
{
    if (!st) return;
    if (st->object && runtime_alive()) {
        Gil gil;
        gil_take(&gil);
        PY.f_Py_DecRef(st->object);
        gil_give(&gil);
    }
    free(st->bytes);
    free(st);
}

/* ------------------------------------------------------------------ state frame
 * magic "PYFMUST1" | u32 version | u32 machine state | f64 time | u32 guid length | guid |
 * u64 payload length | payload | u64 FNV-1a of everything before; little-endian. */
static const unsigned char MAGIC[8] = {'P', 'Y', 'F', 'M', 'U', 'S', 'T', '1'};
enum { FRAME_VERSION = 1 };

static uint64_t fnv1a(const unsigned char *p, size_t n)
{
    uint64_t h = 1469598103934665603ULL;
    for (size_t i = 0; i < n; i++) { h ^= p[i]; h *= 1099511628211ULL; }
    return h;
}

static void put(unsigned char **p, uint64_t v, int bytes)
{
    for (int i = 0; i < bytes; i++) *(*p)++ = (unsigned char)(v >> (8 * i));
}

static uint64_t get(const unsigned char **p, int bytes)
{
    uint64_t v = 0;
    for (int i = 0; i < bytes; i++) v |= (uint64_t)(*(*p)++) << (8 * i);
    return v;
}

size_t frame_size(const char *guid, size_t payload)
{
    return 8 + 4 + 4 + 8 + 4 + strlen(guid) + 8 + payload + 8;
}

void frame_write(unsigned char *out, const char *guid, uint32_t machine_state, double time,
                 const unsigned char *payload, size_t payload_size)
{
    unsigned char *p = out;
    uint64_t tbits;
    memcpy(p, MAGIC, 8); p += 8;
    put(&p, FRAME_VERSION, 4);
    put(&p, machine_state, 4);
    memcpy(&tbits, &time, 8);
    put(&p, tbits, 8);
    size_t g = strlen(guid);
    put(&p, g, 4);
    memcpy(p, guid, g); p += g;
    put(&p, payload_size, 8);
    memcpy(p, payload, payload_size); p += payload_size;
    put(&p, fnv1a(out, (size_t)(p - out)), 8);
}

int frame_read(const unsigned char *data, size_t size, const char *guid,
               const unsigned char **payload, size_t *payload_size,
               uint32_t *machine_state, double *time, const char **why)
{
    const unsigned char *p = data;
    size_t g = strlen(guid);
    if (!data || size < frame_size("", 0) || memcmp(p, MAGIC, 8)) {
        *why = "not a serialized state of this FMU type (no state header)";
        return -1;
    }
    p += 8;
    if (get(&p, 4) != FRAME_VERSION) { *why = "serialized state of another format version"; return -1; }
    *machine_state = (uint32_t)get(&p, 4);
    uint64_t tbits = get(&p, 8);
    memcpy(time, &tbits, 8);
    uint64_t glen = get(&p, 4);
    if (glen > size - (size_t)(p - data)) { *why = "truncated serialized state"; return -1; }
    int same = glen == g && !memcmp(p, guid, g);
    p += glen;
    if ((size_t)(p - data) + 16 > size) { *why = "truncated serialized state"; return -1; }
    uint64_t n = get(&p, 8);
    if (n != size - (size_t)(p - data) - 8) { *why = "truncated or padded serialized state"; return -1; }
    const unsigned char *body = p;
    p += n;
    const unsigned char *end = p;
    if (get(&p, 8) != fnv1a(data, (size_t)(end - data))) { *why = "corrupted serialized state (check failed)"; return -1; }
    if (!same) { *why = "serialized state of another FMU (GUID differs)"; return -1; }
    *payload = body;
    *payload_size = (size_t)n;
    return 0;
}
