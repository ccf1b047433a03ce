/* A valve (the servo's interface: valve_current in, flow and spool_current out, its five
 * parameters) that misbehaves from t >= fault_time on, one fault per build (-DFAULT_<KIND>):
 *
 *   SEGV       doStep writes through a null pointer      ABORT      doStep calls abort()
 *   EXIT       doStep calls exit(0)                      HANG_STEP  doStep never returns
 *   HANG_TERM  fmi2Terminate never returns               LEAK       doStep keeps 16 MiB more each call
 *   LOG        doStep logs "%n" and ANSI escapes with no arguments, once
 *   SEGV_ABOVE doStep writes through a null pointer if flow_gain > 45 (a study's bad corner)
 *
 * Otherwise it is a linear valve: spool lag of rolloff_time_constant, flow = flow_gain*spool.
 */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#include "fmi2Functions.h"

enum { U, FLOW, SPOOL, GAIN, TAU, HYST, DEADBAND, MAX_STEP, FAULT_TIME, NR };

typedef struct {
    fmi2Real r[NR];
    const fmi2CallbackFunctions *cb;
    char name[64];
    int logged;
} Valve;

static volatile int *nowhere = NULL;
static void *volatile kept = NULL;

fmi2Component fmi2Instantiate(fmi2String name, fmi2Type type, fmi2String guid, fmi2String res,
                              const fmi2CallbackFunctions *cb, fmi2Boolean vis, fmi2Boolean log) {
    (void)type; (void)guid; (void)res; (void)vis; (void)log;
    Valve *v = calloc(1, sizeof(Valve));
    v->cb = cb;
    snprintf(v->name, sizeof v->name, "%s", name ? name : "");
    v->r[GAIN] = 38.3; v->r[TAU] = 0.005; v->r[MAX_STEP] = 0.001; v->r[FAULT_TIME] = 0.5;
    return v;
}

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real t, fmi2Real h, fmi2Boolean noSetPrior) {
    Valve *v = c;
    (void)noSetPrior;
    if (t + h > v->r[FAULT_TIME] + 1e-12) {
#if defined(FAULT_SEGV)
        *nowhere = 1;
#elif defined(FAULT_SEGV_ABOVE)
        if (v->r[GAIN] > 45.0) *nowhere = 1;
#elif defined(FAULT_ABORT)
        abort();
#elif defined(FAULT_EXIT)
        exit(0);
#elif defined(FAULT_HANG_STEP)
        for (;;) sleep(1);
#elif defined(FAULT_LEAK)
        char *p = malloc(16 << 20);
        if (!p) *nowhere = 1;               /* the address space is bounded: a crash */
        memset(p, 1, 16 << 20);
        *(void **)p = kept;                 /* chained, so that nothing frees it */
        kept = p;
#elif defined(FAULT_LOG)
        if (!v->logged++)
            v->cb->logger(v->cb->componentEnvironment, v->name, fmi2Warning, "logStatusWarning",
                          "faulty valve %n%n%d%n \x1b[2J\x1b]0;title\x07 at the fault time");
#endif
    }
    double a = v->r[TAU] > 0 ? exp(-h / v->r[TAU]) : 0.0;
    v->r[SPOOL] = a * v->r[SPOOL] + (1 - a) * v->r[U];
    v->r[FLOW] = v->r[GAIN] * v->r[SPOOL];
    return fmi2OK;
}

fmi2Status fmi2Terminate(fmi2Component c) {
    (void)c;
#if defined(FAULT_HANG_TERM)
    for (;;) sleep(1);
#endif
    return fmi2OK;
}

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Real x[]) {
    for (size_t j = 0; j < n; j++) { if (vr[j] >= NR) return fmi2Error; x[j] = ((Valve *)c)->r[vr[j]]; }
    return fmi2OK;
}
fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Real x[]) {
    for (size_t j = 0; j < n; j++) { if (vr[j] >= NR) return fmi2Error; ((Valve *)c)->r[vr[j]] = x[j]; }
    return fmi2OK;
}
void fmi2FreeInstance(fmi2Component c) { free(c); }

/* the rest of FMI 2.0: nothing to do, or not supported */
#define OK(...) { return fmi2OK; }
#define NO(...) { return fmi2Error; }
fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean a, fmi2Real b, fmi2Real d, fmi2Boolean e, fmi2Real f) OK()
fmi2Status fmi2EnterInitializationMode(fmi2Component c) OK()
fmi2Status fmi2ExitInitializationMode(fmi2Component c) OK()
fmi2Status fmi2Reset(fmi2Component c) NO()
fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Integer x[]) NO()
fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Integer x[]) NO()
fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Boolean x[]) NO()
fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Boolean x[]) NO()
fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2String x[]) NO()
fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2String x[]) NO()
fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *v) NO()
fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *v) NO()
fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer *v) NO()
fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *v) NO()
fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *v) NO()
fmi2Status fmi2CancelStep(fmi2Component c) NO()
fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean on, size_t n, const fmi2String cat[]) OK()
fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *s) NO()
fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate s) NO()
fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *s) NO()
fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate s, size_t *n) NO()
fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate s, fmi2Byte b[], size_t n) NO()
fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte b[], size_t n, fmi2FMUstate *s) NO()
fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference u[], size_t nu,
    const fmi2ValueReference z[], size_t nz, const fmi2Real du[], fmi2Real dz[]) NO()
fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t n,
    const fmi2Integer order[], const fmi2Real v[]) NO()
fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t n,
    const fmi2Integer order[], fmi2Real v[]) NO()
const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }
