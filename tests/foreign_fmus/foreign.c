/* Small FMI 2.0 co-simulation FMUs in C that behave like typical third-party exports: they
 * declare no units and no output dependencies, have Integer and Boolean variables, and one
 * can end the simulation itself (fmi2Discard, then fmi2Terminated = true).
 *
 * Compiled once per model with -DMODEL_INTEGRATOR, -DMODEL_GAIN or -DMODEL_TERMINATOR
 * (see build.py, which also writes each modelDescription.xml).
 *
 *   integrator  x' = k*u exactly for a held u (x += k*u*h), x(0) = x0; outputs x (Real),
 *               steps (Integer, doSteps taken), positive (Boolean, x > 0)
 *   gain        y = a*u + b, or -(a*u + b) when the Integer input mode is 1; output y is 0
 *               while the Boolean input enable is false; a direct feedthrough
 *   terminator  an integrator that, from time stop_time on, ends the simulation
 *   mass        a mass driven by a force: v' = F/m exactly for a held F (v += F h / m),
 *               v(0) = v0; output v (a flow)
 *   spring      a spring to ground driven by a velocity: s' = v (s += v h), F = -k s;
 *               output F (an effort).  Mass and spring make an effort/flow bond: an
 *               oscillator of w = sqrt(k/m) with v = v0 cos(w t), F = -k v0 sin(w t) / w.
 *
 * Every model can save and restore its state (a copy of the instance), as the Reference
 * FMUs can.
 */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"

enum { R_U, R_X, R_K, R_X0, R_A, R_B, R_Y, R_STOP, R_FORCE_IN, R_V, R_MASS, R_V0,
       R_V_IN, R_FORCE, R_STIFFNESS, R_S, NR };
enum { I_STEPS, I_MODE, NI };
enum { B_POSITIVE, B_ENABLE, NB };

typedef struct {
    fmi2Real r[NR];
    fmi2Integer i[NI];
    fmi2Boolean b[NB];
    fmi2Real time;
    int initialized, terminated;
    const fmi2CallbackFunctions *cb;
    char name[64];
} Model;

static void outputs(Model *m) {
#if defined(MODEL_SPRING)
    m->r[R_FORCE] = -m->r[R_STIFFNESS] * m->r[R_S];
#elif defined(MODEL_GAIN)
    double y = m->r[R_A] * m->r[R_U] + m->r[R_B];
    if (m->i[I_MODE] == 1) y = -y;
    m->r[R_Y] = m->b[B_ENABLE] ? y : 0.0;
#else
    m->b[B_POSITIVE] = m->r[R_X] > 0.0;
#endif
}

fmi2Component fmi2Instantiate(fmi2String name, fmi2Type type, fmi2String guid,
                              fmi2String resources, const fmi2CallbackFunctions *cb,
                              fmi2Boolean visible, fmi2Boolean logging) {
    (void)guid; (void)resources; (void)visible; (void)logging;
    if (type != fmi2CoSimulation) return NULL;
    Model *m = calloc(1, sizeof(Model));
    if (!m) return NULL;
    m->cb = cb;
    snprintf(m->name, sizeof m->name, "%s", name ? name : "");
    m->r[R_K] = 1.0; m->r[R_X0] = 0.0; m->r[R_A] = 1.0; m->r[R_B] = 0.0; m->r[R_STOP] = 9.0;   /* the modelDescription's start values */
    m->r[R_MASS] = 1.0; m->r[R_V0] = 1.0; m->r[R_STIFFNESS] = 1.0;
    m->b[B_ENABLE] = fmi2True;
    return m;
}

void fmi2FreeInstance(fmi2Component c) { free(c); }

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean tolDefined, fmi2Real tol,
                               fmi2Real start, fmi2Boolean stopDefined, fmi2Real stop) {
    (void)tolDefined; (void)tol; (void)stopDefined; (void)stop;
    ((Model *)c)->time = start;
    return fmi2OK;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c) { (void)c; return fmi2OK; }

fmi2Status fmi2ExitInitializationMode(fmi2Component c) {
    Model *m = c;
    m->r[R_X] = m->r[R_X0];
    m->r[R_V] = m->r[R_V0];
    m->r[R_S] = 0.0;
    m->initialized = 1;
    outputs(m);
    return fmi2OK;
}

fmi2Status fmi2Terminate(fmi2Component c) { (void)c; return fmi2OK; }
fmi2Status fmi2Reset(fmi2Component c) { (void)c; return fmi2Error; }

#define ACCESS(KIND, TYPE, ARR, N)                                                        \
    fmi2Status fmi2Get##KIND(fmi2Component c, const fmi2ValueReference vr[], size_t n,     \
                             TYPE v[]) {                                                   \
        Model *m = c;                                                                      \
        for (size_t j = 0; j < n; j++) {                                                   \
            if (vr[j] >= N) return fmi2Error;                                              \
            v[j] = m->ARR[vr[j]];                                                          \
        }                                                                                  \
        return fmi2OK;                                                                     \
    }                                                                                      \
    fmi2Status fmi2Set##KIND(fmi2Component c, const fmi2ValueReference vr[], size_t n,     \
                             const TYPE v[]) {                                             \
        Model *m = c;                                                                      \
        for (size_t j = 0; j < n; j++) {                                                   \
            if (vr[j] >= N) return fmi2Error;                                              \
            m->ARR[vr[j]] = v[j];                                                          \
        }                                                                                  \
        if (m->initialized) outputs(m);                                                    \
        return fmi2OK;                                                                     \
    }
ACCESS(Real, fmi2Real, r, NR)
ACCESS(Integer, fmi2Integer, i, NI)
ACCESS(Boolean, fmi2Boolean, b, NB)

fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2String v[]) {
    (void)c; (void)vr; (void)v; return n ? fmi2Error : fmi2OK;
}
fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2String v[]) {
    (void)c; (void)vr; (void)v; return n ? fmi2Error : fmi2OK;
}

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real t, fmi2Real h, fmi2Boolean noSetPrior) {
    Model *m = c;
    (void)noSetPrior;
    if (m->terminated) return fmi2Error;
#if defined(MODEL_TERMINATOR)
    if (t >= m->r[R_STOP] - 1e-12) {
        m->terminated = 1;
        if (m->cb && m->cb->logger)
            m->cb->logger(m->cb->componentEnvironment, m->name, fmi2Discard, "logStatusDiscard",
                          "end of the simulation reached at t=%g s", t);
        return fmi2Discard;
    }
#endif
#if defined(MODEL_MASS)
    m->r[R_V] += m->r[R_FORCE_IN] * h / m->r[R_MASS];
#elif defined(MODEL_SPRING)
    m->r[R_S] += m->r[R_V_IN] * h;
#elif !defined(MODEL_GAIN)
    m->r[R_X] += m->r[R_K] * m->r[R_U] * h;
    m->i[I_STEPS] += 1;
#endif
    m->time = t + h;
    outputs(m);
    return fmi2OK;
}

fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *v) {
    Model *m = c;
    if (s != fmi2Terminated) return fmi2Discard;
    *v = m->terminated ? fmi2True : fmi2False;
    return fmi2OK;
}
fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *v) {
    Model *m = c;
    if (s != fmi2LastSuccessfulTime) return fmi2Discard;
    *v = m->time;
    return fmi2OK;
}
fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *v) {
    (void)c; (void)s; (void)v; return fmi2Discard;
}
fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer *v) {
    (void)c; (void)s; (void)v; return fmi2Discard;
}
fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *v) {
    (void)c; (void)s; (void)v; return fmi2Discard;
}
fmi2Status fmi2CancelStep(fmi2Component c) { (void)c; return fmi2Error; }

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }
fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean on, size_t n, const fmi2String cat[]) {
    (void)c; (void)on; (void)n; (void)cat; return fmi2OK;
}
fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *s) {
    Model *copy = *s ? (Model *)*s : malloc(sizeof(Model));
    if (!copy) return fmi2Error;
    *copy = *(Model *)c;
    *s = copy;
    return fmi2OK;
}
fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate s) {
    if (!s) return fmi2Error;
    *(Model *)c = *(Model *)s;
    return fmi2OK;
}
fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *s) {
    (void)c;
    free(*s);
    *s = NULL;
    return fmi2OK;
}
fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate s, size_t *n) {
    (void)c; (void)s; (void)n; return fmi2Error;
}
fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate s, fmi2Byte b[], size_t n) {
    (void)c; (void)s; (void)b; (void)n; return fmi2Error;
}
fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte b[], size_t n, fmi2FMUstate *s) {
    (void)c; (void)b; (void)n; (void)s; return fmi2Error;
}
fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference u[], size_t nu,
                                        const fmi2ValueReference z[], size_t nz,
                                        const fmi2Real du[], fmi2Real dz[]) {
    (void)c; (void)u; (void)nu; (void)z; (void)nz; (void)du; (void)dz; return fmi2Error;
}
fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                                       const fmi2Integer order[], const fmi2Real v[]) {
    (void)c; (void)vr; (void)n; (void)order; (void)v; return fmi2Error;
}
fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                                        const fmi2Integer order[], fmi2Real v[]) {
    (void)c; (void)vr; (void)n; (void)order; (void)v; return fmi2Error;
}
