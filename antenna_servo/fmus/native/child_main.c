/* The executable of the child process that runs one instance's Python side for a host that
 * runs another Python version (child_core.c starts it through the dynamic loader):
 *     python_child LIBRARY SOCKET_FD MEMORY_FD
 * It loads the FMU's own library and hands it the connection (child_serve.c).  If the library
 * cannot be loaded, the reason goes to the host's logger as one line. */
#include <dlfcn.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "child_link.h"

static int refuse(int fd, const char *why)
{
    char text[2048];
    int n = snprintf(text, sizeof text, "logStatusError%c%s: %s", 0, CHILD_EXECUTABLE, why);
    LinkHeader log = {.op = OP_LOG, .status = 3}, reply = {.op = OP_REPLY, .status = 3};
    if (n > 0 && (size_t)n < sizeof text) link_send(fd, &log, text, (size_t)n + 1);
    link_send(fd, &reply, NULL, 0);
    return 127;
}

int main(int argc, char **argv)
{
    if (argc != 4) {
        fprintf(stderr, "usage: %s LIBRARY SOCKET_FD MEMORY_FD\n", argv[0]);
        return 2;
    }
    int fd = atoi(argv[2]);
    void *lib = dlopen(argv[1], RTLD_NOW | RTLD_LOCAL);
    if (!lib) return refuse(fd, dlerror());
    int (*serve)(int, int) = (int (*)(int, int))dlsym(lib, CHILD_ENTRY);
    if (!serve) return refuse(fd, "the library has no " CHILD_ENTRY);
    return serve(fd, atoi(argv[3]));
}
