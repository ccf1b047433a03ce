/* Finding, loading and starting the Python runtime of an FMU (see fmu_python.h).
 *
 * Order:
 *  1. the host process already runs an initialized interpreter (fmpy, libcosimpy, ecospy, or
 *     another of our FMUs started one): Py_IsInitialized is found in the global namespace and
 *     returns true.  If its version is the build's major.minor, it is used as it is; only the
 *     recorded module folders are appended to sys.path (by the adapter).  If it is another
 *     version, nothing is loaded: runtime_foreign() then names it, and every instance runs its
 *     Python side in a child process that starts the runtime of step 2 (child_core.c);
 *  2. otherwise the runtime file is read: $FMU_PYTHON_CONFIG if set, else python.cfg beside
 *     this library (written by the build).  Its `library` is loaded with RTLD_GLOBAL (so that
 *     extension modules and the other FMUs find its symbols), an isolated interpreter is
 *     configured with its `home`, `prefix`, `executable` and `path` lines as the module search
 *     path, started, and the GIL released.  PYTHONMALLOC=malloc|malloc_debug selects Python's
 *     allocator (for memory checkers); no other environment variable is read.
 *     A portable FMU's runtime file names its own runtime with paths relative to the file's
 *     folder, `preload` libraries (loaded first, RTLD_GLOBAL: what its extension modules need
 *     beyond glibc), and what the carried binaries need of the machine: `glibc` (the lowest
 *     version) and `cpu` (x86-64 level), both checked before anything is loaded, as is every
 *     named file's readability: a missing or unreadable part is named in one line.
 * The interpreter is never finalized: other FMUs, the host or its threads may still use it.
 *
 * Starting is serialized twice: within this library by a mutex, and between the libraries of
 * one process (every FMU carries its own copy of this file, each with its own mutex) by an
 * exclusive flock on the process's executable (/proc/self/exe; the recorded libpython file if
 * that cannot be opened: portable FMUs each carry their own copy of libpython, so only a file
 * they all share serializes them), held from the probe for a running interpreter until the
 * new one is started.  Two FMUs instantiated at once by two threads of
 * a host without Python therefore start one interpreter, and the second one joins it.  (The
 * lock is the kernel's, so it also makes other processes starting the same runtime wait for
 * that moment; it is released with the file, also if the process dies.)
 */
#define _GNU_SOURCE
#include "fmu_python.h"

#include <dlfcn.h>
#include <errno.h>
#include <gnu/libc-version.h>
#include <fcntl.h>
#include <sys/file.h>
#include <unistd.h>
#include <pthread.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

PyApi PY;

#define MAX_PATHS 32
typedef struct {
    char file[4096];
    char library[4096];
    char home[4096];
    char prefix[4096];
    char executable[4096];
    char *paths[MAX_PATHS + 1];
    int npaths;
    char *preload[MAX_PATHS];
    int npreload;
    char glibc[32];                     /* lowest glibc the carried binaries need, or "" */
    char cpu[32];                       /* x86-64 level they need, or "" */
} RuntimeFile;

static RuntimeFile cfg;
static pthread_mutex_t start_lock = PTHREAD_MUTEX_INITIALIZER;
static int started;                   /* 1: runtime usable */
static char start_error[1024];        /* why it is not, once tried and failed */
static __thread int thread_known;     /* this thread has a Python thread state of its own */
static char foreign[32];              /* the host's Python version, when not the build's */
static int serving;                   /* this process is a child serving one instance */

const char *runtime_foreign(void)
{
    return foreign[0] ? foreign : NULL;
}

void runtime_serving(void)
{
    serving = 1;
}

static const char *const no_paths[] = {NULL};

const char *const *runtime_search_path(void)
{
    return cfg.npaths ? (const char *const *)cfg.paths : no_paths;
}

/* Directory of this library (to find python.cfg beside it). */
static void library_dir(char *out, size_t size)
{
    Dl_info info;
    out[0] = 0;
    if (dladdr((void *)library_dir, &info) && info.dli_fname) {
        snprintf(out, size, "%s", info.dli_fname);
        char *slash = strrchr(out, '/');
        if (slash) *slash = 0; else snprintf(out, size, ".");
    }
}

/* `value` as a path: relative ones are relative to the runtime file's folder. */
static void resolve_path(char *out, size_t size, const char *value)
{
    if (value[0] == '/' || !value[0]) { snprintf(out, size, "%s", value); return; }
    const char *slash = strrchr(cfg.file, '/');
    if (!slash) { snprintf(out, size, "%s", value); return; }
    snprintf(out, size, "%.*s/%s", (int)(slash - cfg.file), cfg.file, value);
}

static char *path_dup(const char *value)
{
    char full[4200];
    resolve_path(full, sizeof full, value);
    return strdup(full);
}

static int read_runtime_file(char *why, size_t size)
{
    const char *env = getenv("FMU_PYTHON_CONFIG");
    if (env && *env) {
        snprintf(cfg.file, sizeof cfg.file, "%s", env);
    } else {
        char dir[4000];
        library_dir(dir, sizeof dir);
        snprintf(cfg.file, sizeof cfg.file, "%s/python.cfg", dir);
    }
    for (int i = 0; i < cfg.npaths; i++) free(cfg.paths[i]);     /* a retry reads it again */
    for (int i = 0; i < cfg.npreload; i++) free(cfg.preload[i]);
    cfg.npaths = cfg.npreload = 0;
    cfg.library[0] = cfg.home[0] = cfg.prefix[0] = cfg.executable[0] = 0;
    cfg.glibc[0] = cfg.cpu[0] = 0;
    FILE *f = fopen(cfg.file, "r");
    if (!f) {
        snprintf(why, size, "cannot read the runtime file %s%s", cfg.file,
                 env && *env ? " (FMU_PYTHON_CONFIG)" : "");
        return -1;
    }
    char line[4200];
    while (fgets(line, sizeof line, f)) {
        line[strcspn(line, "\r\n")] = 0;
        if (line[0] == '#' || !line[0]) continue;
        char *eq = strchr(line, '=');
        if (!eq) continue;
        *eq = 0;
        const char *key = line, *value = eq + 1;
        if (!strcmp(key, "library")) resolve_path(cfg.library, sizeof cfg.library, value);
        else if (!strcmp(key, "home")) resolve_path(cfg.home, sizeof cfg.home, value);
        else if (!strcmp(key, "prefix")) resolve_path(cfg.prefix, sizeof cfg.prefix, value);
        else if (!strcmp(key, "executable")) resolve_path(cfg.executable, sizeof cfg.executable, value);
        else if (!strcmp(key, "path") && cfg.npaths < MAX_PATHS) cfg.paths[cfg.npaths++] = path_dup(value);
        else if (!strcmp(key, "preload") && cfg.npreload < MAX_PATHS) cfg.preload[cfg.npreload++] = path_dup(value);
        else if (!strcmp(key, "glibc")) snprintf(cfg.glibc, sizeof cfg.glibc, "%s", value);
        else if (!strcmp(key, "cpu")) snprintf(cfg.cpu, sizeof cfg.cpu, "%s", value);
    }
    fclose(f);
    if (!cfg.library[0]) {
        snprintf(why, size, "the runtime file %s names no library", cfg.file);
        return -1;
    }
    return 0;
}

/* Resolve every function of PY_FUNCTIONS from `handle`; -1 and the first missing name. */
static int resolve(void *handle, char *why, size_t size, const char *where)
{
    void *sym;
#define PY_RESOLVE(ret, name, args) \
    sym = dlsym(handle, #name); \
    if (!sym) { snprintf(why, size, "%s lacks %s", where, #name); return -1; } \
    PY.f_##name = (ret (*) args)sym;
    PY_FUNCTIONS(PY_RESOLVE)
#undef PY_RESOLVE
    PY.is_finalizing = (int (*)(void))dlsym(handle, "Py_IsFinalizing");
    if (!PY.is_finalizing) PY.is_finalizing = (int (*)(void))dlsym(handle, "_Py_IsFinalizing");
    if (!PY.is_finalizing) { snprintf(why, size, "%s lacks Py_IsFinalizing", where); return -1; }
    PY.none = (PyObject *)dlsym(handle, "_Py_NoneStruct");
    if (!PY.none) { snprintf(why, size, "%s lacks _Py_NoneStruct", where); return -1; }
    return 0;
}

static int version_matches(char *why, size_t size, const char *where)
{
    char want[16];
    snprintf(want, sizeof want, "%d.%d.", PY_MAJOR_VERSION, PY_MINOR_VERSION);
    const char *have = PY.f_Py_GetVersion();
    if (strncmp(have, want, strlen(want))) {
        char v[16];
        snprintf(v, sizeof v, "%.*s", (int)strcspn(have, " "), have);
        snprintf(why, size, "%s is Python %s; this FMU was built for Python %d.%d", where, v,
                 PY_MAJOR_VERSION, PY_MINOR_VERSION);
        return -1;
    }
    return 0;
}

#define CHECK(call, what) do { PyStatus s_ = (call); \
    if (PY.f_PyStatus_Exception(s_)) { \
        snprintf(why, size, "Python %s failed to start from %s (%s: %s)", cfg.library, cfg.file, \
                 what, s_.err_msg ? s_.err_msg : "error"); \
        PY.f_PyConfig_Clear(&config); return -1; } } while (0)

static int start_own(char *why, size_t size)
{
    const char *alloc = getenv("PYTHONMALLOC");
    PyPreConfig pre;
    PY.f_PyPreConfig_InitIsolatedConfig(&pre);
    if (alloc && !strcmp(alloc, "malloc")) pre.allocator = PYMEM_ALLOCATOR_MALLOC;
    if (alloc && !strcmp(alloc, "malloc_debug")) pre.allocator = PYMEM_ALLOCATOR_MALLOC_DEBUG;
    PyStatus ps = PY.f_Py_PreInitialize(&pre);
    if (PY.f_PyStatus_Exception(ps)) {
        snprintf(why, size, "Python %s failed to pre-initialize (%s)", cfg.library,
                 ps.err_msg ? ps.err_msg : "error");
        return -1;
    }
    PyConfig config;
    PY.f_PyConfig_InitIsolatedConfig(&config);
    config.install_signal_handlers = 0;     /* the host's signals stay the host's */
    config.site_import = 1;                 /* .pth files of the recorded site-packages */
    if (cfg.home[0]) CHECK(PY.f_PyConfig_SetBytesString(&config, &config.home, cfg.home), "home");
    if (cfg.home[0]) {
        CHECK(PY.f_PyConfig_SetBytesString(&config, &config.base_prefix, cfg.home), "home");
        CHECK(PY.f_PyConfig_SetBytesString(&config, &config.base_exec_prefix, cfg.home), "home");
    }
    const char *prefix = cfg.prefix[0] ? cfg.prefix : cfg.home;
    if (prefix[0]) {
        CHECK(PY.f_PyConfig_SetBytesString(&config, &config.prefix, prefix), "prefix");
        CHECK(PY.f_PyConfig_SetBytesString(&config, &config.exec_prefix, prefix), "prefix");
    }
    if (cfg.executable[0]) {
        CHECK(PY.f_PyConfig_SetBytesString(&config, &config.executable, cfg.executable), "executable");
        CHECK(PY.f_PyConfig_SetBytesString(&config, &config.program_name, cfg.executable), "executable");
    }
    config.module_search_paths_set = 1;
    for (int i = 0; i < cfg.npaths; i++) {
        wchar_t *w = PY.f_Py_DecodeLocale(cfg.paths[i], NULL);
        if (!w) { snprintf(why, size, "cannot decode path %s", cfg.paths[i]); PY.f_PyConfig_Clear(&config); return -1; }
        PyStatus s = PY.f_PyWideStringList_Append(&config.module_search_paths, w);
        PY.f_PyMem_RawFree(w);
        CHECK(s, "path");
    }
    CHECK(PY.f_Py_InitializeFromConfig(&config), "initialize");
    PY.f_PyConfig_Clear(&config);
    /* This thread now holds the GIL with the main thread state: release it, keep the state. */
    PY.f_PyEval_SaveThread();
    thread_known = 1;
    return 0;
}

/* "2.35" -> 2035 */
static int version_number(const char *v)
{
    int major = 0, minor = 0;
    sscanf(v, "%d.%d", &major, &minor);
    return major * 1000 + minor;
}

/* What the carried binaries need of this machine: glibc and CPU level. */
static int machine_fits(char *why, size_t size)
{
    const char *have = gnu_get_libc_version();
    if (cfg.glibc[0] && version_number(have) < version_number(cfg.glibc)) {
        snprintf(why, size, "this FMU's Python runtime needs glibc %s or newer; this machine has "
                 "glibc %s (%s)", cfg.glibc, have, cfg.file);
        return -1;
    }
    if (cfg.cpu[0]) {
        __builtin_cpu_init();
        int ok = 1;
        if (!strcmp(cfg.cpu, "x86-64-v2")) ok = __builtin_cpu_supports("x86-64-v2");
        else if (!strcmp(cfg.cpu, "x86-64-v3")) ok = __builtin_cpu_supports("x86-64-v3");
        else if (!strcmp(cfg.cpu, "x86-64-v4")) ok = __builtin_cpu_supports("x86-64-v4");
        if (!ok) {
            snprintf(why, size, "this FMU's Python runtime needs an %s CPU; this one is older "
                     "(%s)", cfg.cpu, cfg.file);
            return -1;
        }
    }
    return 0;
}

/* Every file and folder the runtime file names must be readable. */
static int files_readable(char *why, size_t size)
{
    const char *missing = NULL;
    if (access(cfg.library, R_OK)) missing = cfg.library;
    for (int i = 0; !missing && i < cfg.npreload; i++)
        if (access(cfg.preload[i], R_OK)) missing = cfg.preload[i];
    for (int i = 0; !missing && i < cfg.npaths; i++)
        if (access(cfg.paths[i], R_OK)) missing = cfg.paths[i];
    if (missing) {
        snprintf(why, size, "no Python runtime: %s, named in %s, cannot be read (%s)", missing,
                 cfg.file, strerror(errno));
        return -1;
    }
    return 0;
}

static int start_locked(char *why, size_t size)
{
    char file_error[1024];
    int have_file = read_runtime_file(file_error, sizeof file_error) == 0;
    void *probe = dlsym(RTLD_DEFAULT, "Py_IsInitialized");
    if (probe && ((int (*)(void))probe)()) {
        const char *(*version)(void) = (const char *(*)(void))dlsym(RTLD_DEFAULT, "Py_GetVersion");
        char want[16];
        snprintf(want, sizeof want, "%d.%d.", PY_MAJOR_VERSION, PY_MINOR_VERSION);
        if (!serving && version && strncmp(version(), want, strlen(want))) {
            /* another Python: none of its functions is used; the instances run in children */
            snprintf(foreign, sizeof foreign, "%.*s", (int)strcspn(version(), " "), version());
            return 0;
        }
        /* the recorded folders, if any, are appended to the host's sys.path (by the adapter) */
        if (resolve(RTLD_DEFAULT, why, size, "the host's Python") ||
            version_matches(why, size, "the host's Python"))
            return -1;
        return 0;
    }
    if (!have_file) {
        snprintf(why, size, "%s", file_error);
        char more[1024];
        snprintf(more, sizeof more, "no Python runtime: the host has no initialized interpreter "
                 "(Py_IsInitialized %s) and %s", probe ? "false" : "not found", why);
        snprintf(why, size, "%s", more);
        return -1;
    }
    if (machine_fits(why, size) || files_readable(why, size))
        return -1;
    for (int i = 0; i < cfg.npreload; i++) {
        if (!dlopen(cfg.preload[i], RTLD_NOW | RTLD_GLOBAL)) {
            const char *e = dlerror();
            snprintf(why, size, "the Python runtime of %s cannot load %s (%s)", cfg.file,
                     cfg.preload[i], e ? e : "?");
            return -1;
        }
    }
    void *lib = dlopen(cfg.library, RTLD_NOW | RTLD_GLOBAL);
    if (!lib) {
        const char *e = dlerror();
        snprintf(why, size, "no Python runtime: the host has no initialized interpreter "
                 "(Py_IsInitialized %s) and the library %s named in %s cannot be loaded (%s)",
                 probe ? "false" : "not found", cfg.library, cfg.file, e ? e : "?");
        return -1;
    }
    char where[4200];
    snprintf(where, sizeof where, "%s (from %s)", cfg.library, cfg.file);
    if (resolve(lib, why, size, where) || version_matches(why, size, where))
        return -1;
    if (PY.f_Py_IsInitialized())
        return 0;       /* started by someone else meanwhile (the library was already loaded) */
    return start_own(why, size);
}

/* The lock between the libraries of a process (see the top): an open file with flock held,
 * or -1 when neither the executable nor the recorded library can be opened. */
static int lock_runtime(void)
{
    char ignored[1024];
    int fd = open("/proc/self/exe", O_RDONLY | O_CLOEXEC);
    if (fd < 0) {
        if (read_runtime_file(ignored, sizeof ignored)) return -1;
        fd = open(cfg.library, O_RDONLY | O_CLOEXEC);
    }
    if (fd < 0) return -1;
    while (flock(fd, LOCK_EX) != 0) {
        if (errno != EINTR) { close(fd); return -1; }
    }
    return fd;
}

int runtime_start(char *why, size_t size)
{
    pthread_mutex_lock(&start_lock);
    if (!started && !start_error[0]) {
        /* a child serving one instance (child_serve.c) has no other library to wait for */
        int fd = serving ? -1 : lock_runtime();
        if (start_locked(start_error, sizeof start_error) == 0) started = 1;
        if (fd >= 0) close(fd);         /* releases the flock */
        else if (!start_error[0]) snprintf(start_error, sizeof start_error, "no Python runtime");
    }
    int ok = started;
    if (!ok) snprintf(why, size, "%s", start_error);
    /* a later instantiation retries (e.g. after the host started Python, or fixed the file) */
    if (!ok) start_error[0] = 0;
    pthread_mutex_unlock(&start_lock);
    return ok ? 0 : -1;
}

int runtime_alive(void)
{
    return started && !foreign[0] && PY.f_Py_IsInitialized() && !PY.is_finalizing();
}

void gil_take(Gil *gil)
{
    if (!thread_known) {
        thread_known = 1;
        if (!PY.f_PyGILState_GetThisThreadState()) {
            /* A thread Python has not seen (a host's worker thread): give it a thread state
             * that lives as long as the thread, so later calls only take and give the GIL. */
            PY.f_PyGILState_Ensure();
            PY.f_PyEval_SaveThread();
        }
    }
    gil->state = PY.f_PyGILState_Ensure();
}

void gil_give(Gil *gil)
{
    PY.f_PyGILState_Release(gil->state);
}
