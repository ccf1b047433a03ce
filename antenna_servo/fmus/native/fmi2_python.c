/* FMI 2.0 co-simulation functions over the Python core (fmu_python.h).
 *
 * State machine: each function has a mask of the states it may be called in (after the FMI
 * 2.0 standard, section 4.2.4, as the Modelica Reference FMUs check it); a call outside its
 * mask returns fmi2Error with a message and changes nothing.  Get/Set of Real, Integer and
 * Boolean values read and write the adapter's buffer without calling Python; doStep is one
 * Python call; outputs computed from the inputs (feed-through) are refreshed by one Python
 * call before a get that follows a set.  Python exceptions give fmi2Error with their one-line
 * reason; fmi2Fatal is left for a runtime that cannot be called any more.
 */
#include "fmu_python.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"

enum {
    StartAndEnd = 1 << 0,
    Instantiated = 1 << 1,
    InitializationMode = 1 << 2,
    StepComplete = 1 << 3,
    StepFailed = 1 << 4,
    StepCanceled = 1 << 5,
    Terminated = 1 << 6,
    Error = 1 << 7,
    Fatal = 1 << 8,
};

#define ANY_INSTANCE (Instantiated | InitializationMode | StepComplete | StepFailed | \
                      StepCanceled | Terminated | Error)
#define MASK_SetDebugLogging   ANY_INSTANCE
#define MASK_SetupExperiment   Instantiated
#define MASK_EnterInit         Instantiated
#define MASK_ExitInit          InitializationMode
#define MASK_Terminate         (StepComplete | StepFailed)
#define MASK_Reset             ANY_INSTANCE
#define MASK_Get               (InitializationMode | StepComplete | StepFailed | StepCanceled | \
                                Terminated | Error)
#define MASK_Set               (Instantiated | InitializationMode | StepComplete)
#define MASK_State             ANY_INSTANCE
#define MASK_DoStep            StepComplete
#define MASK_Status            (StepComplete | StepFailed | StepCanceled | Terminated)

typedef struct {
    FmuCore core;
    fmi2CallbackLogger logger;
    fmi2ComponentEnvironment env;
    int state;
    int visible;
    double time;                   /* last successful communication point */
} Instance;

static const char *state_name(int s)
{
    switch (s) {
    case StartAndEnd: return "start";
    case Instantiated: return "instantiated";
    case InitializationMode: return "initialization mode";
    case StepComplete: return "step complete";
    case StepFailed: return "step failed";
    case StepCanceled: return "step canceled";
    case Terminated: return "terminated";
    case Error: return "error";
    case Fatal: return "fatal";
    default: return "unknown";
    }
}

static void host_log(void *host, int status, const char *category, const char *message)
{
    Instance *inst = host;
    if (!inst->logger) return;
    /* the message is a printf format (FMI 2.0, 2.1.5); hosts that do not format (fmpy) show
     * it as it is, so it goes as the format, '%' escaped, without arguments */
    char text[4096], *o = text;
    for (const char *p = message; *p && o < text + sizeof text - 2; p++) {
        if (*p == '%') *o++ = '%';
        *o++ = *p;
    }
    *o = 0;
    inst->logger(inst->env, inst->core.name, (fmi2Status)status, category, text);
}

/* The instance, if `c` is one in a state of `mask`; otherwise log and return NULL. */
static Instance *enter(fmi2Component c, int mask, const char *fn)
{
    Instance *inst = c;
    return inst && !calls_enter(&inst->core, inst->state, mask, state_name(inst->state), fn)
        ? inst : NULL;
}

static fmi2Status settle(Instance *inst, int status, int on_error)
{
    return (fmi2Status)calls_settle(&inst->state, status, on_error, Fatal);
}

/* ---------------------------------------------------------------- common functions */
FMI2_Export const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
FMI2_Export const char *fmi2GetVersion(void) { return fmi2Version; }

FMI2_Export fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean on, size_t n,
                                           const fmi2String categories[])
{
    (void)on; (void)n; (void)categories;
    /* warnings and errors are always forwarded: they are all the blocks log */
    return enter(c, MASK_SetDebugLogging, "fmi2SetDebugLogging") ? fmi2OK : fmi2Error;
}

/* File system path of a file: URI (file:///p, file:/p, file://localhost/p), %-decoded. */
static char *uri_to_path(const char *uri)
{
    if (!uri) return NULL;
    const char *p = uri;
    if (!strncmp(p, "file://localhost/", 17)) p += 16;
    else if (!strncmp(p, "file:///", 8)) p += 7;
    else if (!strncmp(p, "file:/", 6)) p += 5;
    else if (strstr(p, "://")) return NULL;
    char *out = malloc(strlen(p) + 1), *o = out;
    for (; *p; p++) {
        if (p[0] == '%' && p[1] && p[2]) {
            char hex[3] = {p[1], p[2], 0};
            *o++ = (char)strtol(hex, NULL, 16);
            p += 2;
        } else {
            *o++ = *p;
        }
    }
    *o = 0;
    size_t n = strlen(out);
    while (n > 1 && out[n - 1] == '/') out[--n] = 0;
    return out;
}

static void free_instance(Instance *inst)
{
    calls_free(&inst->core);
    free(inst);
}

FMI2_Export fmi2Component fmi2Instantiate(fmi2String name, fmi2Type type, fmi2String guid,
                                          fmi2String resources, const fmi2CallbackFunctions *cb,
                                          fmi2Boolean visible, fmi2Boolean logging_on)
{
    (void)logging_on;
    Instance *inst = calloc(1, sizeof *inst);
    if (!inst) return NULL;
    inst->core.name = calls_copy(name);
    inst->core.guid = calls_copy(guid);
    inst->core.log = host_log;
    inst->core.host = inst;
    inst->logger = cb ? cb->logger : NULL;
    inst->env = cb ? cb->componentEnvironment : NULL;
    inst->visible = visible;
    inst->state = Instantiated;
    if (type != fmi2CoSimulation) {
        core_log(&inst->core, LOG_ERROR, "logStatusError",
                 "%s: this FMU supports co-simulation only (fmi2Instantiate type %d)",
                 inst->core.name, (int)type);
        free_instance(inst);
        return NULL;
    }
    inst->core.resources = uri_to_path(resources);
    if (!inst->core.resources) {
        core_log(&inst->core, LOG_ERROR, "logStatusError",
                 "%s: fmuResourceLocation '%s' is not a file URI", inst->core.name,
                 resources ? resources : "(null)");
        free_instance(inst);
        return NULL;
    }
    if (calls_start(&inst->core, visible)) {
        free_instance(inst);
        return NULL;
    }
    return inst;
}

FMI2_Export void fmi2FreeInstance(fmi2Component c)
{
    if (c) free_instance(c);
}

FMI2_Export fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean tolerance_defined,
                                           fmi2Real tolerance, fmi2Real start,
                                           fmi2Boolean stop_defined, fmi2Real stop)
{
    Instance *inst = enter(c, MASK_SetupExperiment, "fmi2SetupExperiment");
    if (!inst) return fmi2Error;
    int status = calls_setup(&inst->core, start, stop_defined, stop, tolerance_defined, tolerance);
    if (status < LOG_ERROR) inst->time = start;
    return settle(inst, status, Error);
}

FMI2_Export fmi2Status fmi2EnterInitializationMode(fmi2Component c)
{
    Instance *inst = enter(c, MASK_EnterInit, "fmi2EnterInitializationMode");
    if (!inst) return fmi2Error;
    int status = calls_simple(&inst->core, "enter_initialization_mode");
    if (status < LOG_ERROR) inst->state = InitializationMode;
    return settle(inst, status, Error);
}

FMI2_Export fmi2Status fmi2ExitInitializationMode(fmi2Component c)
{
    Instance *inst = enter(c, MASK_ExitInit, "fmi2ExitInitializationMode");
    if (!inst) return fmi2Error;
    int status = calls_simple(&inst->core, "exit_initialization_mode");
    if (status < LOG_ERROR) inst->state = StepComplete;
    return settle(inst, status, Error);
}

FMI2_Export fmi2Status fmi2Terminate(fmi2Component c)
{
    Instance *inst = enter(c, MASK_Terminate, "fmi2Terminate");
    if (!inst) return fmi2Error;
    int status = calls_simple(&inst->core, "terminate");
    if (status < LOG_ERROR) inst->state = Terminated;
    return settle(inst, status, Error);
}

FMI2_Export fmi2Status fmi2Reset(fmi2Component c)
{
    Instance *inst = enter(c, MASK_Reset, "fmi2Reset");
    if (!inst) return fmi2Error;
    if (calls_reset(&inst->core, inst->visible) != LOG_OK) {
        inst->state = Error;
        return fmi2Error;
    }
    inst->state = Instantiated;
    inst->time = 0.0;
    return fmi2OK;
}

/* ---------------------------------------------------------------- values */
static const char *TYPE_NAMES[] = {"?", "Real", "Integer", "Boolean", "String"};

static int check_vr(Instance *inst, fmi2ValueReference vr, int type, const char *fn)
{
    return calls_check(&inst->core, vr, type, TYPE_NAMES[type], fn);
}

static fmi2Status get_values(fmi2Component c, const fmi2ValueReference vr[], size_t n, int type,
                             const char *fn, void *out)
{
    Instance *inst = enter(c, MASK_Get, fn);
    if (!inst) return fmi2Error;
    return settle(inst, calls_get(&inst->core, vr, n, type, TYPE_NAMES[type], fn, out,
                                  sizeof(fmi2Boolean), UINT32_MAX, 0.0), 0);
}

static fmi2Status set_values(fmi2Component c, const fmi2ValueReference vr[], size_t n, int type,
                             const char *fn, const void *in)
{
    Instance *inst = enter(c, MASK_Set, fn);
    if (!inst) return fmi2Error;
    int need = inst->state == StepComplete ? VAR_SET_STEP : VAR_SET_INIT;
    return settle(inst, calls_set(&inst->core, vr, n, type, TYPE_NAMES[type], need,
                                  state_name(inst->state), fn, in, sizeof(fmi2Boolean)), 0);
}

FMI2_Export fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Real v[])
{ return get_values(c, vr, n, VAR_REAL, "fmi2GetReal", v); }
FMI2_Export fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Integer v[])
{ return get_values(c, vr, n, VAR_INTEGER, "fmi2GetInteger", v); }
FMI2_Export fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Boolean v[])
{ return get_values(c, vr, n, VAR_BOOLEAN, "fmi2GetBoolean", v); }
FMI2_Export fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Real v[])
{ return set_values(c, vr, n, VAR_REAL, "fmi2SetReal", v); }
FMI2_Export fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Integer v[])
{ return set_values(c, vr, n, VAR_INTEGER, "fmi2SetInteger", v); }
FMI2_Export fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Boolean v[])
{ return set_values(c, vr, n, VAR_BOOLEAN, "fmi2SetBoolean", v); }

/* Strings go through the block (the blocks have none; kept for completeness).  The returned
 * pointers stay valid until the next fmi2GetString on the instance. */
FMI2_Export fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2String v[])
{
    Instance *inst = enter(c, MASK_Get, "fmi2GetString");
    if (!inst) return fmi2Error;
    for (size_t i = 0; i < n; i++)
        if (check_vr(inst, vr[i], VAR_STRING, "fmi2GetString")) return fmi2Error;
    return settle(inst, core_get_string(&inst->core, vr, n, v), 0);
}

FMI2_Export fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2String v[])
{
    Instance *inst = enter(c, MASK_Set, "fmi2SetString");
    if (!inst) return fmi2Error;
    for (size_t i = 0; i < n; i++)
        if (check_vr(inst, vr[i], VAR_STRING, "fmi2SetString")) return fmi2Error;
    return settle(inst, core_set_string(&inst->core, vr, n, v), 0);
}

/* ---------------------------------------------------------------- FMU state */
FMI2_Export fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *out)
{
    Instance *inst = enter(c, MASK_State, "fmi2GetFMUstate");
    return inst ? settle(inst, state_get(&inst->core, inst->state, inst->time, out,
                                         "fmi2GetFMUstate"), 0) : fmi2Error;
}

FMI2_Export fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate s)
{
    Instance *inst = enter(c, MASK_State, "fmi2SetFMUstate");
    return inst ? settle(inst, state_set(&inst->core, s, &inst->state, &inst->time,
                                         "fmi2SetFMUstate"), 0) : fmi2Error;
}

FMI2_Export fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *s)
{
    Instance *inst = enter(c, MASK_State, "fmi2FreeFMUstate");
    return inst ? (fmi2Status)state_free(&inst->core, s, "fmi2FreeFMUstate") : fmi2Error;
}

FMI2_Export fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate s, size_t *size)
{
    Instance *inst = enter(c, MASK_State, "fmi2SerializedFMUstateSize");
    return inst ? settle(inst, state_size(&inst->core, s, size, "fmi2SerializedFMUstateSize"), 0)
                : fmi2Error;
}

FMI2_Export fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate s, fmi2Byte out[], size_t size)
{
    Instance *inst = enter(c, MASK_State, "fmi2SerializeFMUstate");
    return inst ? settle(inst, state_serialize(&inst->core, s, (unsigned char *)out, size,
                                               "fmi2SerializeFMUstate"), 0) : fmi2Error;
}

FMI2_Export fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte in[], size_t size,
                                               fmi2FMUstate *out)
{
    Instance *inst = enter(c, MASK_State, "fmi2DeSerializeFMUstate");
    return inst ? settle(inst, state_deserialize(&inst->core, (const unsigned char *)in, size,
                                                 ANY_INSTANCE & ~Error, out,
                                                 "fmi2DeSerializeFMUstate"), 0) : fmi2Error;
}

FMI2_Export fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference u[],
                                                    size_t nu, const fmi2ValueReference z[], size_t nz,
                                                    const fmi2Real dv[], fmi2Real dz[])
{
    (void)u; (void)nu; (void)z; (void)nz; (void)dv; (void)dz;
    Instance *inst = enter(c, ANY_INSTANCE, "fmi2GetDirectionalDerivative");
    if (inst) core_log(&inst->core, LOG_ERROR, "logStatusError",
                       "%s: directional derivatives are not provided", inst->core.name);
    return fmi2Error;
}

/* ---------------------------------------------------------------- co-simulation */
FMI2_Export fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[],
                                                   size_t n, const fmi2Integer order[], const fmi2Real v[])
{
    (void)vr; (void)n; (void)order; (void)v;
    Instance *inst = enter(c, ANY_INSTANCE, "fmi2SetRealInputDerivatives");
    if (inst) core_log(&inst->core, LOG_ERROR, "logStatusError",
                       "%s: input derivatives are not supported (canInterpolateInputs=false)",
                       inst->core.name);
    return fmi2Error;
}

FMI2_Export fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[],
                                                    size_t n, const fmi2Integer order[], fmi2Real v[])
{
    (void)vr; (void)n; (void)order; (void)v;
    Instance *inst = enter(c, ANY_INSTANCE, "fmi2GetRealOutputDerivatives");
    if (inst) core_log(&inst->core, LOG_ERROR, "logStatusError",
                       "%s: output derivatives are not provided (maxOutputDerivativeOrder=0)",
                       inst->core.name);
    return fmi2Error;
}

FMI2_Export fmi2Status fmi2DoStep(fmi2Component c, fmi2Real t, fmi2Real h, fmi2Boolean no_prior)
{
    (void)no_prior;
    Instance *inst = enter(c, MASK_DoStep, "fmi2DoStep");
    if (!inst) return fmi2Error;
    int status = core_do_step(&inst->core, t, h);
    if (status <= LOG_WARNING) inst->time = t + h;
    else if (status == LOG_DISCARD) inst->state = StepFailed;
    return settle(inst, status, Error);
}

FMI2_Export fmi2Status fmi2CancelStep(fmi2Component c)
{
    Instance *inst = enter(c, ANY_INSTANCE, "fmi2CancelStep");
    if (inst) core_log(&inst->core, LOG_ERROR, "logStatusError",
                       "%s: fmi2CancelStep: no step is in progress (doStep is synchronous)",
                       inst->core.name);
    return fmi2Error;
}

FMI2_Export fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind kind, fmi2Status *value)
{
    Instance *inst = enter(c, MASK_Status, "fmi2GetStatus");
    if (!inst || !value) return fmi2Error;
    if (kind != fmi2DoStepStatus) return fmi2Discard;
    *value = inst->state == StepFailed ? fmi2Discard : fmi2OK;
    return fmi2OK;
}

FMI2_Export fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind kind, fmi2Real *value)
{
    Instance *inst = enter(c, MASK_Status, "fmi2GetRealStatus");
    if (!inst || !value) return fmi2Error;
    if (kind != fmi2LastSuccessfulTime) return fmi2Discard;
    *value = inst->time;
    return fmi2OK;
}

FMI2_Export fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind kind, fmi2Integer *value)
{
    (void)kind; (void)value;
    return enter(c, MASK_Status, "fmi2GetIntegerStatus") ? fmi2Discard : fmi2Error;
}

FMI2_Export fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind kind, fmi2Boolean *value)
{
    Instance *inst = enter(c, MASK_Status, "fmi2GetBooleanStatus");
    if (!inst || !value) return fmi2Error;
    if (kind != fmi2Terminated) return fmi2Discard;
    *value = fmi2False;
    return fmi2OK;
}

FMI2_Export fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind kind, fmi2String *value)
{
    (void)kind; (void)value;
    return enter(c, MASK_Status, "fmi2GetStringStatus") ? fmi2Discard : fmi2Error;
}
