/*
 * The FMI 2.0 entry points of the project's FMUs (binaries/linux64): the standard's
 * signatures mapped onto the version-neutral core (fmu_core.c), in front of pythonfmu's
 * own binary (pythonfmu-export.so, beside this file). What only FMI 2.0 needs is here:
 * log messages are printf formats (FMI 2.0 section 2.1.5), and pythonfmu passes the
 * slave's text as that format, so every message gets its '%' escaped.
 */
#define _GNU_SOURCE
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"
#include "fmu_core.h"

_Static_assert(fmi2OK == (int)STATUS_OK && fmi2Warning == (int)STATUS_WARNING && fmi2Discard == (int)STATUS_DISCARD &&
                   fmi2Error == (int)STATUS_ERROR && fmi2Fatal == (int)STATUS_FATAL,
               "fmi2Status and the core's Status have the same values");

const int GET_MODES = ANY_MODE, SET_MODES = ANY_MODE; /* the core refuses what the variable table forbids */

/* ---- pythonfmu's binary ---------------------------------------------------------------- */

#define FMI2_FORWARDED(X)                                                                                              \
    X(fmi2SetDebugLogging) X(fmi2Instantiate) X(fmi2FreeInstance) X(fmi2SetupExperiment)                               \
    X(fmi2EnterInitializationMode) X(fmi2ExitInitializationMode) X(fmi2Terminate) X(fmi2Reset) X(fmi2GetReal)          \
    X(fmi2GetInteger) X(fmi2GetBoolean) X(fmi2GetString) X(fmi2SetReal) X(fmi2SetInteger) X(fmi2SetBoolean)            \
    X(fmi2SetString) X(fmi2GetFMUstate) X(fmi2SetFMUstate) X(fmi2FreeFMUstate) X(fmi2SerializedFMUstateSize)           \
    X(fmi2SerializeFMUstate) X(fmi2DeSerializeFMUstate) X(fmi2DoStep)

LIBRARY_FUNCTIONS(FMI2_FORWARDED)

void library_free_instance(Instance *inst) { real.fmi2FreeInstance(inst->inner); }
Status library_exit_initialization(Instance *inst) { return (Status)real.fmi2ExitInitializationMode(inst->inner); }
Status library_terminate(Instance *inst) { return (Status)real.fmi2Terminate(inst->inner); }
Status library_reset(Instance *inst) { return (Status)real.fmi2Reset(inst->inner); }
Status library_do_step(Instance *inst, double t, double h) {
    return (Status)real.fmi2DoStep(inst->inner, t, h, fmi2False);
}
/* pythonfmu sends the slave's queued messages after every call it forwards: a get of no
 * variables is the cheapest one */
Status library_flush_log(Instance *inst) {
    fmi2ValueReference no_reference = 0;
    fmi2Real no_value = 0.0;
    return (Status)real.fmi2GetReal(inst->inner, &no_reference, 0, &no_value);
}
Status library_get_state(Instance *inst, void **state) { return (Status)real.fmi2GetFMUstate(inst->inner, state); }
Status library_set_state(Instance *inst, void *state) { return (Status)real.fmi2SetFMUstate(inst->inner, state); }
Status library_free_state(Instance *inst, void **state) { return (Status)real.fmi2FreeFMUstate(inst->inner, state); }
Status library_state_size(Instance *inst, void *state, size_t *size) {
    return (Status)real.fmi2SerializedFMUstateSize(inst->inner, state, size);
}
Status library_serialize_state(Instance *inst, void *state, unsigned char *bytes, size_t size) {
    return (Status)real.fmi2SerializeFMUstate(inst->inner, state, (fmi2Byte *)bytes, size);
}
Status library_deserialize_state(Instance *inst, const unsigned char *bytes, size_t size, void **state) {
    return (Status)real.fmi2DeSerializeFMUstate(inst->inner, (const fmi2Byte *)bytes, size, state);
}

/* ---- logging ----------------------------------------------------------------------------- */

typedef struct {
    fmi2CallbackFunctions host;     /* the host's callbacks */
    fmi2CallbackFunctions to_inner; /* ours, given to pythonfmu: its logger escapes '%' */
} Host;

/* Send text to the host's logger as a printf format that prints the text as written. */
void host_log(const Instance *inst, Status status, const char *category, const char *text) {
    const Host *host = inst->host;
    if (!host->host.logger || !text) return;
    size_t n = strlen(text), extra = 0;
    for (size_t i = 0; i < n; i++) extra += text[i] == '%';
    char *escaped = malloc(n + extra + 1);
    if (!escaped) return;
    char *out = escaped;
    for (size_t i = 0; i < n; i++) {
        *out++ = text[i];
        if (text[i] == '%') *out++ = '%';
    }
    *out = '\0';
    host->host.logger(host->host.componentEnvironment, inst->name, (fmi2Status)status, category, escaped);
    free(escaped);
}

static void inner_logger(fmi2ComponentEnvironment env, fmi2String name, fmi2Status status, fmi2String category,
                         fmi2String message, ...) {
    (void)name; /* pythonfmu passes its text with no arguments: it is the message itself */
    host_log((const Instance *)env, (Status)status, category ? category : "logAll", message);
}

/* ---- instances ------------------------------------------------------------------------- */

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }

/* Why an instance cannot be made, or "" if it can (the library's instance then made). */
static void instantiate(Instance *inst, fmi2Type type, fmi2String guid, fmi2String uri, fmi2Boolean visible,
                        fmi2Boolean logging_on, char *error, size_t size) {
    char resources[4096];
    if (type != fmi2CoSimulation) {
        snprintf(error, size, "this FMU supports co-simulation only");
        return;
    }
    if (!token_matches(guid, error, size)) return;
    if (!resource_path(uri, resources, sizeof resources, 0)) {
        snprintf(error, size, "resource location %s is not a file URI", uri ? uri : "(null)");
        return;
    }
    if (!is_folder(resources)) {
        snprintf(error, size, "resource location %s names no folder (decoded: %s)", uri, resources);
        return;
    }
    if (!start_runtime(resources, error, size)) return;
    /* pythonfmu takes the location as a path behind "file://" and decodes nothing: give it
     * the decoded path (percent-encoded UTF-8, a literal %, spaces) */
    char location[4200];
    snprintf(location, sizeof location, "file://%s", resources);
    Host *host = inst->host;
    creation_begin(inst);
    inst->inner = real.fmi2Instantiate(inst->name, type, guid, location, &host->to_inner, visible, logging_on);
    creation_end();
    if (!inst->inner) snprintf(error, size, "the Python slave could not be created");
}

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation, const fmi2CallbackFunctions *functions,
                              fmi2Boolean visible, fmi2Boolean loggingOn) {
    Host *host = calloc(1, sizeof *host);
    if (!functions) return free(host), NULL; /* nowhere to say why */
    if (host) host->host = *functions;
    Instance *inst = instance_new(instanceName, host);
    if (!inst) return NULL;
    host->to_inner = host->host;
    host->to_inner.logger = inner_logger;
    host->to_inner.componentEnvironment = inst;
    char error[6000] = "";
    instantiate(inst, fmuType, fmuGUID, fmuResourceLocation, visible, loggingOn, error, sizeof error);
    if (error[0]) {
        refuse(inst, "fmi2Instantiate", "%s", error);
        instance_free(inst);
        return NULL;
    }
    return inst;
}

void fmi2FreeInstance(fmi2Component c) {
    if (c) instance_free(c);
}

/* ---- the calling sequence ---------------------------------------------------------------- */

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean loggingOn, size_t n, const fmi2String categories[]) {
    INSTANCE(c, fmi2Error);
    return (fmi2Status)FORWARD(inst, real.fmi2SetDebugLogging(inst->inner, loggingOn, n, categories));
}

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean toleranceDefined, fmi2Real tolerance,
                               fmi2Real startTime, fmi2Boolean stopTimeDefined, fmi2Real stopTime) {
    INSTANCE(c, fmi2Error);
    const char *call = "fmi2SetupExperiment";
    if (!allowed(inst, call, IN(MODE_INSTANTIATED))) return fmi2Error;
    if (check_experiment(inst, call, startTime, stopTimeDefined, stopTime) != STATUS_OK) return fmi2Error;
    Status status = FORWARD(inst, real.fmi2SetupExperiment(inst->inner, toleranceDefined, tolerance, startTime,
                                                           stopTimeDefined, stopTime));
    if (status <= STATUS_WARNING) inst->time = startTime;
    return (fmi2Status)status;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c) {
    INSTANCE(c, fmi2Error);
    if (!allowed(inst, "fmi2EnterInitializationMode", IN(MODE_INSTANTIATED))) return fmi2Error;
    return (fmi2Status)then_mode(inst, FORWARD(inst, real.fmi2EnterInitializationMode(inst->inner)),
                                 MODE_INITIALIZATION);
}

fmi2Status fmi2ExitInitializationMode(fmi2Component c) {
    INSTANCE(c, fmi2Error);
    return (fmi2Status)exit_initialization(inst, "fmi2ExitInitializationMode");
}

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real currentCommunicationPoint, fmi2Real communicationStepSize,
                      fmi2Boolean noSetFMUStatePriorToCurrentPoint) {
    INSTANCE(c, fmi2Error);
    (void)noSetFMUStatePriorToCurrentPoint;
    return (fmi2Status)do_step(inst, "fmi2DoStep", currentCommunicationPoint, communicationStepSize);
}

fmi2Status fmi2Terminate(fmi2Component c) {
    INSTANCE(c, fmi2Error);
    return (fmi2Status)terminate(inst, "fmi2Terminate");
}

fmi2Status fmi2Reset(fmi2Component c) {
    INSTANCE(c, fmi2Error);
    return (fmi2Status)reset(inst, "fmi2Reset", 0); /* a slave that did not attach is served by pythonfmu */
}

/* ---- get and set: the block serves ports after initialisation; the rest goes to Python --- */

#define GETTER(Kind, TYPE, C_TYPE, FROM_DOUBLE)                                                                        \
    fmi2Status fmi2Get##Kind(fmi2Component c, const fmi2ValueReference vr[], size_t n, C_TYPE value[]) {               \
        INSTANCE(c, fmi2Error);                                                                                        \
        int first = 0;                                                                                                 \
        Access how = access_values(inst, "fmi2Get" #Kind, TYPE, 0, vr, n, value, n, &first);                           \
        if (how == ACCESS_REFUSED) return fmi2Error;                                                                   \
        if (how == ACCESS_LIBRARY) return (fmi2Status)FORWARD(inst, real.fmi2Get##Kind(inst->inner, vr, n, value));    \
        GET_FROM_BLOCK(inst, how, first, vr, n, n, value, FROM_DOUBLE);                                                \
        return fmi2OK;                                                                                                 \
    }
#define AS_REAL(x) (x)
#define AS_INTEGER(x) ((fmi2Integer)(x))
#define AS_BOOLEAN(x) ((x) != 0.0 ? fmi2True : fmi2False)
GETTER(Real, TYPE_REAL, fmi2Real, AS_REAL)
GETTER(Integer, TYPE_INTEGER, fmi2Integer, AS_INTEGER)
GETTER(Boolean, TYPE_BOOLEAN, fmi2Boolean, AS_BOOLEAN)

fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2String value[]) {
    INSTANCE(c, fmi2Error);
    if (!check_access(inst, "fmi2GetString", TYPE_STRING, 0, vr, n, value, n)) return fmi2Error;
    return (fmi2Status)FORWARD(inst, real.fmi2GetString(inst->inner, vr, n, value));
}

fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Real value[]) {
    INSTANCE(c, fmi2Error);
    int first = 0;
    Access how = access_values(inst, "fmi2SetReal", TYPE_REAL, 1, vr, n, value, n, &first);
    if (how == ACCESS_REFUSED) return fmi2Error;
    if (how == ACCESS_LIBRARY) return (fmi2Status)FORWARD(inst, real.fmi2SetReal(inst->inner, vr, n, value));
    set_into_block(inst, how, first, vr, n, value, n);
    return fmi2OK;
}

#define SETTER(Kind, TYPE, C_TYPE)                                                                                     \
    fmi2Status fmi2Set##Kind(fmi2Component c, const fmi2ValueReference vr[], size_t n, const C_TYPE value[]) {         \
        INSTANCE(c, fmi2Error);                                                                                        \
        if (!check_access(inst, "fmi2Set" #Kind, TYPE, 1, vr, n, value, n)) return fmi2Error;                          \
        return (fmi2Status)FORWARD(inst, real.fmi2Set##Kind(inst->inner, vr, n, value));                               \
    }
SETTER(Integer, TYPE_INTEGER, fmi2Integer)
SETTER(Boolean, TYPE_BOOLEAN, fmi2Boolean)
SETTER(String, TYPE_STRING, fmi2String)

/* ---- FMU states -------------------------------------------------------------------------- */

fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *state) {
    INSTANCE(c, fmi2Error);
    return (fmi2Status)state_get(inst, "fmi2GetFMUstate", state);
}
fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate state) {
    INSTANCE(c, fmi2Error);
    return (fmi2Status)state_set(inst, "fmi2SetFMUstate", state);
}
fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *state) {
    INSTANCE(c, fmi2Error);
    return (fmi2Status)state_free(inst, "fmi2FreeFMUstate", state);
}
fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate state, size_t *size) {
    INSTANCE(c, fmi2Error);
    return (fmi2Status)state_size(inst, "fmi2SerializedFMUstateSize", state, size);
}
fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate state, fmi2Byte bytes[], size_t size) {
    INSTANCE(c, fmi2Error);
    return (fmi2Status)state_serialize(inst, "fmi2SerializeFMUstate", state, (unsigned char *)bytes, size);
}
fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte bytes[], size_t size, fmi2FMUstate *state) {
    INSTANCE(c, fmi2Error);
    return (fmi2Status)state_deserialize(inst, "fmi2DeSerializeFMUstate", (const unsigned char *)bytes, size, state);
}

/* ---- not supported by co-simulation with pythonfmu -------------------------------------- */

#define NOT_OFFERED "its capability flags say so"

static fmi2Status not_offered(fmi2Component c, const char *call) {
    INSTANCE(c, fmi2Error);
    return (fmi2Status)unsupported(inst, call, NOT_OFFERED);
}
fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference vUnknown[], size_t nUnknown,
                                        const fmi2ValueReference vKnown[], size_t nKnown, const fmi2Real dvKnown[],
                                        fmi2Real dvUnknown[]) {
    (void)vUnknown, (void)nUnknown, (void)vKnown, (void)nKnown, (void)dvKnown, (void)dvUnknown;
    return not_offered(c, "fmi2GetDirectionalDerivative");
}
fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                                       const fmi2Integer order[], const fmi2Real value[]) {
    (void)vr, (void)n, (void)order, (void)value;
    return not_offered(c, "fmi2SetRealInputDerivatives");
}
fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                                        const fmi2Integer order[], fmi2Real value[]) {
    (void)vr, (void)n, (void)order, (void)value;
    return not_offered(c, "fmi2GetRealOutputDerivatives");
}
fmi2Status fmi2CancelStep(fmi2Component c) { return not_offered(c, "fmi2CancelStep"); }

/* doStep always completes before it returns, so there is never a pending status. */
fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *v) {
    (void)s, (void)v;
    return not_offered(c, "fmi2GetStatus");
}
fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *v) {
    INSTANCE(c, fmi2Error);
    if (s == fmi2LastSuccessfulTime && v) {
        *v = inst->time;
        return fmi2OK;
    }
    return not_offered(c, "fmi2GetRealStatus");
}
fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer *v) {
    (void)s, (void)v;
    return not_offered(c, "fmi2GetIntegerStatus");
}
fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *v) {
    (void)s, (void)v;
    return not_offered(c, "fmi2GetBooleanStatus");
}
fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *v) {
    (void)s, (void)v;
    return not_offered(c, "fmi2GetStringStatus");
}
