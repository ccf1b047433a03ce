/* The child process's side of child_core.c: one instance, run in process here by the same
 * core operations (fmu_core.c) that a host without Python would use, answering one request at
 * a time (child_link.h).  Before each operation the shared values and dirty list are copied
 * into the adapter's buffer, and after it the values back (doubles copied as bytes: the
 * results are those of an in-process run).  The block's messages go to the host as OP_LOG
 * frames.  End-of-file on the socket (the host freed the instance, or is gone) ends the
 * process at once: the interpreter is not finalized.
 */
#define _GNU_SOURCE
#include "fmu_python.h"
#include "child_link.h"

#include <signal.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/mman.h>
#include <unistd.h>

static int link_fd = -1;
static unsigned char *request;          /* the current request's payload */
static size_t request_cap;
static unsigned char *answer;           /* the reply's payload being built */
static size_t answer_size, answer_cap;

static void answer_add(const void *data, size_t n)
{
    if (answer_size + n > answer_cap) {
        size_t cap = (answer_size + n) * 2;
        unsigned char *grown = realloc(answer, cap);
        if (!grown) _exit(3);
        answer = grown;
        answer_cap = cap;
    }
    memcpy(answer + answer_size, data, n);
    answer_size += n;
}

static void send_or_exit(LinkHeader *h, const void *payload, size_t size)
{
    if (link_send(link_fd, h, payload, size)) _exit(0);      /* the host is gone */
}

static void to_host(void *host, int status, const char *category, const char *message)
{
    (void)host;
    size_t nc = strlen(category), nm = strlen(message);
    unsigned char *payload = malloc(nc + nm + 2);
    if (!payload) return;
    memcpy(payload, category, nc + 1);
    memcpy(payload + nc + 1, message, nm + 1);
    LinkHeader h = {.op = OP_LOG, .status = status};
    send_or_exit(&h, payload, nc + nm + 2);
    free(payload);
}

static void reply(int status, uint32_t count)
{
    LinkHeader h = {.op = OP_REPLY, .status = status, .count = count};
    send_or_exit(&h, answer, answer_size);
    answer_size = 0;
}

/* The next request (its payload in `request`, \0-terminated); exits on end-of-file. */
static void next_request(LinkHeader *h)
{
    if (link_read(link_fd, h, sizeof *h) != 1 || h->size > LINK_MAX_PAYLOAD) _exit(0);
    if (h->size + 1 > request_cap) {
        request_cap = h->size + 1;
        request = realloc(request, request_cap);
        if (!request) _exit(3);
    }
    if (h->size && link_read(link_fd, request, h->size) != 1) _exit(0);
    request[h->size] = 0;
}

static int is_simple(const char *method)
{
    return !strcmp(method, "enter_initialization_mode") ||
           !strcmp(method, "exit_initialization_mode") || !strcmp(method, "terminate");
}

static int serve_one(FmuCore *core, LinkHeader *h)
{
    int status;
    switch (h->op) {
    case OP_DO_STEP:
        return core_do_step(core, h->a, h->b);
    case OP_REFRESH:
        core->stale = 1;
        return core_refresh(core);
    case OP_SETUP:
        return core_setup_experiment(core, h->a, h->status & 1, h->b, h->status & 2, h->c);
    case OP_SIMPLE:
        if (!is_simple((const char *)request)) break;
        return core_simple(core, (const char *)request);
    case OP_GET_STRING: {
        if (h->size != h->count * sizeof(uint32_t)) break;
        const char **out = calloc(h->count ? h->count : 1, sizeof *out);
        status = core_get_string(core, (const uint32_t *)request, h->count, out);
        for (uint32_t i = 0; status < LOG_ERROR && i < h->count; i++)
            answer_add(out[i], strlen(out[i]) + 1);
        free(out);
        return status;
    }
    case OP_SET_STRING: {
        if (h->size < h->count * sizeof(uint32_t)) break;
        const char **values = calloc(h->count ? h->count : 1, sizeof *values);
        const char *p = (const char *)request + h->count * sizeof(uint32_t);
        const char *end = (const char *)request + h->size;
        for (uint32_t i = 0; i < h->count; i++) {
            values[i] = p < end ? p : "";
            p += p < end ? strlen(p) + 1 : 0;
        }
        status = core_set_string(core, (const uint32_t *)request, h->count, values);
        free(values);
        return status;
    }
    case OP_GET_STATE: {
        CoreState *st = NULL;
        status = core_state_get(core, &st);
        if (status < LOG_ERROR) {
            int s = core_state_bytes(core, st);
            if (s >= LOG_ERROR) status = s;
            else answer_add(st->bytes, st->size);
        }
        core_state_free(st);
        return status;
    }
    case OP_SET_STATE: {
        CoreState *st = NULL;
        status = core_state_from_bytes(core, request, h->size, &st);
        if (status < LOG_ERROR) {
            int s = core_state_set(core, st);
            if (s > status) status = s;
        }
        core_state_free(st);
        return status;
    }
    }
    core_log(core, LOG_ERROR, "logStatusError", "%s: the Python child process got a malformed "
             "request (operation %u)", core->name, (unsigned)h->op);
    return LOG_ERROR;
}

__attribute__((visibility("default"))) int fmu_python_child(int fd, int memfd)
{
    signal(SIGPIPE, SIG_IGN);                   /* a write to a gone host fails instead */
    link_fd = fd;
    runtime_serving();
    LinkHeader h;
    next_request(&h);
    if (h.op != OP_CREATE) return 2;
    const char *resources = (const char *)request;
    const char *name = resources + strnlen(resources, h.size) + 1;
    if (name >= (const char *)request + h.size) name = "";
    FmuCore core = {0};
    core.name = strdup(name);
    core.guid = strdup("");
    core.resources = strdup(resources);
    core.log = to_host;
    char why[1200];
    if (runtime_start(why, sizeof why)) {
        core_log(&core, LOG_ERROR, "logStatusError", "%s: %s", core.name, why);
        reply(LOG_ERROR, 0);
        return 1;
    }
    int status = core_create(&core, h.status);
    if (status >= LOG_ERROR) {
        reply(status, 0);
        return 1;
    }
    size_t count = core.count, size = link_memory_size(count);
    unsigned char *memory = MAP_FAILED;
    if (ftruncate(memfd, (off_t)size) == 0)
        memory = mmap(NULL, size, PROT_READ | PROT_WRITE, MAP_SHARED, memfd, 0);
    if (memory == MAP_FAILED) {
        core_log(&core, LOG_ERROR, "logStatusError", "%s: the Python child process cannot share "
                 "its values", core.name);
        reply(LOG_ERROR, 0);
        return 1;
    }
    close(memfd);
    double *values = (double *)memory;
    uint32_t *dirty = (uint32_t *)(memory + count * sizeof(double));
    memcpy(values, core.values, count * sizeof(double));
    answer_add(core.flags, count);
    reply(status, (uint32_t)count);
    for (;;) {
        next_request(&h);
        memcpy(core.values, values, count * sizeof(double));
        uint32_t n = dirty[0] <= count ? dirty[0] : 0;
        memcpy(core.dirty, dirty, (n + 1) * sizeof(uint32_t));
        core.dirty[0] = n;
        status = serve_one(&core, &h);
        memcpy(values, core.values, count * sizeof(double));
        dirty[0] = core.dirty[0];
        reply(status, 0);
    }
}
