/* Start-up time of FMU instances in a host without Python (bench/portable_cost.py):
 *     startup_host DIR MODEL_ID GUID COUNT
 * loads DIR/binaries/linux64/MODEL_ID.so and instantiates COUNT instances one after another,
 * keeping them; prints "SECONDS t1 t2 ..." (each fmi2Instantiate's wall time). */
#include <dlfcn.h>
#include <stdio.h>
#include <stdlib.h>
#include <time.h>

#include "fmi2Functions.h"

static void logger(fmi2ComponentEnvironment env, fmi2String name, fmi2Status status,
                   fmi2String category, fmi2String message, ...)
{
    (void)env; (void)category;
    fprintf(stderr, "LOG %s %d %s\n", name, (int)status, message);
}

static double now(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return ts.tv_sec + ts.tv_nsec * 1e-9;
}

int main(int argc, char **argv)
{
    if (argc != 5) {
        fprintf(stderr, "usage: %s DIR MODEL_ID GUID COUNT\n", argv[0]);
        return 2;
    }
    char path[4096], uri[4200];
    snprintf(path, sizeof path, "%s/binaries/linux64/%s.so", argv[1], argv[2]);
    snprintf(uri, sizeof uri, "file://%s/resources", argv[1]);
    void *lib = dlopen(path, RTLD_NOW | RTLD_LOCAL);
    if (!lib) { fprintf(stderr, "%s\n", dlerror()); return 1; }
    fmi2InstantiateTYPE *instantiate = (fmi2InstantiateTYPE *)dlsym(lib, "fmi2Instantiate");
    fmi2CallbackFunctions cb = {logger, calloc, free, NULL, NULL};
    int count = atoi(argv[4]);
    printf("SECONDS");
    for (int i = 0; i < count; i++) {
        char name[32];
        snprintf(name, sizeof name, "i%d", i);
        double t0 = now();
        fmi2Component c = instantiate(name, fmi2CoSimulation, argv[3], uri, &cb, fmi2False, fmi2False);
        double t1 = now();
        if (!c) { fprintf(stderr, "fmi2Instantiate returned NULL\n"); return 1; }
        printf(" %.6f", t1 - t0);
    }
    printf("\n");
    return 0;
}
