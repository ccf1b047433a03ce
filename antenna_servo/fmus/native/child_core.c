/* The core operations (fmu_python.h) for a host that runs another Python version: the
 * instance's Python side runs in a child process, and each operation that needs Python is one
 * round trip over a socket (child_link.h).  The values stay in shared memory, so get and set
 * remain memory accesses.
 *
 * The child is the FMU's own library, loaded by a small executable beside it (child_main.c,
 * CHILD_EXECUTABLE) that the dynamic loader runs (an FMU archive keeps no execute permission);
 * there it starts the runtime of python.cfg as a host without Python would.  It dies with the
 * host: its end of the socket reads end-of-file when the host is gone, and, when the host's
 * main thread started it, PR_SET_PDEATHSIG kills it too (the signal follows the thread that
 * forked, so a worker thread's child relies on the socket alone).  Every wait is bounded
 * (SO_RCVTIMEO: FMU_PYTHON_CHILD_TIMEOUT seconds, default 60; starting the child may take
 * up to 120 s): a child that died or does not answer gives one logged line and a fatal status,
 * and is killed.  Freeing closes the socket: the child exits by itself (it gets 10 s, then it is
 * killed).
 */
#define _GNU_SOURCE
#include "fmu_python.h"
#include "child_link.h"

#include <dlfcn.h>
#include <fcntl.h>
#include <limits.h>
#include <signal.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/mman.h>
#include <sys/prctl.h>
#include <sys/syscall.h>
#include <sys/wait.h>
#include <time.h>
#include <unistd.h>

extern char **environ;

#define LOADER "/lib64/ld-linux-x86-64.so.2"    /* the x86-64 ABI's fixed path */
enum { START_TIMEOUT_S = 120, CALL_TIMEOUT_S = 60 };

struct ChildLink {
    pid_t pid;
    int fd;
    unsigned char *memory;          /* the shared values and dirty list */
    size_t memory_size;
    unsigned char *buf;             /* the last reply's payload (grown as needed) */
    size_t cap;
    int timeout_s;                  /* of a call */
    int dead;                       /* died or hung: every later call is fatal */
};

static int call_timeout(void)
{
    const char *env = getenv("FMU_PYTHON_CHILD_TIMEOUT");
    int s = env && *env ? atoi(env) : 0;
    return s > 0 ? s : CALL_TIMEOUT_S;
}

static void set_timeout(int fd, int seconds)
{
    struct timeval tv = {.tv_sec = seconds, .tv_usec = 0};
    setsockopt(fd, SOL_SOCKET, SO_RCVTIMEO, &tv, sizeof tv);
    setsockopt(fd, SOL_SOCKET, SO_SNDTIMEO, &tv, sizeof tv);
}

enum { GONE = -2 };      /* reaped by someone else (a host's SIGCHLD handler): never kill it */

/* Wait up to `ms` for the child to end; its wait status, -1 if it did not, or GONE. */
static int reap(pid_t pid, int ms)
{
    int st;
    for (int waited = 0;; waited++) {
        pid_t r = waitpid(pid, &st, WNOHANG);
        if (r == pid) return st;
        if (r < 0 && errno == EINTR) continue;
        if (r < 0) return GONE;
        if (waited >= ms) return -1;
        nanosleep(&(struct timespec){0, 1000000}, NULL);
    }
}

/* The child is gone or hung: kill it, log one line, and fail every later call. */
static int lost(FmuCore *core, const char *fn, int hung)
{
    ChildLink *link = core->child;
    char what[160];
    int st = hung ? -1 : reap(link->pid, 1000);
    if (st == -1) {
        kill(link->pid, SIGKILL);
        st = reap(link->pid, 5000);
    }
    if (st == GONE) st = -1;
    if (hung)
        snprintf(what, sizeof what, "did not answer within %d s and was killed", link->timeout_s);
    else if (st != -1 && WIFEXITED(st))
        snprintf(what, sizeof what, "exited with status %d", WEXITSTATUS(st));
    else if (st != -1 && WIFSIGNALED(st))
        snprintf(what, sizeof what, "was killed by signal %d (%s)", WTERMSIG(st), strsignal(WTERMSIG(st)));
    else
        snprintf(what, sizeof what, "closed its connection");
    core_log(core, LOG_FATAL, "logStatusFatal", "%s: %s: the Python child process (pid %d) %s",
             core->name, fn, (int)link->pid, what);
    link->dead = 1;
    link->pid = 0;
    close(link->fd);
    link->fd = -1;
    return LOG_FATAL;
}

/* One request and its reply (the block's messages on the way go to the host's logger);
 * the reply's payload is in link->buf, its header in *reply. */
static int round_trip(FmuCore *core, const char *fn, LinkHeader *request, const void *payload,
                      size_t size, LinkHeader *reply)
{
    ChildLink *link = core->child;
    if (link->dead) {
        core_log(core, LOG_FATAL, "logStatusFatal", "%s: %s: the Python child process is gone",
                 core->name, fn);
        return LOG_FATAL;
    }
    /* the child consumes the dirty list: clear the marks that kept it unique */
    if (core->dirty)
        for (uint32_t i = 1; i <= core->dirty[0]; i++) core->marked[core->dirty[i]] = 0;
    if (link_send(link->fd, request, payload, size))
        return lost(core, fn, errno == EAGAIN);
    for (;;) {
        int rc = link_read(link->fd, reply, sizeof *reply);
        if (rc <= 0 || reply->size > LINK_MAX_PAYLOAD) return lost(core, fn, rc < 0 && errno == EAGAIN);
        if (reply->size + 1 > link->cap) {
            unsigned char *grown = realloc(link->buf, reply->size + 1);
            if (!grown) return lost(core, fn, 0);
            link->buf = grown;
            link->cap = reply->size + 1;
        }
        rc = link_read(link->fd, link->buf, reply->size);
        if (reply->size && rc <= 0) return lost(core, fn, rc < 0 && errno == EAGAIN);
        link->buf[reply->size] = 0;
        if (reply->op == OP_REPLY) return reply->status;
        if (reply->op == OP_LOG) {
            const char *category = (const char *)link->buf;
            size_t n = strnlen(category, reply->size);
            const char *text = n < reply->size ? category + n + 1 : "";
            core_log(core, reply->status, category, "%s", text);
        }
    }
}

static int call(FmuCore *core, const char *fn, uint32_t op, const void *payload, size_t size)
{
    LinkHeader request = {.op = op}, reply;
    return round_trip(core, fn, &request, payload, size, &reply);
}

/* Fork and exec the child; 0, or -1 and why. */
static int spawn(ChildLink *link, int *memfd, char *why, size_t size)
{
    Dl_info info;
    char library[PATH_MAX], executable[PATH_MAX + 32];
    if (!dladdr((void *)spawn, &info) || !info.dli_fname || !realpath(info.dli_fname, library)) {
        snprintf(why, size, "cannot find this FMU's library file");
        return -1;
    }
    snprintf(executable, sizeof executable, "%s", library);
    char *slash = strrchr(executable, '/');
    snprintf(slash ? slash + 1 : executable, sizeof executable - (slash ? (size_t)(slash + 1 - executable) : 0),
             "%s", CHILD_EXECUTABLE);
    if (access(executable, R_OK) || access(LOADER, X_OK)) {
        snprintf(why, size, "cannot run %s (through %s): %s", executable, LOADER, strerror(errno));
        return -1;
    }
    int sv[2];
    if (socketpair(AF_UNIX, SOCK_STREAM | SOCK_CLOEXEC, 0, sv)) {
        snprintf(why, size, "socketpair: %s", strerror(errno));
        return -1;
    }
    *memfd = memfd_create("fmu-values", MFD_CLOEXEC);
    if (*memfd < 0) {
        snprintf(why, size, "memfd_create: %s", strerror(errno));
        close(sv[0]); close(sv[1]);
        return -1;
    }
    char fd_arg[16], memfd_arg[16];
    snprintf(fd_arg, sizeof fd_arg, "%d", sv[1]);
    snprintf(memfd_arg, sizeof memfd_arg, "%d", *memfd);
    char *argv[] = {LOADER, executable, library, fd_arg, memfd_arg, NULL};
    pid_t parent = getpid();
    int main_thread = syscall(SYS_gettid) == parent;
    pid_t pid = fork();
    if (pid == 0) {
        /* only async-signal-safe calls until exec (the host may have threads) */
        if (main_thread) prctl(PR_SET_PDEATHSIG, SIGKILL);
        if (getppid() != parent) _exit(127);
        struct sigaction ignore = {.sa_handler = SIG_IGN};
        sigaction(SIGINT, &ignore, NULL);       /* the host decides about interrupts */
        sigset_t none;
        sigemptyset(&none);
        sigprocmask(SIG_SETMASK, &none, NULL);
        fcntl(sv[1], F_SETFD, 0);
        fcntl(*memfd, F_SETFD, 0);
        execve(LOADER, argv, environ);
        _exit(127);
    }
    close(sv[1]);
    if (pid < 0) {
        snprintf(why, size, "fork: %s", strerror(errno));
        close(sv[0]); close(*memfd);
        return -1;
    }
    link->pid = pid;
    link->fd = sv[0];
    return 0;
}

int child_create(FmuCore *core, int visible)
{
    ChildLink *link = calloc(1, sizeof *link);
    if (!link) return LOG_ERROR;
    link->fd = -1;
    link->timeout_s = call_timeout();
    char why[1200];
    int memfd = -1;
    if (spawn(link, &memfd, why, sizeof why)) {
        core_log(core, LOG_ERROR, "logStatusError", "%s: the host runs Python %s, so this FMU "
                 "(Python %d.%d) runs in a child process, which cannot start: %s", core->name,
                 runtime_foreign(), PY_MAJOR_VERSION, PY_MINOR_VERSION, why);
        free(link);
        return LOG_ERROR;
    }
    core->child = link;
    size_t nr = strlen(core->resources), nn = strlen(core->name);
    char *payload = malloc(nr + nn + 2);
    memcpy(payload, core->resources, nr + 1);
    memcpy(payload + nr + 1, core->name, nn + 1);
    LinkHeader request = {.op = OP_CREATE, .status = visible}, reply;
    set_timeout(link->fd, link->timeout_s > START_TIMEOUT_S ? link->timeout_s : START_TIMEOUT_S);
    int status = round_trip(core, "instantiate", &request, payload, nr + nn + 2, &reply);
    free(payload);
    if (!link->dead) set_timeout(link->fd, link->timeout_s);
    if (status >= LOG_ERROR || reply.size != reply.count) {
        close(memfd);
        if (status < LOG_ERROR) status = LOG_ERROR;
        return status;
    }
    link->memory_size = link_memory_size(reply.count);
    link->memory = mmap(NULL, link->memory_size, PROT_READ | PROT_WRITE, MAP_SHARED, memfd, 0);
    close(memfd);
    if (link->memory == MAP_FAILED) {
        link->memory = NULL;
        core_log(core, LOG_ERROR, "logStatusError", "%s: cannot map the child's values (%s)",
                 core->name, strerror(errno));
        return LOG_ERROR;
    }
    core->count = reply.count;
    core->values = (double *)link->memory;
    core->dirty = (uint32_t *)(link->memory + reply.count * sizeof(double));
    core->flags = malloc(reply.count ? reply.count : 1);
    core->marked = calloc(reply.count ? reply.count : 1, 1);
    memcpy(core->flags, link->buf, reply.count);
    return status;
}

void child_destroy(FmuCore *core)
{
    ChildLink *link = core->child;
    if (link->fd >= 0) close(link->fd);       /* the child reads end-of-file and exits */
    /* it exits at once; a child slowed down (under a profiler) gets 10 s before the kill */
    if (link->pid > 0 && reap(link->pid, 10000) == -1) {
        kill(link->pid, SIGKILL);
        reap(link->pid, 5000);
    }
    if (link->memory) munmap(link->memory, link->memory_size);
    free(link->buf);
    free(link);
    core->child = NULL;
    core->values = NULL;      /* pointed into the shared memory */
    core->dirty = NULL;
}

int child_do_step(FmuCore *core, double t, double h)
{
    LinkHeader request = {.op = OP_DO_STEP, .a = t, .b = h}, reply;
    int status = round_trip(core, "doStep", &request, NULL, 0, &reply);
    core->stale = 0;
    return status;
}

int child_refresh(FmuCore *core)
{
    int status = call(core, "refresh", OP_REFRESH, NULL, 0);
    core->stale = 0;
    return status;
}

int child_setup_experiment(FmuCore *core, double start, int has_stop, double stop,
                           int has_tolerance, double tolerance)
{
    LinkHeader request = {.op = OP_SETUP, .status = (has_stop ? 1 : 0) | (has_tolerance ? 2 : 0),
                          .a = start, .b = stop, .c = tolerance}, reply;
    return round_trip(core, "setupExperiment", &request, NULL, 0, &reply);
}

int child_simple(FmuCore *core, const char *method)
{
    return call(core, method, OP_SIMPLE, method, strlen(method) + 1);
}

int child_get_string(FmuCore *core, const uint32_t *vr, size_t n, const char **out)
{
    LinkHeader request = {.op = OP_GET_STRING, .count = (uint32_t)n}, reply;
    int status = round_trip(core, "getString", &request, vr, n * sizeof *vr, &reply);
    if (status >= LOG_ERROR) return status;
    const char **text = calloc(n ? n : 1, sizeof *text);
    const char *p = (const char *)core->child->buf, *end = p + reply.size;
    for (size_t i = 0; text && i < n; i++) {
        text[i] = p < end ? p : "";
        p += p < end ? strlen(p) + 1 : 0;
    }
    core_keep_strings(core, text, text ? n : 0);
    free(text);
    for (size_t i = 0; i < n; i++) out[i] = i < core->nstrings ? core->strings[i] : "";
    return status;
}

int child_set_string(FmuCore *core, const uint32_t *vr, size_t n, const char *const *values)
{
    size_t size = n * sizeof *vr;
    for (size_t i = 0; i < n; i++) size += strlen(values[i] ? values[i] : "") + 1;
    unsigned char *payload = malloc(size ? size : 1), *p = payload + n * sizeof *vr;
    memcpy(payload, vr, n * sizeof *vr);
    for (size_t i = 0; i < n; i++) {
        const char *s = values[i] ? values[i] : "";
        memcpy(p, s, strlen(s) + 1);
        p += strlen(s) + 1;
    }
    LinkHeader request = {.op = OP_SET_STRING, .count = (uint32_t)n}, reply;
    int status = round_trip(core, "setString", &request, payload, size, &reply);
    free(payload);
    return status;
}

/* A state in a host whose instances run in children is the block's bytes: any instance's
 * child can set it, and it outlives the child that saved it. */
int child_state_get(FmuCore *core, CoreState **out)
{
    LinkHeader request = {.op = OP_GET_STATE}, reply;
    int status = round_trip(core, "getFMUstate", &request, NULL, 0, &reply);
    if (status >= LOG_ERROR) return status;
    CoreState *st = calloc(1, sizeof *st);
    st->bytes = malloc(reply.size ? reply.size : 1);
    memcpy(st->bytes, core->child->buf, reply.size);
    st->size = reply.size;
    *out = st;
    return status;
}

int child_state_set(FmuCore *core, CoreState *st)
{
    LinkHeader request = {.op = OP_SET_STATE}, reply;
    return round_trip(core, "setFMUstate", &request, st->bytes, st->size, &reply);
}
