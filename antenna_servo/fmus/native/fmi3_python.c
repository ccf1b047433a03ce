/* FMI 3.0 co-simulation functions over the Python core (fmu_python.h): signatures, the state
 * machine and the types; the work is the core's (fmu_core.c, fmu_calls.c), as for FMI 2.0.
 *
 * State machine: each function has a mask of the states it may be called in (after the FMI
 * 3.0 standard, section 4.2, as the Modelica Reference FMUs check it); a call outside its
 * mask returns fmi3Error with a message and changes nothing.  The FMU has no event mode, no
 * clocks and no intermediate update (hasEventMode="false"): the sampled controller keeps its
 * step-constraint annotation (docs/native.md says why).  Float64, Int32 and Boolean values
 * read and write the adapter's buffer without calling Python; the independent variable
 * `time` is the value reference after the block's last (fmus/fmi3_description.py).
 */
#include "fmu_python.h"

#include <stdbool.h>
#include <stdlib.h>
#include <string.h>

#include "fmi3Functions.h"

enum {
    Instantiated = 1 << 0,
    InitializationMode = 1 << 1,
    StepMode = 1 << 2,
    Terminated = 1 << 3,
    Error = 1 << 4,
    Fatal = 1 << 5,
};

#define ANY_INSTANCE (Instantiated | InitializationMode | StepMode | Terminated | Error)
#define MASK_SetDebugLogging   ANY_INSTANCE
#define MASK_EnterInit         Instantiated
#define MASK_ExitInit          InitializationMode
#define MASK_Terminate         StepMode
#define MASK_Reset             ANY_INSTANCE
#define MASK_Get               (InitializationMode | StepMode | Terminated | Error)
#define MASK_Set               (Instantiated | InitializationMode | StepMode)
#define MASK_State             ANY_INSTANCE
#define MASK_DoStep            StepMode

typedef struct {
    FmuCore core;
    fmi3LogMessageCallback logger;
    fmi3InstanceEnvironment env;
    int state;
    int visible;
    double time;                   /* last successful communication point */
} Instance;

static const char *state_name(int s)
{
    switch (s) {
    case Instantiated: return "instantiated";
    case InitializationMode: return "initialization mode";
    case StepMode: return "step mode";
    case Terminated: return "terminated";
    case Error: return "error";
    case Fatal: return "fatal";
    default: return "unknown";
    }
}

static void host_log(void *host, int status, const char *category, const char *message)
{
    Instance *inst = host;
    /* FMI 3.0 messages are plain text (no printf format, unlike FMI 2.0) */
    if (inst->logger) inst->logger(inst->env, (fmi3Status)status, category, message);
}

/* The instance, if `c` is one in a state of `mask`; otherwise log and return NULL. */
static Instance *enter(fmi3Instance c, int mask, const char *fn)
{
    Instance *inst = c;
    return inst && !calls_enter(&inst->core, inst->state, mask, state_name(inst->state), fn)
        ? inst : NULL;
}

/* 0 if the array arguments are usable (n values for n references, no NULL); else log. */
static int arrays(Instance *inst, const void *vr, size_t nvr, const void *values, size_t nvalues,
                  const char *fn)
{
    if (nvr && (!vr || !values)) {
        core_log(&inst->core, LOG_ERROR, "logStatusError", "%s: %s: NULL argument",
                 inst->core.name, fn);
        return -1;
    }
    if (nvr != nvalues) {
        core_log(&inst->core, LOG_ERROR, "logStatusError", "%s: %s: %zu values for %zu value "
                 "references (the FMU has scalar variables only)", inst->core.name, fn, nvalues, nvr);
        return -1;
    }
    return 0;
}

static fmi3Status settle(Instance *inst, int status, int on_error)
{
    return (fmi3Status)calls_settle(&inst->state, status, on_error, Fatal);
}

static fmi3Status refuse(fmi3Instance c, const char *fn, const char *why)
{
    Instance *inst = enter(c, ANY_INSTANCE, fn);
    if (inst) core_log(&inst->core, LOG_ERROR, "logStatusError", "%s: %s: %s", inst->core.name, fn, why);
    return fmi3Error;
}

/* ---------------------------------------------------------------- common functions */
FMI3_Export const char *fmi3GetVersion(void) { return fmi3Version; }

FMI3_Export fmi3Status fmi3SetDebugLogging(fmi3Instance c, fmi3Boolean on, size_t n,
                                           const fmi3String categories[])
{
    (void)on; (void)n; (void)categories;
    /* warnings and errors are always forwarded: they are all the blocks log */
    return enter(c, MASK_SetDebugLogging, "fmi3SetDebugLogging") ? fmi3OK : fmi3Error;
}

static void free_instance(Instance *inst)
{
    calls_free(&inst->core);
    free(inst);
}

FMI3_Export fmi3Instance fmi3InstantiateCoSimulation(
    fmi3String name, fmi3String token, fmi3String resources, fmi3Boolean visible,
    fmi3Boolean logging_on, fmi3Boolean event_mode_used, fmi3Boolean early_return_allowed,
    const fmi3ValueReference required_intermediate[], size_t n_required_intermediate,
    fmi3InstanceEnvironment env, fmi3LogMessageCallback logger,
    fmi3IntermediateUpdateCallback intermediate_update)
{
    (void)logging_on; (void)event_mode_used; (void)early_return_allowed;
    (void)required_intermediate; (void)n_required_intermediate; (void)intermediate_update;
    Instance *inst = calloc(1, sizeof *inst);
    if (!inst) return NULL;
    inst->core.name = calls_copy(name);
    inst->core.guid = calls_copy(token);
    inst->core.log = host_log;
    inst->core.host = inst;
    inst->logger = logger;
    inst->env = env;
    inst->visible = visible;
    inst->state = Instantiated;
    /* FMI 3.0 passes a file system path (with a trailing separator), not a URI */
    inst->core.resources = calls_copy(resources);
    size_t n = strlen(inst->core.resources);
    while (n > 1 && inst->core.resources[n - 1] == '/') inst->core.resources[--n] = 0;
    if (!n) {
        core_log(&inst->core, LOG_ERROR, "logStatusError",
                 "%s: fmi3InstantiateCoSimulation: no resourcePath (the block is in resources/)",
                 inst->core.name);
        free_instance(inst);
        return NULL;
    }
    if (calls_start(&inst->core, visible)) {
        free_instance(inst);
        return NULL;
    }
    return inst;
}

static fmi3Instance refuse_interface(fmi3String name, fmi3InstanceEnvironment env,
                                     fmi3LogMessageCallback logger, const char *fn)
{
    if (logger) {
        char text[512];
        snprintf(text, sizeof text, "%s: %s: this FMU supports co-simulation only",
                 name ? name : "", fn);
        logger(env, fmi3Error, "logStatusError", text);
    }
    return NULL;
}

FMI3_Export fmi3Instance fmi3InstantiateModelExchange(
    fmi3String name, fmi3String token, fmi3String resources, fmi3Boolean visible,
    fmi3Boolean logging_on, fmi3InstanceEnvironment env, fmi3LogMessageCallback logger)
{
    (void)token; (void)resources; (void)visible; (void)logging_on;
    return refuse_interface(name, env, logger, "fmi3InstantiateModelExchange");
}

FMI3_Export fmi3Instance fmi3InstantiateScheduledExecution(
    fmi3String name, fmi3String token, fmi3String resources, fmi3Boolean visible,
    fmi3Boolean logging_on, fmi3InstanceEnvironment env, fmi3LogMessageCallback logger,
    fmi3ClockUpdateCallback clock_update, fmi3LockPreemptionCallback lock,
    fmi3UnlockPreemptionCallback unlock)
{
    (void)token; (void)resources; (void)visible; (void)logging_on; (void)clock_update;
    (void)lock; (void)unlock;
    return refuse_interface(name, env, logger, "fmi3InstantiateScheduledExecution");
}

FMI3_Export void fmi3FreeInstance(fmi3Instance c)
{
    if (c) free_instance(c);
}

FMI3_Export fmi3Status fmi3EnterInitializationMode(fmi3Instance c, fmi3Boolean tolerance_defined,
                                                   fmi3Float64 tolerance, fmi3Float64 start,
                                                   fmi3Boolean stop_defined, fmi3Float64 stop)
{
    Instance *inst = enter(c, MASK_EnterInit, "fmi3EnterInitializationMode");
    if (!inst) return fmi3Error;
    /* FMI 2.0's setupExperiment and enterInitializationMode in one */
    int status = calls_setup(&inst->core, start, stop_defined, stop, tolerance_defined, tolerance);
    if (status < LOG_ERROR) {
        inst->time = start;
        int entered = calls_simple(&inst->core, "enter_initialization_mode");
        status = entered > status ? entered : status;
    }
    if (status < LOG_ERROR) inst->state = InitializationMode;
    return settle(inst, status, Error);
}

FMI3_Export fmi3Status fmi3ExitInitializationMode(fmi3Instance c)
{
    Instance *inst = enter(c, MASK_ExitInit, "fmi3ExitInitializationMode");
    if (!inst) return fmi3Error;
    int status = calls_simple(&inst->core, "exit_initialization_mode");
    if (status < LOG_ERROR) inst->state = StepMode;     /* no event mode */
    return settle(inst, status, Error);
}

FMI3_Export fmi3Status fmi3EnterEventMode(fmi3Instance c)
{ return refuse(c, "fmi3EnterEventMode", "the FMU has no event mode (hasEventMode=false)"); }

FMI3_Export fmi3Status fmi3Terminate(fmi3Instance c)
{
    Instance *inst = enter(c, MASK_Terminate, "fmi3Terminate");
    if (!inst) return fmi3Error;
    int status = calls_simple(&inst->core, "terminate");
    if (status < LOG_ERROR) inst->state = Terminated;
    return settle(inst, status, Error);
}

FMI3_Export fmi3Status fmi3Reset(fmi3Instance c)
{
    Instance *inst = enter(c, MASK_Reset, "fmi3Reset");
    if (!inst) return fmi3Error;
    if (calls_reset(&inst->core, inst->visible) != LOG_OK) {
        inst->state = Error;
        return fmi3Error;
    }
    inst->state = Instantiated;
    inst->time = 0.0;
    return fmi3OK;
}

/* ---------------------------------------------------------------- values */
static const char *TYPE_NAMES[] = {"?", "Float64", "Int32", "Boolean", "String"};

static fmi3Status get_values(fmi3Instance c, const fmi3ValueReference vr[], size_t n, int type,
                             const char *fn, void *out, size_t nvalues)
{
    Instance *inst = enter(c, MASK_Get, fn);
    if (!inst || arrays(inst, vr, n, out, nvalues, fn)) return fmi3Error;
    /* `time`, the independent variable, is the value reference after the block's last */
    return settle(inst, calls_get(&inst->core, vr, n, type, TYPE_NAMES[type], fn, out,
                                  sizeof(fmi3Boolean), (uint32_t)inst->core.count, inst->time), 0);
}

static fmi3Status set_values(fmi3Instance c, const fmi3ValueReference vr[], size_t n, int type,
                             const char *fn, const void *in, size_t nvalues)
{
    Instance *inst = enter(c, MASK_Set, fn);
    if (!inst || arrays(inst, vr, n, in, nvalues, fn)) return fmi3Error;
    int need = inst->state == StepMode ? VAR_SET_STEP : VAR_SET_INIT;
    return settle(inst, calls_set(&inst->core, vr, n, type, TYPE_NAMES[type], need,
                                  state_name(inst->state), fn, in, sizeof(fmi3Boolean)), 0);
}

FMI3_Export fmi3Status fmi3GetFloat64(fmi3Instance c, const fmi3ValueReference vr[], size_t n,
                                      fmi3Float64 v[], size_t nv)
{ return get_values(c, vr, n, VAR_REAL, "fmi3GetFloat64", v, nv); }
FMI3_Export fmi3Status fmi3GetInt32(fmi3Instance c, const fmi3ValueReference vr[], size_t n,
                                    fmi3Int32 v[], size_t nv)
{ return get_values(c, vr, n, VAR_INTEGER, "fmi3GetInt32", v, nv); }
FMI3_Export fmi3Status fmi3GetBoolean(fmi3Instance c, const fmi3ValueReference vr[], size_t n,
                                      fmi3Boolean v[], size_t nv)
{ return get_values(c, vr, n, VAR_BOOLEAN, "fmi3GetBoolean", v, nv); }
FMI3_Export fmi3Status fmi3SetFloat64(fmi3Instance c, const fmi3ValueReference vr[], size_t n,
                                      const fmi3Float64 v[], size_t nv)
{ return set_values(c, vr, n, VAR_REAL, "fmi3SetFloat64", v, nv); }
FMI3_Export fmi3Status fmi3SetInt32(fmi3Instance c, const fmi3ValueReference vr[], size_t n,
                                    const fmi3Int32 v[], size_t nv)
{ return set_values(c, vr, n, VAR_INTEGER, "fmi3SetInt32", v, nv); }
FMI3_Export fmi3Status fmi3SetBoolean(fmi3Instance c, const fmi3ValueReference vr[], size_t n,
                                      const fmi3Boolean v[], size_t nv)
{ return set_values(c, vr, n, VAR_BOOLEAN, "fmi3SetBoolean", v, nv); }

/* The types the blocks declare no variable of: an empty call is fine, any reference is not. */
static fmi3Status no_such_type(fmi3Instance c, int mask, const fmi3ValueReference vr[], size_t n,
                               const char *type, const char *fn)
{
    Instance *inst = enter(c, mask, fn);
    if (!inst) return fmi3Error;
    if (!n) return fmi3OK;
    core_log(&inst->core, LOG_ERROR, "logStatusError", "%s: %s: valueReference %u is not a %s "
             "variable (the FMU has none)", inst->core.name, fn, vr ? (unsigned)vr[0] : 0u, type);
    return fmi3Error;
}

#define NO_SUCH_TYPE(T) \
    FMI3_Export fmi3Status fmi3Get##T(fmi3Instance c, const fmi3ValueReference vr[], size_t n, \
                                      fmi3##T v[], size_t nv) \
    { (void)v; (void)nv; return no_such_type(c, MASK_Get, vr, n, #T, "fmi3Get" #T); } \
    FMI3_Export fmi3Status fmi3Set##T(fmi3Instance c, const fmi3ValueReference vr[], size_t n, \
                                      const fmi3##T v[], size_t nv) \
    { (void)v; (void)nv; return no_such_type(c, MASK_Set, vr, n, #T, "fmi3Set" #T); }
NO_SUCH_TYPE(Float32)
NO_SUCH_TYPE(Int8)
NO_SUCH_TYPE(UInt8)
NO_SUCH_TYPE(Int16)
NO_SUCH_TYPE(UInt16)
NO_SUCH_TYPE(UInt32)
NO_SUCH_TYPE(Int64)
NO_SUCH_TYPE(UInt64)
NO_SUCH_TYPE(String)

FMI3_Export fmi3Status fmi3GetBinary(fmi3Instance c, const fmi3ValueReference vr[], size_t n,
                                     size_t sizes[], fmi3Binary v[], size_t nv)
{ (void)sizes; (void)v; (void)nv; return no_such_type(c, MASK_Get, vr, n, "Binary", "fmi3GetBinary"); }
FMI3_Export fmi3Status fmi3SetBinary(fmi3Instance c, const fmi3ValueReference vr[], size_t n,
                                     const size_t sizes[], const fmi3Binary v[], size_t nv)
{ (void)sizes; (void)v; (void)nv; return no_such_type(c, MASK_Set, vr, n, "Binary", "fmi3SetBinary"); }
FMI3_Export fmi3Status fmi3GetClock(fmi3Instance c, const fmi3ValueReference vr[], size_t n,
                                    fmi3Clock v[])
{ (void)v; return no_such_type(c, MASK_Get, vr, n, "Clock", "fmi3GetClock"); }
FMI3_Export fmi3Status fmi3SetClock(fmi3Instance c, const fmi3ValueReference vr[], size_t n,
                                    const fmi3Clock v[])
{ (void)v; return no_such_type(c, MASK_Set, vr, n, "Clock", "fmi3SetClock"); }

FMI3_Export fmi3Status fmi3GetNumberOfVariableDependencies(fmi3Instance c, fmi3ValueReference vr,
                                                           size_t *n)
{
    (void)vr; (void)n;
    return refuse(c, "fmi3GetNumberOfVariableDependencies",
                  "not provided (the dependencies are in the modelDescription's ModelStructure)");
}

FMI3_Export fmi3Status fmi3GetVariableDependencies(fmi3Instance c, fmi3ValueReference dependent,
                                                   size_t element_dependent[],
                                                   fmi3ValueReference independents[],
                                                   size_t element_independents[],
                                                   fmi3DependencyKind kinds[], size_t n)
{
    (void)dependent; (void)element_dependent; (void)independents; (void)element_independents;
    (void)kinds; (void)n;
    return refuse(c, "fmi3GetVariableDependencies",
                  "not provided (the dependencies are in the modelDescription's ModelStructure)");
}

/* ---------------------------------------------------------------- FMU state */
FMI3_Export fmi3Status fmi3GetFMUState(fmi3Instance c, fmi3FMUState *out)
{
    Instance *inst = enter(c, MASK_State, "fmi3GetFMUState");
    return inst ? settle(inst, state_get(&inst->core, inst->state, inst->time, out,
                                         "fmi3GetFMUState"), 0) : fmi3Error;
}

FMI3_Export fmi3Status fmi3SetFMUState(fmi3Instance c, fmi3FMUState s)
{
    Instance *inst = enter(c, MASK_State, "fmi3SetFMUState");
    return inst ? settle(inst, state_set(&inst->core, s, &inst->state, &inst->time,
                                         "fmi3SetFMUState"), 0) : fmi3Error;
}

FMI3_Export fmi3Status fmi3FreeFMUState(fmi3Instance c, fmi3FMUState *s)
{
    Instance *inst = enter(c, MASK_State, "fmi3FreeFMUState");
    return inst ? (fmi3Status)state_free(&inst->core, s, "fmi3FreeFMUState") : fmi3Error;
}

FMI3_Export fmi3Status fmi3SerializedFMUStateSize(fmi3Instance c, fmi3FMUState s, size_t *size)
{
    Instance *inst = enter(c, MASK_State, "fmi3SerializedFMUStateSize");
    return inst ? settle(inst, state_size(&inst->core, s, size, "fmi3SerializedFMUStateSize"), 0)
                : fmi3Error;
}

FMI3_Export fmi3Status fmi3SerializeFMUState(fmi3Instance c, fmi3FMUState s, fmi3Byte out[],
                                             size_t size)
{
    Instance *inst = enter(c, MASK_State, "fmi3SerializeFMUState");
    return inst ? settle(inst, state_serialize(&inst->core, s, out, size,
                                               "fmi3SerializeFMUState"), 0) : fmi3Error;
}

FMI3_Export fmi3Status fmi3DeserializeFMUState(fmi3Instance c, const fmi3Byte in[], size_t size,
                                               fmi3FMUState *out)
{
    Instance *inst = enter(c, MASK_State, "fmi3DeserializeFMUState");
    return inst ? settle(inst, state_deserialize(&inst->core, in, size, ANY_INSTANCE & ~Error,
                                                 out, "fmi3DeserializeFMUState"), 0) : fmi3Error;
}

/* ---------------------------------------------------------------- not provided */
FMI3_Export fmi3Status fmi3GetDirectionalDerivative(fmi3Instance c, const fmi3ValueReference u[],
    size_t nu, const fmi3ValueReference k[], size_t nk, const fmi3Float64 seed[], size_t ns,
    fmi3Float64 sens[], size_t nsens)
{
    (void)u; (void)nu; (void)k; (void)nk; (void)seed; (void)ns; (void)sens; (void)nsens;
    return refuse(c, "fmi3GetDirectionalDerivative", "directional derivatives are not provided");
}

FMI3_Export fmi3Status fmi3GetAdjointDerivative(fmi3Instance c, const fmi3ValueReference u[],
    size_t nu, const fmi3ValueReference k[], size_t nk, const fmi3Float64 seed[], size_t ns,
    fmi3Float64 sens[], size_t nsens)
{
    (void)u; (void)nu; (void)k; (void)nk; (void)seed; (void)ns; (void)sens; (void)nsens;
    return refuse(c, "fmi3GetAdjointDerivative", "adjoint derivatives are not provided");
}

#define NO_CONFIGURATION "the FMU has no structural parameters (no configuration mode)"
FMI3_Export fmi3Status fmi3EnterConfigurationMode(fmi3Instance c)
{ return refuse(c, "fmi3EnterConfigurationMode", NO_CONFIGURATION); }
FMI3_Export fmi3Status fmi3ExitConfigurationMode(fmi3Instance c)
{ return refuse(c, "fmi3ExitConfigurationMode", NO_CONFIGURATION); }

#define NO_CLOCKS "the FMU has no clocks"
FMI3_Export fmi3Status fmi3GetIntervalDecimal(fmi3Instance c, const fmi3ValueReference vr[],
    size_t n, fmi3Float64 intervals[], fmi3IntervalQualifier q[])
{ (void)vr; (void)n; (void)intervals; (void)q; return refuse(c, "fmi3GetIntervalDecimal", NO_CLOCKS); }
FMI3_Export fmi3Status fmi3GetIntervalFraction(fmi3Instance c, const fmi3ValueReference vr[],
    size_t n, fmi3UInt64 counters[], fmi3UInt64 resolutions[], fmi3IntervalQualifier q[])
{ (void)vr; (void)n; (void)counters; (void)resolutions; (void)q; return refuse(c, "fmi3GetIntervalFraction", NO_CLOCKS); }
FMI3_Export fmi3Status fmi3GetShiftDecimal(fmi3Instance c, const fmi3ValueReference vr[],
    size_t n, fmi3Float64 shifts[])
{ (void)vr; (void)n; (void)shifts; return refuse(c, "fmi3GetShiftDecimal", NO_CLOCKS); }
FMI3_Export fmi3Status fmi3GetShiftFraction(fmi3Instance c, const fmi3ValueReference vr[],
    size_t n, fmi3UInt64 counters[], fmi3UInt64 resolutions[])
{ (void)vr; (void)n; (void)counters; (void)resolutions; return refuse(c, "fmi3GetShiftFraction", NO_CLOCKS); }
FMI3_Export fmi3Status fmi3SetIntervalDecimal(fmi3Instance c, const fmi3ValueReference vr[],
    size_t n, const fmi3Float64 intervals[])
{ (void)vr; (void)n; (void)intervals; return refuse(c, "fmi3SetIntervalDecimal", NO_CLOCKS); }
FMI3_Export fmi3Status fmi3SetIntervalFraction(fmi3Instance c, const fmi3ValueReference vr[],
    size_t n, const fmi3UInt64 counters[], const fmi3UInt64 resolutions[])
{ (void)vr; (void)n; (void)counters; (void)resolutions; return refuse(c, "fmi3SetIntervalFraction", NO_CLOCKS); }
FMI3_Export fmi3Status fmi3SetShiftDecimal(fmi3Instance c, const fmi3ValueReference vr[],
    size_t n, const fmi3Float64 shifts[])
{ (void)vr; (void)n; (void)shifts; return refuse(c, "fmi3SetShiftDecimal", NO_CLOCKS); }
FMI3_Export fmi3Status fmi3SetShiftFraction(fmi3Instance c, const fmi3ValueReference vr[],
    size_t n, const fmi3UInt64 counters[], const fmi3UInt64 resolutions[])
{ (void)vr; (void)n; (void)counters; (void)resolutions; return refuse(c, "fmi3SetShiftFraction", NO_CLOCKS); }

#define NO_EVENTS "the FMU has no event mode (hasEventMode=false)"
FMI3_Export fmi3Status fmi3EvaluateDiscreteStates(fmi3Instance c)
{ return refuse(c, "fmi3EvaluateDiscreteStates", NO_EVENTS); }
FMI3_Export fmi3Status fmi3UpdateDiscreteStates(fmi3Instance c, fmi3Boolean *need_update,
    fmi3Boolean *terminate, fmi3Boolean *nominals_changed, fmi3Boolean *values_changed,
    fmi3Boolean *next_defined, fmi3Float64 *next_time)
{
    (void)need_update; (void)terminate; (void)nominals_changed; (void)values_changed;
    (void)next_defined; (void)next_time;
    return refuse(c, "fmi3UpdateDiscreteStates", NO_EVENTS);
}

#define NO_ME "this FMU supports co-simulation only"
FMI3_Export fmi3Status fmi3EnterContinuousTimeMode(fmi3Instance c)
{ return refuse(c, "fmi3EnterContinuousTimeMode", NO_ME); }
FMI3_Export fmi3Status fmi3CompletedIntegratorStep(fmi3Instance c, fmi3Boolean no_prior,
    fmi3Boolean *enter_event, fmi3Boolean *terminate)
{ (void)no_prior; (void)enter_event; (void)terminate; return refuse(c, "fmi3CompletedIntegratorStep", NO_ME); }
FMI3_Export fmi3Status fmi3SetTime(fmi3Instance c, fmi3Float64 time)
{ (void)time; return refuse(c, "fmi3SetTime", NO_ME); }
FMI3_Export fmi3Status fmi3SetContinuousStates(fmi3Instance c, const fmi3Float64 x[], size_t n)
{ (void)x; (void)n; return refuse(c, "fmi3SetContinuousStates", NO_ME); }
FMI3_Export fmi3Status fmi3GetContinuousStateDerivatives(fmi3Instance c, fmi3Float64 dx[], size_t n)
{ (void)dx; (void)n; return refuse(c, "fmi3GetContinuousStateDerivatives", NO_ME); }
FMI3_Export fmi3Status fmi3GetEventIndicators(fmi3Instance c, fmi3Float64 z[], size_t n)
{ (void)z; (void)n; return refuse(c, "fmi3GetEventIndicators", NO_ME); }
FMI3_Export fmi3Status fmi3GetContinuousStates(fmi3Instance c, fmi3Float64 x[], size_t n)
{ (void)x; (void)n; return refuse(c, "fmi3GetContinuousStates", NO_ME); }
FMI3_Export fmi3Status fmi3GetNominalsOfContinuousStates(fmi3Instance c, fmi3Float64 x[], size_t n)
{ (void)x; (void)n; return refuse(c, "fmi3GetNominalsOfContinuousStates", NO_ME); }
FMI3_Export fmi3Status fmi3GetNumberOfEventIndicators(fmi3Instance c, size_t *n)
{ (void)n; return refuse(c, "fmi3GetNumberOfEventIndicators", NO_ME); }
FMI3_Export fmi3Status fmi3GetNumberOfContinuousStates(fmi3Instance c, size_t *n)
{ (void)n; return refuse(c, "fmi3GetNumberOfContinuousStates", NO_ME); }

/* ---------------------------------------------------------------- co-simulation */
FMI3_Export fmi3Status fmi3EnterStepMode(fmi3Instance c)
{ return refuse(c, "fmi3EnterStepMode", "the FMU enters step mode at fmi3ExitInitializationMode (no event mode)"); }

FMI3_Export fmi3Status fmi3GetOutputDerivatives(fmi3Instance c, const fmi3ValueReference vr[],
    size_t n, const fmi3Int32 orders[], fmi3Float64 v[], size_t nv)
{
    (void)vr; (void)n; (void)orders; (void)v; (void)nv;
    return refuse(c, "fmi3GetOutputDerivatives", "output derivatives are not provided "
                  "(maxOutputDerivativeOrder=0)");
}

FMI3_Export fmi3Status fmi3DoStep(fmi3Instance c, fmi3Float64 t, fmi3Float64 h,
                                  fmi3Boolean no_prior, fmi3Boolean *event_needed,
                                  fmi3Boolean *terminate, fmi3Boolean *early_return,
                                  fmi3Float64 *last_successful)
{
    (void)no_prior;
    Instance *inst = enter(c, MASK_DoStep, "fmi3DoStep");
    if (!inst) return fmi3Error;
    if (!event_needed || !terminate || !early_return || !last_successful)
        return refuse(c, "fmi3DoStep", "NULL argument");
    int status = core_do_step(&inst->core, t, h);
    if (status <= LOG_WARNING) inst->time = t + h;
    *event_needed = false;
    *terminate = false;
    *early_return = false;
    *last_successful = inst->time;
    return settle(inst, status, Error);
}

FMI3_Export fmi3Status fmi3ActivateModelPartition(fmi3Instance c, fmi3ValueReference clock,
                                                  fmi3Float64 time)
{
    (void)clock; (void)time;
    return refuse(c, "fmi3ActivateModelPartition", "this FMU supports co-simulation only");
}
