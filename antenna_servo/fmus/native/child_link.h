/* The wire between an instance in a host that runs another Python version (child_core.c)
 * and the child process that runs the instance's Python side (child_serve.c, started by
 * child_main.c).
 *
 * A Unix stream socket carries frames: a LinkHeader and `size` bytes of payload.  The host
 * sends one request and reads the child's frames until the reply: OP_LOG frames on the way
 * are the block's messages, forwarded to the host's logger.  The instance's values and its
 * dirty list live in a shared memory file (memfd) that both map, laid out as
 * [count doubles: values by value reference][count + 1 uint32: the dirty list], so that the
 * host's set and get stay memory accesses, as in process.
 */
#ifndef CHILD_LINK_H
#define CHILD_LINK_H

#include <errno.h>
#include <stddef.h>
#include <stdint.h>
#include <sys/socket.h>

enum {
    OP_CREATE = 1,      /* payload: resources \0 name \0; status: visible.  reply: count, flags */
    OP_SETUP,           /* a start, b stop, c tolerance; status: 1 stop defined | 2 tolerance */
    OP_SIMPLE,          /* payload: the adapter method's name \0 */
    OP_DO_STEP,         /* a t, b h */
    OP_REFRESH,
    OP_GET_STRING,      /* count vrs (uint32) in the payload; reply: the strings, \0 after each */
    OP_SET_STRING,      /* count vrs, then the strings, \0 after each */
    OP_GET_STATE,       /* reply: the state's bytes */
    OP_SET_STATE,       /* payload: the state's bytes */
    OP_LOG = 100,       /* child -> host: status, payload category \0 message \0 */
    OP_REPLY            /* child -> host: status (an FMI status), payload per request */
};

typedef struct {
    uint32_t size;      /* payload bytes after the header */
    uint32_t op;
    int32_t status;
    uint32_t count;
    double a, b, c;
} LinkHeader;

#define LINK_MAX_PAYLOAD ((size_t)1 << 30)
#define CHILD_EXECUTABLE "python_child"      /* beside the FMU's library */
#define CHILD_ENTRY "fmu_python_child"       /* int (int socket, int memory) in the library */

static inline size_t link_memory_size(size_t count)
{
    return count * sizeof(double) + (count + 1) * sizeof(uint32_t);
}

/* 0, or -1 with errno (EPIPE/ECONNRESET: the other side is gone). */
static inline int link_write(int fd, const void *data, size_t n)
{
    const char *p = data;
    while (n) {
        ssize_t k = send(fd, p, n, MSG_NOSIGNAL);
        if (k < 0 && errno == EINTR) continue;
        if (k <= 0) return -1;
        p += k;
        n -= (size_t)k;
    }
    return 0;
}

/* 1 read, 0 the other side closed, -1 with errno (EAGAIN: the receive timeout passed). */
static inline int link_read(int fd, void *data, size_t n)
{
    char *p = data;
    while (n) {
        ssize_t k = recv(fd, p, n, MSG_WAITALL);
        if (k < 0 && errno == EINTR) continue;
        if (k == 0) return 0;
        if (k < 0) return -1;
        p += k;
        n -= (size_t)k;
    }
    return 1;
}

static inline int link_send(int fd, LinkHeader *h, const void *payload, size_t size)
{
    h->size = (uint32_t)size;
    if (link_write(fd, h, sizeof *h)) return -1;
    return size ? link_write(fd, payload, size) : 0;
}

#endif
