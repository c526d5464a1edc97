/*
 * FMI 2.0 co-simulation binary that forwards every call to pythonfmu's binary
 * (REAL_LIBRARY, next to this one) and reports the slave's own error flag.
 *
 * Why: pythonfmu 0.7 can only return fmi2Discard (do_step returned False) or fmi2Fatal
 * (a Python exception, after which the process is unsafe). The Python slave
 * (fmi_adapter/slave.py) never raises; it logs the reason and sets the Integer
 * variable at value reference STATUS_VR. After the calls that can fail, this shim reads
 * that flag and returns fmi2Error where the slave said so. The hot path is unchanged:
 * the flag is read only when doStep did not return fmi2OK.
 *
 * Built by orchestration/build.py: cc -shared -fPIC -DSTATUS_VR=0 -I<fmpy/c-code>.
 */
#define _GNU_SOURCE
#include <dlfcn.h>
#include <stdio.h>
#include <string.h>

#include "fmi2Functions.h"

#ifndef STATUS_VR
#error "define STATUS_VR, the value reference of the slave's fmi_status variable"
#endif
#ifndef REAL_LIBRARY
#define REAL_LIBRARY "pythonfmu-export.so"
#endif

#define FMI2_CS_FUNCTIONS(X) \
    X(fmi2SetDebugLogging) X(fmi2Instantiate) X(fmi2FreeInstance) X(fmi2SetupExperiment) \
    X(fmi2EnterInitializationMode) X(fmi2ExitInitializationMode) X(fmi2Terminate) X(fmi2Reset) \
    X(fmi2GetReal) X(fmi2GetInteger) X(fmi2GetBoolean) X(fmi2GetString) \
    X(fmi2SetReal) X(fmi2SetInteger) X(fmi2SetBoolean) X(fmi2SetString) \
    X(fmi2GetFMUstate) X(fmi2SetFMUstate) X(fmi2FreeFMUstate) X(fmi2SerializedFMUstateSize) \
    X(fmi2SerializeFMUstate) X(fmi2DeSerializeFMUstate) X(fmi2GetDirectionalDerivative) \
    X(fmi2SetRealInputDerivatives) X(fmi2GetRealOutputDerivatives) X(fmi2DoStep) X(fmi2CancelStep) \
    X(fmi2GetStatus) X(fmi2GetRealStatus) X(fmi2GetIntegerStatus) X(fmi2GetBooleanStatus) \
    X(fmi2GetStringStatus)

static struct {
#define DECLARE(name) name##TYPE *name;
    FMI2_CS_FUNCTIONS(DECLARE)
#undef DECLARE
} real;

static void *real_library = NULL;
static char load_error[1024] = "";

/* Load pythonfmu's binary from this library's own folder (once per process). */
static int load_real_library(void) {
    Dl_info info;
    char path[4096];
    if (real_library) return 1;
    if (!dladdr((void *)&load_real_library, &info) || !info.dli_fname) {
        snprintf(load_error, sizeof load_error, "status shim: cannot find its own path");
        return 0;
    }
    snprintf(path, sizeof path, "%s", info.dli_fname);
    char *slash = strrchr(path, '/');
    if (slash) *(slash + 1) = '\0'; else path[0] = '\0';
    strncat(path, REAL_LIBRARY, sizeof path - strlen(path) - 1);
    void *lib = dlopen(path, RTLD_NOW | RTLD_LOCAL);
    if (!lib) {
        snprintf(load_error, sizeof load_error, "status shim: cannot load %s: %s", path, dlerror());
        return 0;
    }
#define RESOLVE(name) \
    real.name = (name##TYPE *)dlsym(lib, #name); \
    if (!real.name) { \
        snprintf(load_error, sizeof load_error, "status shim: %s lacks %s", path, #name); \
        dlclose(lib); \
        return 0; \
    }
    FMI2_CS_FUNCTIONS(RESOLVE)
#undef RESOLVE
    real_library = lib;
    return 1;
}

/* The worse of the call's own status and the slave's flag (fatal is never read past). */
static fmi2Status with_slave_flag(fmi2Component c, fmi2Status status) {
    const fmi2ValueReference vr = STATUS_VR;
    fmi2Integer flag = fmi2OK;
    if (status >= fmi2Error) return status;
    if (real.fmi2GetInteger(c, &vr, 1, &flag) != fmi2OK) return status;
    return (flag > (fmi2Integer)status && flag <= fmi2Error) ? (fmi2Status)flag : status;
}

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation, const fmi2CallbackFunctions *functions,
                              fmi2Boolean visible, fmi2Boolean loggingOn) {
    if (!load_real_library()) {
        if (functions && functions->logger)
            functions->logger(functions->componentEnvironment, instanceName, fmi2Fatal, "logStatusFatal", load_error);
        return NULL;
    }
    return real.fmi2Instantiate(instanceName, fmuType, fmuGUID, fmuResourceLocation, functions, visible, loggingOn);
}

/* Calls whose failure the slave reports through its flag. */
fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean toleranceDefined, fmi2Real tolerance,
                               fmi2Real startTime, fmi2Boolean stopTimeDefined, fmi2Real stopTime) {
    return with_slave_flag(c, real.fmi2SetupExperiment(c, toleranceDefined, tolerance, startTime, stopTimeDefined, stopTime));
}
fmi2Status fmi2EnterInitializationMode(fmi2Component c) {
    return with_slave_flag(c, real.fmi2EnterInitializationMode(c));
}
fmi2Status fmi2ExitInitializationMode(fmi2Component c) {
    return with_slave_flag(c, real.fmi2ExitInitializationMode(c));
}
fmi2Status fmi2DoStep(fmi2Component c, fmi2Real currentCommunicationPoint, fmi2Real communicationStepSize,
                      fmi2Boolean noSetFMUStatePriorToCurrentPoint) {
    fmi2Status status = real.fmi2DoStep(c, currentCommunicationPoint, communicationStepSize,
                                        noSetFMUStatePriorToCurrentPoint);
    return status == fmi2OK ? status : with_slave_flag(c, status);
}
fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *state) {
    return with_slave_flag(c, real.fmi2GetFMUstate(c, state));
}
fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate state) {
    return with_slave_flag(c, real.fmi2SetFMUstate(c, state));
}

/* Plain forwarding. */
void fmi2FreeInstance(fmi2Component c) { real.fmi2FreeInstance(c); }
fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean loggingOn, size_t n, const fmi2String categories[]) {
    return real.fmi2SetDebugLogging(c, loggingOn, n, categories);
}
fmi2Status fmi2Terminate(fmi2Component c) { return real.fmi2Terminate(c); }
fmi2Status fmi2Reset(fmi2Component c) { return real.fmi2Reset(c); }
fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Real v[]) { return real.fmi2GetReal(c, vr, n, v); }
fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Integer v[]) { return real.fmi2GetInteger(c, vr, n, v); }
fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Boolean v[]) { return real.fmi2GetBoolean(c, vr, n, v); }
fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2String v[]) { return real.fmi2GetString(c, vr, n, v); }
fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Real v[]) { return real.fmi2SetReal(c, vr, n, v); }
fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Integer v[]) { return real.fmi2SetInteger(c, vr, n, v); }
fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Boolean v[]) { return real.fmi2SetBoolean(c, vr, n, v); }
fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2String v[]) { return real.fmi2SetString(c, vr, n, v); }
fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *state) { return real.fmi2FreeFMUstate(c, state); }
fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate state, size_t *size) {
    return real.fmi2SerializedFMUstateSize(c, state, size);
}
fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate state, fmi2Byte bytes[], size_t size) {
    return real.fmi2SerializeFMUstate(c, state, bytes, size);
}
fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte bytes[], size_t size, fmi2FMUstate *state) {
    return real.fmi2DeSerializeFMUstate(c, bytes, size, state);
}
fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference vUnknown[], size_t nUnknown,
                                        const fmi2ValueReference vKnown[], size_t nKnown,
                                        const fmi2Real dvKnown[], fmi2Real dvUnknown[]) {
    return real.fmi2GetDirectionalDerivative(c, vUnknown, nUnknown, vKnown, nKnown, dvKnown, dvUnknown);
}
fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                                       const fmi2Integer order[], const fmi2Real value[]) {
    return real.fmi2SetRealInputDerivatives(c, vr, n, order, value);
}
fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                                        const fmi2Integer order[], fmi2Real value[]) {
    return real.fmi2GetRealOutputDerivatives(c, vr, n, order, value);
}
fmi2Status fmi2CancelStep(fmi2Component c) { return real.fmi2CancelStep(c); }
fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *v) { return real.fmi2GetStatus(c, s, v); }
fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *v) { return real.fmi2GetRealStatus(c, s, v); }
fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer *v) { return real.fmi2GetIntegerStatus(c, s, v); }
fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *v) { return real.fmi2GetBooleanStatus(c, s, v); }
fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *v) { return real.fmi2GetStringStatus(c, s, v); }
