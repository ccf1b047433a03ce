/* Small FMI 3.0 co-simulation FMUs in C, in the manner of the Modelica Association's
 * Reference FMUs: units on every real variable, declared output dependencies, state
 * get/set, Float64, Float32, Int32 and Boolean variables.
 *
 * Compiled once per model with -DMODEL_<NAME> (build.py writes each modelDescription.xml
 * and the stubs of the FMI 3.0 functions a model does not implement, which return fmi3Error).
 *
 *   source      y = offset + amplitude sin(omega t) at the communication point (Float64, V);
 *               y32 = (float) y (Float32, V); count = doSteps taken (Int32); positive = y > 0
 *   lag         T y' = u - y, advanced exactly for a held u: y += (u - y)(1 - exp(-h/T));
 *               no direct feedthrough (Float64 u, y in V; T in s)
 *   gain32      y32 = k u32 in single precision (Float32, V; a direct feedthrough)
 *   terminator  x' = u (u in m/s, x in m) until stop_time: the step that reaches stop_time
 *               integrates up to it and returns fmi3OK with terminateSimulation set and
 *               lastSuccessfulTime = stop_time (as fmpy's simulate_fmu expects; with
 *               discard_on_end = true it returns fmi3Discard instead, which the standard
 *               also allows)
 *   discarder   the lag, but a step longer than max_step is refused with fmi3Discard (and
 *               a logged reason), without terminateSimulation
 */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi3Functions.h"

/* value references are unique across types (FMI 3.0): Float64 from 0, Float32 from 100,
 * Int32 from 200, Boolean from 300 (build.py uses the same numbers) */
#define VR_D 0
#define VR_F 100
#define VR_I 200
#define VR_B 300
enum { D_Y, D_OFFSET, D_AMPLITUDE, D_OMEGA, D_U, D_T, D_Y0, D_X, D_STOP, D_MAX_STEP, ND };
enum { F_Y32, F_U32, F_K, NF };
enum { I_COUNT, NI };
enum { B_POSITIVE, B_DISCARD_ON_END, NB };

typedef struct {
    fmi3Float64 d[ND];
    fmi3Float32 f[NF];
    fmi3Int32 i[NI];
    fmi3Boolean b[NB];
    fmi3Float64 time;
    int initialized;
    fmi3InstanceEnvironment env;
    fmi3LogMessageCallback log;
    char name[64];
} Model;

static void logf_(Model *m, fmi3Status status, const char *text) {
    if (m->log) m->log(m->env, status, "logStatusError", text);
}

static void outputs(Model *m) {
#if defined(MODEL_SOURCE)
    m->d[D_Y] = m->d[D_OFFSET] + m->d[D_AMPLITUDE] * sin(m->d[D_OMEGA] * m->time);
    m->f[F_Y32] = (fmi3Float32)m->d[D_Y];
    m->b[B_POSITIVE] = m->d[D_Y] > 0.0;
#elif defined(MODEL_GAIN32)
    m->f[F_Y32] = m->f[F_K] * m->f[F_U32];
#else
    (void)m;
#endif
}

const char *fmi3GetVersion(void) { return fmi3Version; }

fmi3Status fmi3SetDebugLogging(fmi3Instance c, fmi3Boolean on, size_t n, const fmi3String cat[]) {
    (void)c; (void)on; (void)n; (void)cat;
    return fmi3OK;
}

fmi3Instance fmi3InstantiateCoSimulation(fmi3String name, fmi3String token, fmi3String resources,
                                         fmi3Boolean visible, fmi3Boolean logging,
                                         fmi3Boolean eventModeUsed, fmi3Boolean earlyReturnAllowed,
                                         const fmi3ValueReference required[], size_t nRequired,
                                         fmi3InstanceEnvironment env, fmi3LogMessageCallback log,
                                         fmi3IntermediateUpdateCallback update) {
    (void)resources; (void)visible; (void)logging; (void)earlyReturnAllowed; (void)required;
    (void)nRequired; (void)update;
    if (eventModeUsed) return NULL;        /* no event mode */
    if (!token || strcmp(token, "{" MODEL_TOKEN "}") != 0) {
        if (log) log(env, fmi3Error, "logStatusError", "wrong instantiationToken");
        return NULL;
    }
    Model *m = calloc(1, sizeof(Model));
    if (!m) return NULL;
    m->env = env;
    m->log = log;
    snprintf(m->name, sizeof m->name, "%s", name ? name : "");
    /* the modelDescription's start values */
    m->d[D_OFFSET] = 0.0; m->d[D_AMPLITUDE] = 1.0; m->d[D_OMEGA] = 1.0;
    m->d[D_T] = 1.0; m->d[D_Y0] = 0.0; m->d[D_STOP] = 1.0; m->d[D_MAX_STEP] = 0.1;
    m->f[F_K] = 1.0f;
    return m;
}

void fmi3FreeInstance(fmi3Instance c) { free(c); }

fmi3Status fmi3EnterInitializationMode(fmi3Instance c, fmi3Boolean tolDefined, fmi3Float64 tol,
                                       fmi3Float64 start, fmi3Boolean stopDefined,
                                       fmi3Float64 stop) {
    (void)tolDefined; (void)tol; (void)stopDefined; (void)stop;
    ((Model *)c)->time = start;
    return fmi3OK;
}

fmi3Status fmi3ExitInitializationMode(fmi3Instance c) {
    Model *m = c;
    m->d[D_Y] = m->d[D_Y0];
    m->d[D_X] = 0.0;
    m->initialized = 1;
    outputs(m);
    return fmi3OK;
}

fmi3Status fmi3EnterStepMode(fmi3Instance c) { (void)c; return fmi3OK; }
fmi3Status fmi3Terminate(fmi3Instance c) { (void)c; return fmi3OK; }
fmi3Status fmi3Reset(fmi3Instance c) { (void)c; return fmi3Error; }

#define ACCESS(KIND, TYPE, ARR, N, BASE)                                                    \
    fmi3Status fmi3Get##KIND(fmi3Instance c, const fmi3ValueReference vr[], size_t n,        \
                             TYPE v[], size_t nv) {                                          \
        Model *m = c;                                                                        \
        if (nv != n) return fmi3Error;                                                       \
        for (size_t j = 0; j < n; j++) {                                                     \
            if (vr[j] < BASE || vr[j] >= BASE + N) return fmi3Error;                         \
            v[j] = m->ARR[vr[j] - BASE];                                                     \
        }                                                                                    \
        return fmi3OK;                                                                       \
    }                                                                                        \
    fmi3Status fmi3Set##KIND(fmi3Instance c, const fmi3ValueReference vr[], size_t n,        \
                             const TYPE v[], size_t nv) {                                    \
        Model *m = c;                                                                        \
        if (nv != n) return fmi3Error;                                                       \
        for (size_t j = 0; j < n; j++) {                                                     \
            if (vr[j] < BASE || vr[j] >= BASE + N) return fmi3Error;                         \
            m->ARR[vr[j] - BASE] = v[j];                                                     \
        }                                                                                    \
        if (m->initialized) outputs(m);                                                      \
        return fmi3OK;                                                                       \
    }
ACCESS(Float64, fmi3Float64, d, ND, VR_D)
ACCESS(Float32, fmi3Float32, f, NF, VR_F)
ACCESS(Int32, fmi3Int32, i, NI, VR_I)
ACCESS(Boolean, fmi3Boolean, b, NB, VR_B)

fmi3Status fmi3GetFMUState(fmi3Instance c, fmi3FMUState *state) {
    Model *copy = *state ? *state : malloc(sizeof(Model));
    if (!copy) return fmi3Error;
    memcpy(copy, c, sizeof(Model));
    *state = copy;
    return fmi3OK;
}

fmi3Status fmi3SetFMUState(fmi3Instance c, fmi3FMUState state) {
    if (!state) return fmi3Error;
    memcpy(c, state, sizeof(Model));
    return fmi3OK;
}

fmi3Status fmi3FreeFMUState(fmi3Instance c, fmi3FMUState *state) {
    (void)c;
    free(*state);
    *state = NULL;
    return fmi3OK;
}

fmi3Status fmi3DoStep(fmi3Instance c, fmi3Float64 t, fmi3Float64 h, fmi3Boolean noPrior,
                      fmi3Boolean *event, fmi3Boolean *terminate, fmi3Boolean *early,
                      fmi3Float64 *last) {
    Model *m = c;
    (void)noPrior;
    *event = fmi3False;
    *terminate = fmi3False;
    *early = fmi3False;
    *last = m->time;
    if (fabs(t - m->time) > 1e-9 * (1.0 + fabs(t))) {
        logf_(m, fmi3Error, "doStep does not start at the FMU's time");
        return fmi3Error;
    }
    fmi3Status status = fmi3OK;
#if defined(MODEL_LAG) || defined(MODEL_DISCARDER)
#if defined(MODEL_DISCARDER)
    if (h > m->d[D_MAX_STEP] * (1.0 + 1e-12)) {
        char text[128];
        snprintf(text, sizeof text, "step %g s is longer than max_step %g s", h, m->d[D_MAX_STEP]);
        logf_(m, fmi3Discard, text);
        return fmi3Discard;
    }
#endif
    m->d[D_Y] += (m->d[D_U] - m->d[D_Y]) * -expm1(-h / m->d[D_T]);
#elif defined(MODEL_TERMINATOR)
    double reach = t + h;
    if (reach >= m->d[D_STOP]) {
        reach = m->d[D_STOP];
        *terminate = fmi3True;
        if (m->b[B_DISCARD_ON_END]) status = fmi3Discard;
    }
    m->d[D_X] += m->d[D_U] * (reach - t);
    m->time = reach;
    m->i[I_COUNT] += 1;
    *last = reach;
    return status;
#endif
    m->time = t + h;
    m->i[I_COUNT] += 1;
    outputs(m);
    *last = m->time;
    return status;
}
