/* A minimal FMI 2.0 co-simulation host with no Python of its own (tests/test_native_host.py).
 *
 * usage: fmu_host STEPS H {DIR MODEL_ID GUID IN_VRS OUT_VRS}...
 *        fmu_host --bad DIR MODEL_ID GUID BAD_VR BAD_VALUE
 *        fmu_host --race {DIR MODEL_ID GUID}...
 *   DIR       an extracted FMU; MODEL_ID its modelIdentifier; GUID its guid
 *   IN_VRS    comma-separated Real input value references, driven with u_k(t) = sin((k+1) 7 t)
 *             times the amplitude after a colon (vr:amplitude)
 *   OUT_VRS   comma-separated Real output value references, printed after every step as
 *             "OUT MODEL_ID t y..."
 *   --bad     only check that BAD_VALUE of parameter BAD_VR is refused with fmi2Error at
 *             fmi2ExitInitializationMode and the instance can then be freed.
 *   --race    one thread per FMU given (the same FMU may be given twice), all released at once
 *             to call fmi2Instantiate at the same time in this process without Python: the
 *             interpreter must be started once, and every instance must initialize and step.
 * Several FMUs run one after the other in the one process (all their libraries loaded).
 *
 * Sequence: instantiate A, initialize, STEPS steps printing "OUT t y..." lines; save its state
 * S, serialize S; STEPS more steps (the reference); instantiate B, set the deserialized S into
 * B before initializing it, STEPS steps from another thread: must be bit-identical to the
 * reference; set S back into A: bit-identical again; calls out of order must give fmi2Error;
 * corrupted serialized bytes must give fmi2Error.  A third instance is left allocated at exit
 * and the library is closed with it alive.  Exit status 0 when everything held, else 1.
 */
#include <dlfcn.h>
#include <math.h>
#include <pthread.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"

#define MAXV 64
static struct {
    fmi2InstantiateTYPE *Instantiate;
    fmi2FreeInstanceTYPE *FreeInstance;
    fmi2SetupExperimentTYPE *SetupExperiment;
    fmi2EnterInitializationModeTYPE *EnterInitializationMode;
    fmi2ExitInitializationModeTYPE *ExitInitializationMode;
    fmi2TerminateTYPE *Terminate;
    fmi2DoStepTYPE *DoStep;
    fmi2GetRealTYPE *GetReal;
    fmi2SetRealTYPE *SetReal;
    fmi2GetFMUstateTYPE *GetFMUstate;
    fmi2SetFMUstateTYPE *SetFMUstate;
    fmi2FreeFMUstateTYPE *FreeFMUstate;
    fmi2SerializedFMUstateSizeTYPE *SerializedFMUstateSize;
    fmi2SerializeFMUstateTYPE *SerializeFMUstate;
    fmi2DeSerializeFMUstateTYPE *DeSerializeFMUstate;
} F;

static const char *model;
static fmi2ValueReference in_vr[MAXV], out_vr[MAXV];
static double in_amp[MAXV];
static int n_in, n_out, steps;
static double h;
static int failures;
static int errors_logged;

static void logger(fmi2ComponentEnvironment env, fmi2String name, fmi2Status status,
                   fmi2String category, fmi2String message, ...)
{
    char text[4096];
    va_list ap;
    va_start(ap, message);
    vsnprintf(text, sizeof text, message, ap);
    va_end(ap);
    if (status >= fmi2Error) errors_logged++;
    fprintf(stderr, "LOG %s [%d %s] %s\n", name, (int)status, category, text);
}

static const fmi2CallbackFunctions callbacks = {logger, calloc, free, NULL, NULL};

#define EXPECT(cond, ...) do { if (!(cond)) { fprintf(stderr, "FAIL: " __VA_ARGS__); \
    fprintf(stderr, "\n"); failures++; } } while (0)

static void *sym(void *lib, const char *name)
{
    void *p = dlsym(lib, name);
    if (!p) { fprintf(stderr, "FAIL: %s missing\n", name); exit(1); }
    return p;
}

static int parse_list(const char *s, fmi2ValueReference *vr, double *amp)
{
    int n = 0;
    char *copy = strdup(s), *save = NULL;
    for (char *tok = strtok_r(copy, ",", &save); tok && n < MAXV; tok = strtok_r(NULL, ",", &save)) {
        vr[n] = (fmi2ValueReference)strtoul(tok, NULL, 10);
        char *colon = strchr(tok, ':');
        if (amp) amp[n] = colon ? strtod(colon + 1, NULL) : 1.0;
        n++;
    }
    free(copy);
    return n;
}

static fmi2Component instantiate(const char *name, const char *guid, const char *uri)
{
    fmi2Component c = F.Instantiate(name, fmi2CoSimulation, guid, uri, &callbacks, fmi2False, fmi2True);
    if (!c) { fprintf(stderr, "FAIL: fmi2Instantiate(%s) returned NULL\n", name); exit(1); }
    return c;
}

static void initialize(fmi2Component c)
{
    EXPECT(F.SetupExperiment(c, fmi2False, 0.0, 0.0, fmi2False, 0.0) == fmi2OK, "setupExperiment");
    EXPECT(F.EnterInitializationMode(c) == fmi2OK, "enterInitializationMode");
    double u[MAXV];     /* initial inputs, half the amplitude */
    for (int i = 0; i < n_in; i++) u[i] = 0.5 * in_amp[i];
    EXPECT(F.SetReal(c, in_vr, n_in, u) == fmi2OK, "setReal in initialization mode");
    EXPECT(F.ExitInitializationMode(c) <= fmi2Warning, "exitInitializationMode");
}

/* `steps` steps from step index k0, outputs into rows (steps x n_out); print if asked. */
static void run(fmi2Component c, int k0, double *rows, int print)
{
    for (int k = k0; k < k0 + steps; k++) {
        double t = k * h, u[MAXV];
        for (int i = 0; i < n_in; i++) u[i] = in_amp[i] * sin((i + 1) * 7.0 * t);
        EXPECT(F.SetReal(c, in_vr, n_in, u) == fmi2OK, "setReal at step %d", k);
        fmi2Status s = F.DoStep(c, t, h, fmi2True);
        EXPECT(s <= fmi2Warning, "doStep at step %d returned %d", k, (int)s);
        double *y = rows + (size_t)(k - k0) * n_out;
        EXPECT(F.GetReal(c, out_vr, n_out, y) == fmi2OK, "getReal at step %d", k);
        if (print) {
            printf("OUT %s %.17g", model, t + h);
            for (int i = 0; i < n_out; i++) printf(" %.17g", y[i]);
            printf("\n");
        }
    }
}

struct replay { fmi2Component c; double *rows; };
static void *replay_thread(void *arg)
{
    struct replay *r = arg;
    run(r->c, steps, r->rows, 0);
    return NULL;
}

static void *open_fmu(const char *dir, const char *id, char *uri, size_t urisize)
{
    char path[4096];
    snprintf(path, sizeof path, "%s/binaries/linux64/%s.so", dir, id);
    snprintf(uri, urisize, "file://%s/resources", dir);
    void *lib = dlopen(path, RTLD_NOW | RTLD_LOCAL);
    if (!lib) { fprintf(stderr, "FAIL: %s\n", dlerror()); exit(1); }
#define S(n) F.n = sym(lib, "fmi2" #n)
    S(Instantiate); S(FreeInstance); S(SetupExperiment); S(EnterInitializationMode);
    S(ExitInitializationMode); S(Terminate); S(DoStep); S(GetReal); S(SetReal); S(GetFMUstate);
    S(SetFMUstate); S(FreeFMUstate); S(SerializedFMUstateSize); S(SerializeFMUstate);
    S(DeSerializeFMUstate);
    return lib;
}

static int bad_parameter(const char *dir, const char *id, const char *guid, const char *vr_text,
                         const char *value_text)
{
    char uri[4200];
    void *lib = open_fmu(dir, id, uri, sizeof uri);
    fmi2SetIntegerTYPE *SetInteger = sym(lib, "fmi2SetInteger");
    fmi2Component c = instantiate("bad", guid, uri);
    fmi2ValueReference vr = (fmi2ValueReference)strtoul(vr_text, NULL, 10);
    double v = strtod(value_text, NULL);
    EXPECT(F.SetupExperiment(c, fmi2False, 0.0, 0.0, fmi2False, 0.0) == fmi2OK, "setup");
    EXPECT(F.EnterInitializationMode(c) == fmi2OK, "enter");
    fmi2Integer iv = (fmi2Integer)v;
    if (F.SetReal(c, &vr, 1, &v) != fmi2OK)      /* not a Real: an Integer parameter */
        EXPECT(SetInteger(c, &vr, 1, &iv) == fmi2OK, "setting the bad value");
    int before = errors_logged;
    EXPECT(F.ExitInitializationMode(c) == fmi2Error, "bad value not refused with fmi2Error");
    EXPECT(errors_logged > before, "refusal without a logged reason");
    F.FreeInstance(c);
    dlclose(lib);
    printf("BAD-PARAMETER-REFUSED %d\n", failures == 0);
    return failures ? 1 : 0;
}

/* --race: threads instantiating at the same moment (the first call starts the interpreter) */
struct racer {
    const char *dir, *id, *guid;
    fmi2InstantiateTYPE *instantiate;
    fmi2SetupExperimentTYPE *setup;
    fmi2EnterInitializationModeTYPE *enter;
    fmi2ExitInitializationModeTYPE *exit_init;
    fmi2DoStepTYPE *step;
    fmi2FreeInstanceTYPE *free_instance;
    char uri[4200];
    int ok;
};
static pthread_barrier_t race_start;

static void *race_thread(void *arg)
{
    struct racer *r = arg;
    pthread_barrier_wait(&race_start);
    fmi2Component c = r->instantiate(r->id, fmi2CoSimulation, r->guid, r->uri, &callbacks,
                                     fmi2False, fmi2True);
    if (!c) return NULL;
    r->ok = r->setup(c, fmi2False, 0.0, 0.0, fmi2False, 0.0) == fmi2OK &&
            r->enter(c) == fmi2OK && r->exit_init(c) <= fmi2Warning &&
            r->step(c, 0.0, 1e-3, fmi2True) == fmi2OK;
    r->free_instance(c);
    return NULL;
}

static int race(int n, char **args)
{
    struct racer r[8];
    pthread_t th[8];
    if (n > 8) n = 8;
    for (int i = 0; i < n; i++) {
        memset(&r[i], 0, sizeof r[i]);
        r[i].dir = args[3 * i];
        r[i].id = args[3 * i + 1];
        r[i].guid = args[3 * i + 2];
        char path[4096];
        snprintf(path, sizeof path, "%s/binaries/linux64/%s.so", r[i].dir, r[i].id);
        snprintf(r[i].uri, sizeof r[i].uri, "file://%s/resources", r[i].dir);
        void *lib = dlopen(path, RTLD_NOW | RTLD_LOCAL);
        if (!lib) { fprintf(stderr, "FAIL: %s\n", dlerror()); return 1; }
        r[i].instantiate = sym(lib, "fmi2Instantiate");
        r[i].setup = sym(lib, "fmi2SetupExperiment");
        r[i].enter = sym(lib, "fmi2EnterInitializationMode");
        r[i].exit_init = sym(lib, "fmi2ExitInitializationMode");
        r[i].step = sym(lib, "fmi2DoStep");
        r[i].free_instance = sym(lib, "fmi2FreeInstance");
    }
    pthread_barrier_init(&race_start, NULL, (unsigned)n);
    for (int i = 0; i < n; i++) pthread_create(&th[i], NULL, race_thread, &r[i]);
    int all = 1;
    for (int i = 0; i < n; i++) {
        pthread_join(th[i], NULL);
        EXPECT(r[i].ok, "thread %d (%s): instantiate, initialize and step failed", i, r[i].id);
        all = all && r[i].ok;
    }
    printf("RACE %d %d\n", n, all);
    return all ? 0 : 1;
}

static void check_fmu(const char *dir, const char *id, const char *guid)
{
    char uri[4200];
    void *lib = open_fmu(dir, id, uri, sizeof uri);
    int before = failures;
    double *first = calloc((size_t)steps * n_out, sizeof *first);
    double *ref = calloc((size_t)steps * n_out, sizeof *ref);
    double *again = calloc((size_t)steps * n_out, sizeof *again);
    double *other = calloc((size_t)steps * n_out, sizeof *other);

    fmi2Component a = instantiate("a", guid, uri);
    /* calls out of the state machine: refused with fmi2Error, the instance stays usable */
    EXPECT(F.DoStep(a, 0.0, h, fmi2True) == fmi2Error, "doStep before initialization accepted");
    EXPECT(F.ExitInitializationMode(a) == fmi2Error, "exitInitializationMode before enter accepted");
    double y0;
    EXPECT(F.GetReal(a, out_vr, 1, &y0) == fmi2Error, "getReal while instantiated accepted");
    initialize(a);
    EXPECT(F.EnterInitializationMode(a) == fmi2Error, "second enterInitializationMode accepted");
    run(a, 0, first, 1);

    fmi2FMUstate s = NULL;
    EXPECT(F.GetFMUstate(a, &s) == fmi2OK, "getFMUstate");
    size_t size = 0;
    EXPECT(F.SerializedFMUstateSize(a, s, &size) == fmi2OK && size > 0, "serializedFMUstateSize");
    fmi2Byte *bytes = malloc(size);
    EXPECT(F.SerializeFMUstate(a, s, bytes, size) == fmi2OK, "serializeFMUstate");
    run(a, steps, ref, 0);

    /* corrupted and truncated bytes: fmi2Error, never a crash */
    fmi2FMUstate bad = NULL;
    for (size_t i = 0; i < size; i += size / 7 + 1) {
        fmi2Byte *copy = malloc(size);
        memcpy(copy, bytes, size);
        copy[i] ^= 0x5a;
        EXPECT(F.DeSerializeFMUstate(a, copy, size, &bad) == fmi2Error, "corrupted byte %zu accepted", i);
        free(copy);
    }
    EXPECT(F.DeSerializeFMUstate(a, bytes, size / 2, &bad) == fmi2Error, "truncated state accepted");
    EXPECT(F.DeSerializeFMUstate(a, (const fmi2Byte *)"not a state", 11, &bad) == fmi2Error,
           "foreign bytes accepted");

    /* a fresh, uninitialized instance continues from the deserialized state, in a thread */
    fmi2Component b = instantiate("b", guid, uri);
    fmi2FMUstate s2 = NULL;
    EXPECT(F.DeSerializeFMUstate(b, bytes, size, &s2) == fmi2OK, "deSerializeFMUstate");
    EXPECT(F.SetFMUstate(b, s2) == fmi2OK, "setFMUstate into an uninitialized instance");
    struct replay r = {b, other};
    pthread_t th;
    pthread_create(&th, NULL, replay_thread, &r);
    pthread_join(th, NULL);
    EXPECT(!memcmp(ref, other, (size_t)steps * n_out * sizeof(double)),
           "restored instance is not bit-identical to the reference");

    /* the original instance, restored */
    EXPECT(F.SetFMUstate(a, s) == fmi2OK, "setFMUstate");
    run(a, steps, again, 0);
    EXPECT(!memcmp(ref, again, (size_t)steps * n_out * sizeof(double)),
           "restored original is not bit-identical to the reference");

    EXPECT(F.FreeFMUstate(a, &s) == fmi2OK && s == NULL, "freeFMUstate");
    EXPECT(F.FreeFMUstate(b, &s2) == fmi2OK, "freeFMUstate");
    EXPECT(F.Terminate(a) == fmi2OK, "terminate");
    EXPECT(F.DoStep(a, 0.0, h, fmi2True) == fmi2Error, "doStep after terminate accepted");
    F.FreeInstance(a);
    F.FreeInstance(b);

    /* left allocated at exit, and the library closed under it */
    fmi2Component c = instantiate("left", guid, uri);
    initialize(c);
    dlclose(lib);
    free(bytes); free(first); free(ref); free(again); free(other);
    printf("REPLAY-BIT-IDENTICAL %s %d\n", id, failures == before);
}

int main(int argc, char **argv)
{
    if (argc == 7 && !strcmp(argv[1], "--bad"))
        return bad_parameter(argv[2], argv[3], argv[4], argv[5], argv[6]);
    if (argc >= 5 && !strcmp(argv[1], "--race") && (argc - 2) % 3 == 0)
        return race((argc - 2) / 3, argv + 2);
    if (argc < 8 || (argc - 3) % 5) {
        fprintf(stderr, "usage: %s STEPS H {DIR MODEL_ID GUID IN_VRS OUT_VRS}...\n"
                "       %s --bad DIR MODEL_ID GUID BAD_VR BAD_VALUE\n"
                "       %s --race {DIR MODEL_ID GUID}...\n", argv[0], argv[0], argv[0]);
        return 2;
    }
    steps = atoi(argv[1]);
    h = strtod(argv[2], NULL);
    for (int g = 3; g < argc; g += 5) {
        model = argv[g + 1];
        n_in = parse_list(argv[g + 3], in_vr, in_amp);
        n_out = parse_list(argv[g + 4], out_vr, NULL);
        check_fmu(argv[g], argv[g + 1], argv[g + 2]);
    }
    printf("ALL %d\n", failures == 0);
    return failures ? 1 : 0;
}
