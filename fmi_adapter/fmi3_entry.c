/*
 * The FMI 3.0 entry points of the project's FMUs (binaries/x86_64-linux): the standard's
 * signatures mapped onto the version-neutral core (fmu_core.c), in front of pythonfmu3's
 * own binary (pythonfmu-export.so, beside this file). What only FMI 3.0 needs is here:
 * the start time passed on (pythonfmu3 drops it), the independent variable (time) served
 * from the core's clock, a NULL logger accepted (pythonfmu3 calls it unchecked), every
 * doStep output written, and each function of the standard that pythonfmu3 lacks or
 * implements by aborting the host answered with a refusal.
 */
#define _GNU_SOURCE
#include <stdio.h>
#include <stdlib.h>

#include "fmi3Functions.h"
#include "fmu_core.h"

_Static_assert(fmi3OK == (int)STATUS_OK && fmi3Warning == (int)STATUS_WARNING && fmi3Discard == (int)STATUS_DISCARD &&
                   fmi3Error == (int)STATUS_ERROR && fmi3Fatal == (int)STATUS_FATAL,
               "fmi3Status and the core's Status have the same values");

/* FMI 3.0's state machine: values are read once initialisation has started, and set before
 * the FMU terminates. */
const int GET_MODES = IN(MODE_INITIALIZATION) | IN(MODE_STEP) | IN(MODE_TERMINATED);
const int SET_MODES = IN(MODE_INSTANTIATED) | IN(MODE_INITIALIZATION) | IN(MODE_STEP);

/* ---- pythonfmu3's binary --------------------------------------------------------------- */

#define FMI3_FORWARDED(X)                                                                                              \
    X(fmi3InstantiateCoSimulation) X(fmi3FreeInstance) X(fmi3SetDebugLogging) X(fmi3EnterInitializationMode)          \
    X(fmi3ExitInitializationMode) X(fmi3Terminate) X(fmi3Reset) X(fmi3GetFloat64) X(fmi3GetInt32) X(fmi3GetBoolean)    \
    X(fmi3GetString) X(fmi3SetFloat64) X(fmi3SetInt32) X(fmi3SetBoolean) X(fmi3SetString) X(fmi3GetFMUState)           \
    X(fmi3SetFMUState) X(fmi3FreeFMUState) X(fmi3SerializedFMUStateSize) X(fmi3SerializeFMUState)                      \
    X(fmi3DeserializeFMUState) X(fmi3DoStep)

LIBRARY_FUNCTIONS(FMI3_FORWARDED)

void library_free_instance(Instance *inst) { real.fmi3FreeInstance(inst->inner); }
Status library_exit_initialization(Instance *inst) { return (Status)real.fmi3ExitInitializationMode(inst->inner); }
Status library_terminate(Instance *inst) { return (Status)real.fmi3Terminate(inst->inner); }
Status library_reset(Instance *inst) { return (Status)real.fmi3Reset(inst->inner); }
Status library_do_step(Instance *inst, double t, double h) {
    fmi3Boolean event = fmi3False, stop = fmi3False, early = fmi3False;
    fmi3Float64 last = t;
    return (Status)real.fmi3DoStep(inst->inner, t, h, fmi3False, &event, &stop, &early, &last);
}
/* pythonfmu3 sends the slave's queued messages after every call it forwards */
Status library_flush_log(Instance *inst) {
    fmi3ValueReference no_reference = 0;
    fmi3Float64 no_value = 0.0;
    return (Status)real.fmi3GetFloat64(inst->inner, &no_reference, 0, &no_value, 0);
}
Status library_get_state(Instance *inst, void **state) { return (Status)real.fmi3GetFMUState(inst->inner, state); }
Status library_set_state(Instance *inst, void *state) { return (Status)real.fmi3SetFMUState(inst->inner, state); }
Status library_free_state(Instance *inst, void **state) { return (Status)real.fmi3FreeFMUState(inst->inner, state); }
Status library_state_size(Instance *inst, void *state, size_t *size) {
    return (Status)real.fmi3SerializedFMUStateSize(inst->inner, state, size);
}
Status library_serialize_state(Instance *inst, void *state, unsigned char *bytes, size_t size) {
    return (Status)real.fmi3SerializeFMUState(inst->inner, state, bytes, size);
}
Status library_deserialize_state(Instance *inst, const unsigned char *bytes, size_t size, void **state) {
    return (Status)real.fmi3DeserializeFMUState(inst->inner, bytes, size, state);
}

/* ---- logging ----------------------------------------------------------------------------- */

typedef struct {
    fmi3InstanceEnvironment environment;
    fmi3LogMessageCallback logger; /* the host's, or NULL */
} Host;

void host_log(const Instance *inst, Status status, const char *category, const char *text) {
    const Host *host = inst->host;
    if (host->logger && text) host->logger(host->environment, (fmi3Status)status, category, text); /* text, no format */
}

static void inner_logger(fmi3InstanceEnvironment env, fmi3Status status, fmi3String category, fmi3String message) {
    host_log((const Instance *)env, (Status)status, category && *category ? category : "logAll", message);
}

/* ---- instances ------------------------------------------------------------------------- */

const char *fmi3GetVersion(void) { return fmi3Version; }

/* Why an instance cannot be made, or "" if it can (the library's instance then made). */
static void instantiate(Instance *inst, fmi3String token, fmi3String path, fmi3Boolean visible, fmi3Boolean logging_on,
                        size_t n_intermediate, char *error, size_t size) {
    char resources[4096];
    if (!token_matches(token, error, size)) return;
    if (n_intermediate > 0) {
        snprintf(error, size, "this FMU provides no intermediate updates (%zu variables asked for)", n_intermediate);
        return;
    }
    if (!resource_path(path, resources, sizeof resources, 1) || !is_folder(resources)) {
        snprintf(error, size, "resource path %s names no folder", path ? path : "(null)");
        return;
    }
    if (!start_runtime(resources, error, size)) return;
    creation_begin(inst);
    /* our logger, always: pythonfmu3 calls it without checking it is there */
    inst->inner = real.fmi3InstantiateCoSimulation(inst->name, token, resources, visible, logging_on, fmi3False,
                                                   fmi3False, NULL, 0, inst, inner_logger, NULL);
    creation_end();
    if (!inst->inner) snprintf(error, size, "the Python slave could not be created");
    else if (!inst->attached || !inst->step || !inst->setup)
        snprintf(error, size, "the Python slave did not attach to this binary (another build's?)");
}

fmi3Instance fmi3InstantiateCoSimulation(fmi3String instanceName, fmi3String instantiationToken,
                                         fmi3String resourcePath, fmi3Boolean visible, fmi3Boolean loggingOn,
                                         fmi3Boolean eventModeUsed, fmi3Boolean earlyReturnAllowed,
                                         const fmi3ValueReference requiredIntermediateVariables[],
                                         size_t nRequiredIntermediateVariables,
                                         fmi3InstanceEnvironment instanceEnvironment,
                                         fmi3LogMessageCallback logMessage,
                                         fmi3IntermediateUpdateCallback intermediateUpdate) {
    (void)eventModeUsed, (void)earlyReturnAllowed, (void)requiredIntermediateVariables, (void)intermediateUpdate;
    Host *host = calloc(1, sizeof *host);
    if (host) *host = (Host){instanceEnvironment, logMessage};
    Instance *inst = instance_new(instanceName, host);
    if (!inst) return NULL;
    char error[6000] = "";
    instantiate(inst, instantiationToken, resourcePath, visible, loggingOn, nRequiredIntermediateVariables, error,
                sizeof error);
    if (error[0]) {
        refuse(inst, "fmi3InstantiateCoSimulation", "%s", error);
        instance_free(inst);
        return NULL;
    }
    return inst;
}

void fmi3FreeInstance(fmi3Instance c) {
    if (c) instance_free(c);
}

/* ---- the calling sequence ---------------------------------------------------------------- */

fmi3Status fmi3SetDebugLogging(fmi3Instance c, fmi3Boolean loggingOn, size_t n, const fmi3String categories[]) {
    INSTANCE(c, fmi3Error);
    if (n > 0 && !categories) return (fmi3Status)refuse(inst, "fmi3SetDebugLogging", "NULL categories for %zu", n);
    return (fmi3Status)FORWARD(inst, real.fmi3SetDebugLogging(inst->inner, loggingOn, n, categories));
}

fmi3Status fmi3EnterInitializationMode(fmi3Instance c, fmi3Boolean toleranceDefined, fmi3Float64 tolerance,
                                       fmi3Float64 startTime, fmi3Boolean stopTimeDefined, fmi3Float64 stopTime) {
    INSTANCE(c, fmi3Error);
    const char *call = "fmi3EnterInitializationMode";
    if (!allowed(inst, call, IN(MODE_INSTANTIATED))) return fmi3Error;
    if (check_experiment(inst, call, startTime, stopTimeDefined, stopTime) != STATUS_OK) return fmi3Error;
    if (!pass_start_time(inst, startTime))
        return (fmi3Status)refuse(inst, call, "the slave refused the start time %g", startTime);
    Status status = FORWARD(inst, real.fmi3EnterInitializationMode(inst->inner, toleranceDefined, tolerance,
                                                                   startTime, stopTimeDefined, stopTime));
    if (status <= STATUS_WARNING) inst->time = startTime;
    return (fmi3Status)then_mode(inst, status, MODE_INITIALIZATION);
}

fmi3Status fmi3ExitInitializationMode(fmi3Instance c) {
    INSTANCE(c, fmi3Error);
    return (fmi3Status)exit_initialization(inst, "fmi3ExitInitializationMode");
}

fmi3Status fmi3DoStep(fmi3Instance c, fmi3Float64 currentCommunicationPoint, fmi3Float64 communicationStepSize,
                      fmi3Boolean noSetFMUStatePriorToCurrentPoint, fmi3Boolean *eventHandlingNeeded,
                      fmi3Boolean *terminateSimulation, fmi3Boolean *earlyReturn, fmi3Float64 *lastSuccessfulTime) {
    INSTANCE(c, fmi3Error);
    (void)noSetFMUStatePriorToCurrentPoint;
    /* every output written, whatever the outcome: no events, never early, never a request to stop */
    if (eventHandlingNeeded) *eventHandlingNeeded = fmi3False;
    if (terminateSimulation) *terminateSimulation = fmi3False;
    if (earlyReturn) *earlyReturn = fmi3False;
    fmi3Status status = (fmi3Status)do_step(inst, "fmi3DoStep", currentCommunicationPoint, communicationStepSize);
    if (lastSuccessfulTime) *lastSuccessfulTime = inst->time;
    return status;
}

fmi3Status fmi3Terminate(fmi3Instance c) {
    INSTANCE(c, fmi3Error);
    return (fmi3Status)terminate(inst, "fmi3Terminate");
}

fmi3Status fmi3Reset(fmi3Instance c) {
    INSTANCE(c, fmi3Error);
    return (fmi3Status)reset(inst, "fmi3Reset", 1);
}

/* ---- get and set: the block serves ports after initialisation; the rest goes to Python --- */

#define GETTER(function, Kind, TYPE, C_TYPE, FROM_DOUBLE)                                                              \
    fmi3Status function(fmi3Instance c, const fmi3ValueReference vr[], size_t n, C_TYPE value[], size_t nv) {          \
        INSTANCE(c, fmi3Error);                                                                                        \
        int first = 0;                                                                                                 \
        Access how = access_values(inst, "fmi3Get" #Kind, TYPE, 0, vr, n, value, nv, &first);                          \
        if (how == ACCESS_REFUSED) return fmi3Error;                                                                   \
        if (how == ACCESS_LIBRARY) return (fmi3Status)FORWARD(inst, real.fmi3Get##Kind(inst->inner, vr, n, value, nv)); \
        GET_FROM_BLOCK(inst, how, first, vr, n, nv, value, FROM_DOUBLE);                                               \
        return fmi3OK;                                                                                                 \
    }
#define AS_REAL(x) (x)
#define AS_INTEGER(x) ((fmi3Int32)(x))
#define AS_BOOLEAN(x) ((x) != 0.0 ? fmi3True : fmi3False)
static GETTER(get_float64, Float64, TYPE_REAL, fmi3Float64, AS_REAL)
GETTER(fmi3GetInt32, Int32, TYPE_INTEGER, fmi3Int32, AS_INTEGER)
GETTER(fmi3GetBoolean, Boolean, TYPE_BOOLEAN, fmi3Boolean, AS_BOOLEAN)

/* The independent variable (time) is the time the core keeps; the others as above. */
fmi3Status fmi3GetFloat64(fmi3Instance c, const fmi3ValueReference vr[], size_t n, fmi3Float64 value[], size_t nv) {
    INSTANCE(c, fmi3Error);
    int has_time = 0;
    for (size_t i = 0; i < n && vr; i++)
        has_time |= vr[i] < N_VARIABLES && VARIABLES[vr[i]].causality == CAUSALITY_INDEPENDENT;
    if (!has_time) return get_float64(c, vr, n, value, nv);
    if (!check_access(inst, "fmi3GetFloat64", TYPE_REAL, 0, vr, n, value, nv)) return fmi3Error;
    fmi3Status worst = fmi3OK;
    for (size_t i = 0, k = 0; i < n; k += (size_t)VARIABLES[vr[i]].size, i++) {
        if (VARIABLES[vr[i]].causality == CAUSALITY_INDEPENDENT) {
            value[k] = inst->time;
            continue;
        }
        fmi3Status status = get_float64(c, &vr[i], 1, value + k, (size_t)VARIABLES[vr[i]].size);
        if (status > worst) worst = status;
    }
    return worst;
}

fmi3Status fmi3GetString(fmi3Instance c, const fmi3ValueReference vr[], size_t n, fmi3String value[], size_t nv) {
    INSTANCE(c, fmi3Error);
    if (!check_access(inst, "fmi3GetString", TYPE_STRING, 0, vr, n, value, nv)) return fmi3Error;
    return (fmi3Status)FORWARD(inst, real.fmi3GetString(inst->inner, vr, n, value, nv));
}

fmi3Status fmi3SetFloat64(fmi3Instance c, const fmi3ValueReference vr[], size_t n, const fmi3Float64 value[],
                          size_t nv) {
    INSTANCE(c, fmi3Error);
    int first = 0;
    Access how = access_values(inst, "fmi3SetFloat64", TYPE_REAL, 1, vr, n, value, nv, &first);
    if (how == ACCESS_REFUSED) return fmi3Error;
    if (how == ACCESS_LIBRARY) return (fmi3Status)FORWARD(inst, real.fmi3SetFloat64(inst->inner, vr, n, value, nv));
    set_into_block(inst, how, first, vr, n, value, nv);
    return fmi3OK;
}

#define SETTER(Kind, TYPE, C_TYPE)                                                                                     \
    fmi3Status fmi3Set##Kind(fmi3Instance c, const fmi3ValueReference vr[], size_t n, const C_TYPE value[],            \
                             size_t nv) {                                                                              \
        INSTANCE(c, fmi3Error);                                                                                        \
        if (!check_access(inst, "fmi3Set" #Kind, TYPE, 1, vr, n, value, nv)) return fmi3Error;                         \
        return (fmi3Status)FORWARD(inst, real.fmi3Set##Kind(inst->inner, vr, n, value, nv));                           \
    }
SETTER(Int32, TYPE_INTEGER, fmi3Int32)
SETTER(Boolean, TYPE_BOOLEAN, fmi3Boolean)
SETTER(String, TYPE_STRING, fmi3String)

/* The types this FMU has no variable of: a call naming no variable is fine; any value
 * reference is refused, naming the variable's real type (pythonfmu3 would abort). */
#define NO_VARIABLES(Kind, C_TYPE)                                                                                     \
    fmi3Status fmi3Get##Kind(fmi3Instance c, const fmi3ValueReference vr[], size_t n, C_TYPE value[], size_t nv) {     \
        INSTANCE(c, fmi3Error);                                                                                        \
        return check_access(inst, "fmi3Get" #Kind, -1, 0, vr, n, value, nv) ? fmi3OK : fmi3Error;                      \
    }                                                                                                                  \
    fmi3Status fmi3Set##Kind(fmi3Instance c, const fmi3ValueReference vr[], size_t n, const C_TYPE value[],            \
                             size_t nv) {                                                                              \
        INSTANCE(c, fmi3Error);                                                                                        \
        return check_access(inst, "fmi3Set" #Kind, -1, 1, vr, n, value, nv) ? fmi3OK : fmi3Error;                      \
    }
NO_VARIABLES(Float32, fmi3Float32)
NO_VARIABLES(Int8, fmi3Int8)
NO_VARIABLES(UInt8, fmi3UInt8)
NO_VARIABLES(Int16, fmi3Int16)
NO_VARIABLES(UInt16, fmi3UInt16)
NO_VARIABLES(UInt32, fmi3UInt32)
NO_VARIABLES(Int64, fmi3Int64)
NO_VARIABLES(UInt64, fmi3UInt64)

fmi3Status fmi3GetBinary(fmi3Instance c, const fmi3ValueReference vr[], size_t n, size_t sizes[], fmi3Binary value[],
                         size_t nv) {
    INSTANCE(c, fmi3Error);
    (void)sizes;
    return check_access(inst, "fmi3GetBinary", -1, 0, vr, n, value, nv) ? fmi3OK : fmi3Error;
}
fmi3Status fmi3SetBinary(fmi3Instance c, const fmi3ValueReference vr[], size_t n, const size_t sizes[],
                         const fmi3Binary value[], size_t nv) {
    INSTANCE(c, fmi3Error);
    (void)sizes;
    return check_access(inst, "fmi3SetBinary", -1, 1, vr, n, value, nv) ? fmi3OK : fmi3Error;
}
fmi3Status fmi3GetClock(fmi3Instance c, const fmi3ValueReference vr[], size_t n, fmi3Clock value[]) {
    INSTANCE(c, fmi3Error);
    return check_access(inst, "fmi3GetClock", -1, 0, vr, n, value, n) ? fmi3OK : fmi3Error;
}
fmi3Status fmi3SetClock(fmi3Instance c, const fmi3ValueReference vr[], size_t n, const fmi3Clock value[]) {
    INSTANCE(c, fmi3Error);
    return check_access(inst, "fmi3SetClock", -1, 1, vr, n, value, n) ? fmi3OK : fmi3Error;
}

/* ---- FMU states -------------------------------------------------------------------------- */

fmi3Status fmi3GetFMUState(fmi3Instance c, fmi3FMUState *state) {
    INSTANCE(c, fmi3Error);
    return (fmi3Status)state_get(inst, "fmi3GetFMUState", state);
}
fmi3Status fmi3SetFMUState(fmi3Instance c, fmi3FMUState state) {
    INSTANCE(c, fmi3Error);
    return (fmi3Status)state_set(inst, "fmi3SetFMUState", state);
}
fmi3Status fmi3FreeFMUState(fmi3Instance c, fmi3FMUState *state) {
    INSTANCE(c, fmi3Error);
    return (fmi3Status)state_free(inst, "fmi3FreeFMUState", state);
}
fmi3Status fmi3SerializedFMUStateSize(fmi3Instance c, fmi3FMUState state, size_t *size) {
    INSTANCE(c, fmi3Error);
    return (fmi3Status)state_size(inst, "fmi3SerializedFMUStateSize", state, size);
}
fmi3Status fmi3SerializeFMUState(fmi3Instance c, fmi3FMUState state, fmi3Byte bytes[], size_t size) {
    INSTANCE(c, fmi3Error);
    return (fmi3Status)state_serialize(inst, "fmi3SerializeFMUState", state, bytes, size);
}
fmi3Status fmi3DeserializeFMUState(fmi3Instance c, const fmi3Byte bytes[], size_t size, fmi3FMUState *state) {
    INSTANCE(c, fmi3Error);
    return (fmi3Status)state_deserialize(inst, "fmi3DeserializeFMUState", bytes, size, state);
}

/* ---- what this FMU does not offer (its capability flags say so) ------------------------------ */

static fmi3Status not_offered(fmi3Instance c, const char *call, const char *why) {
    INSTANCE(c, fmi3Error);
    return (fmi3Status)unsupported(inst, call, why);
}
#define CO_SIMULATION_ONLY "it is a co-simulation FMU without event mode (its capability flags say so)"
#define NO_DERIVATIVES "it provides no derivatives (its capability flags say so)"
#define NO_CLOCKS "it has no clocks"
#define NO_STRUCTURE "it has no structural parameters"

fmi3Instance fmi3InstantiateModelExchange(fmi3String instanceName, fmi3String instantiationToken,
                                          fmi3String resourcePath, fmi3Boolean visible, fmi3Boolean loggingOn,
                                          fmi3InstanceEnvironment instanceEnvironment,
                                          fmi3LogMessageCallback logMessage) {
    (void)instanceName, (void)instantiationToken, (void)resourcePath, (void)visible, (void)loggingOn;
    if (logMessage)
        logMessage(instanceEnvironment, fmi3Error, "logStatusError",
                   "fmi3InstantiateModelExchange: this FMU supports co-simulation only");
    return NULL;
}

fmi3Instance fmi3InstantiateScheduledExecution(fmi3String instanceName, fmi3String instantiationToken,
                                               fmi3String resourcePath, fmi3Boolean visible, fmi3Boolean loggingOn,
                                               fmi3InstanceEnvironment instanceEnvironment,
                                               fmi3LogMessageCallback logMessage, fmi3ClockUpdateCallback clockUpdate,
                                               fmi3LockPreemptionCallback lockPreemption,
                                               fmi3UnlockPreemptionCallback unlockPreemption) {
    (void)instanceName, (void)instantiationToken, (void)resourcePath, (void)visible, (void)loggingOn;
    (void)clockUpdate, (void)lockPreemption, (void)unlockPreemption;
    if (logMessage)
        logMessage(instanceEnvironment, fmi3Error, "logStatusError",
                   "fmi3InstantiateScheduledExecution: this FMU supports co-simulation only");
    return NULL;
}

fmi3Status fmi3GetNumberOfVariableDependencies(fmi3Instance c, fmi3ValueReference vr, size_t *n) {
    (void)vr, (void)n;
    return not_offered(c, "fmi3GetNumberOfVariableDependencies", "its dependencies are in its model description");
}
fmi3Status fmi3GetVariableDependencies(fmi3Instance c, fmi3ValueReference dependent, size_t elementIndices[],
                                       fmi3ValueReference independents[], size_t independentIndices[],
                                       fmi3DependencyKind kinds[], size_t n) {
    (void)dependent, (void)elementIndices, (void)independents, (void)independentIndices, (void)kinds, (void)n;
    return not_offered(c, "fmi3GetVariableDependencies", "its dependencies are in its model description");
}
fmi3Status fmi3GetDirectionalDerivative(fmi3Instance c, const fmi3ValueReference u[], size_t nu,
                                        const fmi3ValueReference k[], size_t nk, const fmi3Float64 seed[],
                                        size_t ns, fmi3Float64 sensitivity[], size_t nsens) {
    (void)u, (void)nu, (void)k, (void)nk, (void)seed, (void)ns, (void)sensitivity, (void)nsens;
    return not_offered(c, "fmi3GetDirectionalDerivative", NO_DERIVATIVES);
}
fmi3Status fmi3GetAdjointDerivative(fmi3Instance c, const fmi3ValueReference u[], size_t nu,
                                    const fmi3ValueReference k[], size_t nk, const fmi3Float64 seed[], size_t ns,
                                    fmi3Float64 sensitivity[], size_t nsens) {
    (void)u, (void)nu, (void)k, (void)nk, (void)seed, (void)ns, (void)sensitivity, (void)nsens;
    return not_offered(c, "fmi3GetAdjointDerivative", NO_DERIVATIVES);
}
fmi3Status fmi3GetOutputDerivatives(fmi3Instance c, const fmi3ValueReference vr[], size_t n,
                                    const fmi3Int32 orders[], fmi3Float64 values[], size_t nv) {
    (void)vr, (void)n, (void)orders, (void)values, (void)nv;
    return not_offered(c, "fmi3GetOutputDerivatives", NO_DERIVATIVES);
}
fmi3Status fmi3EnterConfigurationMode(fmi3Instance c) {
    return not_offered(c, "fmi3EnterConfigurationMode", NO_STRUCTURE);
}
fmi3Status fmi3ExitConfigurationMode(fmi3Instance c) {
    return not_offered(c, "fmi3ExitConfigurationMode", NO_STRUCTURE);
}
fmi3Status fmi3GetIntervalDecimal(fmi3Instance c, const fmi3ValueReference vr[], size_t n, fmi3Float64 intervals[],
                                  fmi3IntervalQualifier qualifiers[]) {
    (void)vr, (void)n, (void)intervals, (void)qualifiers;
    return not_offered(c, "fmi3GetIntervalDecimal", NO_CLOCKS);
}
fmi3Status fmi3GetIntervalFraction(fmi3Instance c, const fmi3ValueReference vr[], size_t n, fmi3UInt64 counters[],
                                   fmi3UInt64 resolutions[], fmi3IntervalQualifier qualifiers[]) {
    (void)vr, (void)n, (void)counters, (void)resolutions, (void)qualifiers;
    return not_offered(c, "fmi3GetIntervalFraction", NO_CLOCKS);
}
fmi3Status fmi3GetShiftDecimal(fmi3Instance c, const fmi3ValueReference vr[], size_t n, fmi3Float64 shifts[]) {
    (void)vr, (void)n, (void)shifts;
    return not_offered(c, "fmi3GetShiftDecimal", NO_CLOCKS);
}
fmi3Status fmi3GetShiftFraction(fmi3Instance c, const fmi3ValueReference vr[], size_t n, fmi3UInt64 counters[],
                                fmi3UInt64 resolutions[]) {
    (void)vr, (void)n, (void)counters, (void)resolutions;
    return not_offered(c, "fmi3GetShiftFraction", NO_CLOCKS);
}
fmi3Status fmi3SetIntervalDecimal(fmi3Instance c, const fmi3ValueReference vr[], size_t n,
                                  const fmi3Float64 intervals[]) {
    (void)vr, (void)n, (void)intervals;
    return not_offered(c, "fmi3SetIntervalDecimal", NO_CLOCKS);
}
fmi3Status fmi3SetIntervalFraction(fmi3Instance c, const fmi3ValueReference vr[], size_t n,
                                   const fmi3UInt64 counters[], const fmi3UInt64 resolutions[]) {
    (void)vr, (void)n, (void)counters, (void)resolutions;
    return not_offered(c, "fmi3SetIntervalFraction", NO_CLOCKS);
}
fmi3Status fmi3SetShiftDecimal(fmi3Instance c, const fmi3ValueReference vr[], size_t n, const fmi3Float64 shifts[]) {
    (void)vr, (void)n, (void)shifts;
    return not_offered(c, "fmi3SetShiftDecimal", NO_CLOCKS);
}
fmi3Status fmi3SetShiftFraction(fmi3Instance c, const fmi3ValueReference vr[], size_t n, const fmi3UInt64 counters[],
                                const fmi3UInt64 resolutions[]) {
    (void)vr, (void)n, (void)counters, (void)resolutions;
    return not_offered(c, "fmi3SetShiftFraction", NO_CLOCKS);
}
fmi3Status fmi3EvaluateDiscreteStates(fmi3Instance c) {
    return not_offered(c, "fmi3EvaluateDiscreteStates", CO_SIMULATION_ONLY);
}
fmi3Status fmi3UpdateDiscreteStates(fmi3Instance c, fmi3Boolean *discreteStatesNeedUpdate,
                                    fmi3Boolean *terminateSimulation, fmi3Boolean *nominalsChanged,
                                    fmi3Boolean *valuesChanged, fmi3Boolean *nextEventTimeDefined,
                                    fmi3Float64 *nextEventTime) {
    (void)discreteStatesNeedUpdate, (void)terminateSimulation, (void)nominalsChanged, (void)valuesChanged;
    (void)nextEventTimeDefined, (void)nextEventTime;
    return not_offered(c, "fmi3UpdateDiscreteStates", CO_SIMULATION_ONLY);
}
fmi3Status fmi3EnterEventMode(fmi3Instance c) { return not_offered(c, "fmi3EnterEventMode", CO_SIMULATION_ONLY); }
fmi3Status fmi3EnterStepMode(fmi3Instance c) { return not_offered(c, "fmi3EnterStepMode", CO_SIMULATION_ONLY); }
fmi3Status fmi3EnterContinuousTimeMode(fmi3Instance c) {
    return not_offered(c, "fmi3EnterContinuousTimeMode", CO_SIMULATION_ONLY);
}
fmi3Status fmi3CompletedIntegratorStep(fmi3Instance c, fmi3Boolean noSetFMUStatePriorToCurrentPoint,
                                       fmi3Boolean *enterEventMode, fmi3Boolean *terminateSimulation) {
    (void)noSetFMUStatePriorToCurrentPoint, (void)enterEventMode, (void)terminateSimulation;
    return not_offered(c, "fmi3CompletedIntegratorStep", CO_SIMULATION_ONLY);
}
fmi3Status fmi3SetTime(fmi3Instance c, fmi3Float64 time) {
    (void)time;
    return not_offered(c, "fmi3SetTime", CO_SIMULATION_ONLY);
}
fmi3Status fmi3SetContinuousStates(fmi3Instance c, const fmi3Float64 x[], size_t n) {
    (void)x, (void)n;
    return not_offered(c, "fmi3SetContinuousStates", CO_SIMULATION_ONLY);
}
fmi3Status fmi3GetContinuousStateDerivatives(fmi3Instance c, fmi3Float64 d[], size_t n) {
    (void)d, (void)n;
    return not_offered(c, "fmi3GetContinuousStateDerivatives", CO_SIMULATION_ONLY);
}
fmi3Status fmi3GetEventIndicators(fmi3Instance c, fmi3Float64 e[], size_t n) {
    (void)e, (void)n;
    return not_offered(c, "fmi3GetEventIndicators", CO_SIMULATION_ONLY);
}
fmi3Status fmi3GetContinuousStates(fmi3Instance c, fmi3Float64 x[], size_t n) {
    (void)x, (void)n;
    return not_offered(c, "fmi3GetContinuousStates", CO_SIMULATION_ONLY);
}
fmi3Status fmi3GetNominalsOfContinuousStates(fmi3Instance c, fmi3Float64 x[], size_t n) {
    (void)x, (void)n;
    return not_offered(c, "fmi3GetNominalsOfContinuousStates", CO_SIMULATION_ONLY);
}
fmi3Status fmi3GetNumberOfEventIndicators(fmi3Instance c, size_t *n) {
    (void)n;
    return not_offered(c, "fmi3GetNumberOfEventIndicators", CO_SIMULATION_ONLY);
}
fmi3Status fmi3GetNumberOfContinuousStates(fmi3Instance c, size_t *n) {
    (void)n;
    return not_offered(c, "fmi3GetNumberOfContinuousStates", CO_SIMULATION_ONLY);
}
fmi3Status fmi3ActivateModelPartition(fmi3Instance c, fmi3ValueReference clock, fmi3Float64 time) {
    (void)clock, (void)time;
    return not_offered(c, "fmi3ActivateModelPartition", NO_CLOCKS);
}
