/*
 * The x86_64-linux binary of the project's FMI 3.0 FMUs: a small FMI 3.0 co-simulation
 * layer in front of pythonfmu3's own binary (pythonfmu-export.so, beside this file).
 * Generic: the model enters only through model_table.h, written by fmi_adapter/binary.py
 * at build time. The FMI 2.0 binary (fmu_binary.c) does the same for pythonfmu; what
 * both need and is not FMI lives in fmu_runtime.c.
 *
 * What it adds to pythonfmu3 0.3.4, and why (../shared/spec/fmi-notes.md measured each):
 *  1. Python for hosts that run none: pythonfmu3's binary does not link libpython.
 *  2. No abort at exit: pythonfmu3 keeps its interpreter state as pythonfmu does; it is
 *     released once, from an atexit handler that runs before its own two releases.
 *  3. The FMI calling sequence: every call is checked against the instance's state and
 *     the variable table (value reference, type, causality, variability, and the number
 *     of values: an array variable holds its size) and refused with fmi3Error and a
 *     logged message before Python sees it. pythonfmu3 answers too many values with
 *     garbage and aborts the host on any type or function it does not implement.
 *  4. fmi3Error: pythonfmu3 can only say Discard or Fatal. The slave writes its status
 *     into the shared block; this binary reads it after every call it forwards.
 *  5. The instantiation token checked, the start time passed on (pythonfmu3 drops it), a
 *     NULL logger accepted (pythonfmu3 calls it), every doStep output written.
 *  6. Port values from memory: after initialisation the Float64 inputs and outputs and
 *     the Int32/Boolean outputs live in a block shared with the Python slave.
 *  7. FMU states wrapped with this model's token, mode and time; serialised with a header
 *     (magic, token, size, CRC-32), so a foreign or damaged state is refused as a whole.
 *  8. A short way into doStep: the slave's step function, called directly.
 */
#define _GNU_SOURCE
#include <dlfcn.h>
#include <math.h>
#include <pthread.h>
#include <stdarg.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi3Functions.h"
#include "fmu_runtime.h" /* Python for hosts without one, resource paths, CRC-32, VariableInfo */

#include "model_table.h" /* MODEL_GUID (the token), N_VARIABLES, VARIABLES[], BLOCK_STATUS, BLOCK_SIZE */

#define REAL_LIBRARY "pythonfmu-export.so"
static const char *const TYPE_NAMES[] = {"Float64", "Int32", "Boolean", "String"};
static const char *const CAUSALITY_NAMES[] = CAUSALITY_NAME_LIST;

/* ---- pythonfmu3's binary --------------------------------------------------------------- */

#define FMI3_FORWARDED(X) \
    X(fmi3InstantiateCoSimulation) X(fmi3FreeInstance) X(fmi3SetDebugLogging) \
    X(fmi3EnterInitializationMode) X(fmi3ExitInitializationMode) X(fmi3Terminate) X(fmi3Reset) \
    X(fmi3GetFloat64) X(fmi3GetInt32) X(fmi3GetBoolean) X(fmi3GetString) \
    X(fmi3SetFloat64) X(fmi3SetInt32) X(fmi3SetBoolean) X(fmi3SetString) \
    X(fmi3GetFMUState) X(fmi3SetFMUState) X(fmi3FreeFMUState) X(fmi3SerializedFMUStateSize) \
    X(fmi3SerializeFMUState) X(fmi3DeserializeFMUState) X(fmi3DoStep)

static struct {
#define DECLARE(name) name##TYPE *name;
    FMI3_FORWARDED(DECLARE)
#undef DECLARE
} real;

static pthread_mutex_t load_lock = PTHREAD_MUTEX_INITIALIZER;
static pthread_mutex_t create_lock = PTHREAD_MUTEX_INITIALIZER; /* one Python slave created at a time */
static void *real_library = NULL;

/* ---- instances ------------------------------------------------------------------------- */

typedef enum { MODE_INSTANTIATED, MODE_INITIALIZATION, MODE_STEP, MODE_TERMINATED } Mode;
static const char *const MODE_NAMES[] = {"instantiated", "in initialization mode", "in step mode", "terminated"};

typedef struct {
    fmi3Instance inner;             /* pythonfmu3's instance */
    fmi3InstanceEnvironment environment;
    fmi3LogMessageCallback logger;  /* the host's, or NULL */
    char *name;
    Mode mode;
    double time;     /* where the last step ended (the start time before the first) */
    double *block;   /* [BLOCK_STATUS]: the slave's status of the last call; then the ports */
    int attached;    /* the Python slave uses the block (else every call goes to Python) */
    PyObject *step, *refuse_step, *setup; /* the slave's functions (borrowed), or NULL */
} Instance;

static __thread Instance *instance_being_created = NULL;

static void log_text(const Instance *inst, fmi3Status status, const char *category, const char *text) {
    if (inst->logger && text) inst->logger(inst->environment, status, category, text); /* FMI 3.0: text, no format */
}

static void inner_logger(fmi3InstanceEnvironment env, fmi3Status status, fmi3String category, fmi3String message) {
    log_text((const Instance *)env, status, category && *category ? category : "logAll", message);
}

static fmi3Status refuse(const Instance *inst, const char *call, const char *format, ...)
    __attribute__((format(printf, 3, 4)));
static fmi3Status refuse(const Instance *inst, const char *call, const char *format, ...) {
    char reason[6000], text[6200];
    va_list args;
    va_start(args, format);
    vsnprintf(reason, sizeof reason, format, args);
    va_end(args);
    snprintf(text, sizeof text, "%s: %s", call, reason);
    log_text(inst, fmi3Error, "logStatusError", text);
    return fmi3Error;
}

static fmi3Status with_slave_status(const Instance *inst, fmi3Status status) {
    int flag = (int)inst->block[BLOCK_STATUS];
    return (flag > (int)status && flag <= fmi3Error) ? (fmi3Status)flag : status;
}
#define INSTANCE(c) Instance *inst = (c); if (!inst) return fmi3Error
#define FORWARD(inst, call) (inst->block[BLOCK_STATUS] = 0, with_slave_status(inst, call))

static int load_real_library(char *error, size_t size) {
    if (real_library) return 1;
    void *lib = open_library_beside(REAL_LIBRARY, error, size);
    if (!lib) return 0;
#define RESOLVE(name) \
    if (!(real.name = (name##TYPE *)dlsym(lib, #name))) { \
        snprintf(error, size, "%s lacks %s", REAL_LIBRARY, #name); \
        return 0; \
    }
    FMI3_FORWARDED(RESOLVE)
#undef RESOLVE
    real_library = lib;
    return 1;
}

/* The slave of the instance being created asks for the block with the number of port
 * values it expects (port_block.py); NULL if that does not match. */
double *fmi_adapter_block(size_t slots) {
    Instance *inst = instance_being_created;
    if (!inst || slots != BLOCK_SIZE - BLOCK_FIRST_PORT) return NULL;
    inst->attached = 1;
    return inst->block;
}

/* step(t, h, inputs_finite) -> int (bit 0: refused, bit 1: messages wait); refuse_step()
 * undoes a step whose outputs are not finite; as in the FMI 2.0 binary. */
void fmi_adapter_step_function(PyObject *step, PyObject *refuse_step) {
    Instance *inst = instance_being_created;
    if (inst && inst->attached) inst->step = step, inst->refuse_step = refuse_step;
}

/* setup(start_time): pythonfmu3 passes no start time to the slave; this binary does. */
void fmi_adapter_setup_function(PyObject *setup) {
    Instance *inst = instance_being_created;
    if (inst && inst->attached) inst->setup = setup;
}

/* The block slots of the Real inputs and outputs (the same for every instance; found
 * once, under load_lock). */
static int real_inputs[BLOCK_SIZE], real_outputs[BLOCK_SIZE], n_real_inputs = -1, n_real_outputs = 0;

static void find_real_ports(void) {
    if (n_real_inputs >= 0) return;
    n_real_inputs = real_port_slots(VARIABLES, N_VARIABLES, CAUSALITY_INPUT, real_inputs);
    n_real_outputs = real_port_slots(VARIABLES, N_VARIABLES, CAUSALITY_OUTPUT, real_outputs);
}

static void free_instance(Instance *inst) {
    free(inst->name);
    free(inst->block);
    free(inst);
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
    Instance *inst = calloc(1, sizeof *inst);
    if (!inst) return NULL;
    inst->name = strdup(instanceName ? instanceName : "");
    inst->block = calloc(BLOCK_SIZE, sizeof(double));
    inst->environment = instanceEnvironment;
    inst->logger = logMessage;
    if (!inst->name || !inst->block) {
        free_instance(inst);
        return NULL;
    }
    char error[6000] = "", resources[4096];
    int ok = 1;
    if (!instantiationToken || strcmp(instantiationToken, MODEL_GUID))
        ok = 0, snprintf(error, sizeof error, "instantiation token %s does not match this FMU's %s",
                         instantiationToken ? instantiationToken : "(null)", MODEL_GUID);
    else if (nRequiredIntermediateVariables > 0)
        ok = 0, snprintf(error, sizeof error, "this FMU provides no intermediate updates (%zu variables asked for)",
                         nRequiredIntermediateVariables);
    else if (!resource_path(resourcePath, resources, sizeof resources, 1) || !is_folder(resources))
        ok = 0, snprintf(error, sizeof error, "resource path %s names no folder", resourcePath ? resourcePath : "(null)");
    if (ok) {
        pthread_mutex_lock(&load_lock);
        ok = ensure_python(resources, error, sizeof error) && load_real_library(error, sizeof error);
        find_real_ports();
        pthread_mutex_unlock(&load_lock);
    }
    if (ok) {
        pthread_mutex_lock(&create_lock);
        instance_being_created = inst;
        /* our logger, always: pythonfmu3 calls it without checking it is there */
        inst->inner = real.fmi3InstantiateCoSimulation(instanceName, instantiationToken, resources, visible, loggingOn,
                                                       fmi3False, fmi3False, NULL, 0, inst, inner_logger, NULL);
        instance_being_created = NULL;
        pthread_mutex_unlock(&create_lock);
        if (!inst->inner) ok = 0, snprintf(error, sizeof error, "the Python slave could not be created");
        else if (!inst->attached || !inst->step || !inst->setup)
            ok = 0, snprintf(error, sizeof error, "the Python slave did not attach to this binary (another build's?)");
    }
    if (!ok) {
        refuse(inst, "fmi3InstantiateCoSimulation", "%s", error);
        if (inst->inner) real.fmi3FreeInstance(inst->inner);
        free_instance(inst);
        return NULL;
    }
    return inst;
}

void fmi3FreeInstance(fmi3Instance c) {
    Instance *inst = c;
    if (!inst) return;
    real.fmi3FreeInstance(inst->inner);
    free_instance(inst);
}

const char *fmi3GetVersion(void) { return fmi3Version; }

/* ---- the calling sequence ---------------------------------------------------------------- */

static int allowed(Instance *inst, const char *call, int modes) {
    if (modes & (1 << inst->mode)) return 1;
    refuse(inst, call, "not allowed when the FMU is %s", MODE_NAMES[inst->mode]);
    return 0;
}
#define IN(mode) (1 << (mode))

/* May this variable be set now (FMI 3.0 section 2.3.1, the state machine)? NULL if so. */
static const char *set_refusal(const Instance *inst, const VariableInfo *v) {
    int parameter = v->causality == CAUSALITY_PARAMETER, input = v->causality == CAUSALITY_INPUT;
    if (!parameter && !input) return "its causality forbids setting it";
    if (inst->mode == MODE_STEP && parameter && v->variability != VARIABILITY_TUNABLE)
        return "it is a fixed parameter, settable only before fmi3ExitInitializationMode";
    return NULL;
}

/* Check every value reference of a get/set call, and that nValues is the number of
 * values they hold; 1 if all may be served now. */
static int check_access(Instance *inst, const char *call, int type, int setting, const fmi3ValueReference vr[],
                        size_t n, const void *values, size_t n_values) {
    int modes = setting ? IN(MODE_INSTANTIATED) | IN(MODE_INITIALIZATION) | IN(MODE_STEP)
                        : IN(MODE_INITIALIZATION) | IN(MODE_STEP) | IN(MODE_TERMINATED);
    if (!allowed(inst, call, modes)) return 0;
    if ((n > 0 && !vr) || (n_values > 0 && !values)) {
        refuse(inst, call, "NULL value reference or value array (%zu references, %zu values)", n, n_values);
        return 0;
    }
    size_t held = 0;
    for (size_t i = 0; i < n; i++) {
        if (vr[i] >= N_VARIABLES) {
            refuse(inst, call, "value reference %u is not a variable of this FMU (it has 0..%d)", vr[i],
                   N_VARIABLES - 1);
            return 0;
        }
        const VariableInfo *v = &VARIABLES[vr[i]];
        if (v->type != type) {
            refuse(inst, call, "value reference %u (%s) is a %s variable, not %s", vr[i], v->name,
                   TYPE_NAMES[v->type], type >= 0 ? TYPE_NAMES[type] : call + 7);
            return 0;
        }
        const char *why = setting ? set_refusal(inst, v) : NULL;
        if (why) {
            refuse(inst, call, "cannot set %s (%s %s): %s", v->name, CAUSALITY_NAMES[v->causality],
                   TYPE_NAMES[v->type], why);
            return 0;
        }
        held += (size_t)v->size;
    }
    if (held != n_values) {
        refuse(inst, call, "%zu values given for %zu value references that hold %zu", n_values, n, held);
        return 0;
    }
    return 1;
}

/* 1 if every value reference is a port in the block and the block is authoritative now. */
static int from_block(const Instance *inst, const fmi3ValueReference vr[], size_t n, int setting) {
    if (!inst->attached) return 0;
    if (!(inst->mode == MODE_STEP || inst->mode == MODE_TERMINATED || setting)) return 0;
    for (size_t i = 0; i < n; i++)
        if (VARIABLES[vr[i]].position < 0) return 0;
    return 1;
}

fmi3Status fmi3SetDebugLogging(fmi3Instance c, fmi3Boolean loggingOn, size_t n, const fmi3String categories[]) {
    INSTANCE(c);
    if (n > 0 && !categories) return refuse(inst, "fmi3SetDebugLogging", "NULL categories for %zu", n);
    return FORWARD(inst, real.fmi3SetDebugLogging(inst->inner, loggingOn, n, categories));
}

static fmi3Status then_mode(Instance *inst, fmi3Status status, Mode next) {
    if (status <= fmi3Warning) inst->mode = next;
    return status;
}

/* The slave's setup(start_time), called directly (pythonfmu3 passes no start time). */
static int pass_start_time(Instance *inst, double start) {
    inst->block[BLOCK_STATUS] = 0;
    PyGILState_STATE gil = python.PyGILState_Ensure();
    PyObject *t = python.PyFloat_FromDouble(start);
    PyObject *result = t ? python.PyObject_CallFunctionObjArgs(inst->setup, t, NULL) : NULL;
    if (!result) python.PyErr_Clear();
    else python.Py_DecRef(result);
    if (t) python.Py_DecRef(t);
    python.PyGILState_Release(gil);
    return result != NULL && inst->block[BLOCK_STATUS] < fmi3Error;
}

fmi3Status fmi3EnterInitializationMode(fmi3Instance c, fmi3Boolean toleranceDefined, fmi3Float64 tolerance,
                                       fmi3Float64 startTime, fmi3Boolean stopTimeDefined, fmi3Float64 stopTime) {
    INSTANCE(c);
    const char *call = "fmi3EnterInitializationMode";
    if (!allowed(inst, call, IN(MODE_INSTANTIATED))) return fmi3Error;
    if (!isfinite(startTime)) return refuse(inst, call, "start time %g is not finite", startTime);
    if (stopTimeDefined && !(stopTime >= startTime))
        return refuse(inst, call, "stop time %g is before the start time %g", stopTime, startTime);
    if (!pass_start_time(inst, startTime)) return refuse(inst, call, "the slave refused the start time %g", startTime);
    fmi3Status status = FORWARD(inst, real.fmi3EnterInitializationMode(inst->inner, toleranceDefined, tolerance,
                                                                       startTime, stopTimeDefined, stopTime));
    if (status <= fmi3Warning) inst->time = startTime;
    return then_mode(inst, status, MODE_INITIALIZATION);
}

fmi3Status fmi3ExitInitializationMode(fmi3Instance c) {
    INSTANCE(c);
    if (!allowed(inst, "fmi3ExitInitializationMode", IN(MODE_INITIALIZATION))) return fmi3Error;
    /* refused: still in initialisation mode, so the parameters may be corrected */
    return then_mode(inst, FORWARD(inst, real.fmi3ExitInitializationMode(inst->inner)), MODE_STEP);
}

/* doStep through the slave's step function (see 8. above). */
static fmi3Status step_directly(Instance *inst, double t, double h) {
    inst->block[BLOCK_STATUS] = 0;
    long outcome = call_step(inst->step, inst->refuse_step, t, h,
                             slots_finite(inst->block, real_inputs, n_real_inputs), inst->block, BLOCK_STATUS,
                             real_outputs, n_real_outputs, fmi3Error);
    fmi3Status status = outcome < 0 ? refuse(inst, "fmi3DoStep", "the slave's step function failed unexpectedly")
                        : with_slave_status(inst, (outcome & STEP_REFUSED) ? fmi3Discard : fmi3OK);
    if (outcome > 0 && (outcome & STEP_LOGGED)) {
        /* pythonfmu3 sends the slave's queued messages after every call it forwards */
        fmi3ValueReference no_reference = 0;
        fmi3Float64 no_value = 0.0;
        real.fmi3GetFloat64(inst->inner, &no_reference, 0, &no_value, 0);
        inst->block[BLOCK_STATUS] = 0;
    }
    return status;
}

fmi3Status fmi3DoStep(fmi3Instance c, fmi3Float64 currentCommunicationPoint, fmi3Float64 communicationStepSize,
                      fmi3Boolean noSetFMUStatePriorToCurrentPoint, fmi3Boolean *eventHandlingNeeded,
                      fmi3Boolean *terminateSimulation, fmi3Boolean *earlyReturn, fmi3Float64 *lastSuccessfulTime) {
    INSTANCE(c);
    (void)noSetFMUStatePriorToCurrentPoint;
    /* every output written, whatever the outcome: no events, never early, never a request to stop */
    if (eventHandlingNeeded) *eventHandlingNeeded = fmi3False;
    if (terminateSimulation) *terminateSimulation = fmi3False;
    if (earlyReturn) *earlyReturn = fmi3False;
    if (lastSuccessfulTime) *lastSuccessfulTime = inst->time;
    const double t = currentCommunicationPoint, h = communicationStepSize;
    if (inst->mode != MODE_STEP) {
        return refuse(inst, "fmi3DoStep", "not allowed when the FMU is %s%s", MODE_NAMES[inst->mode],
                      inst->mode < MODE_STEP ? " (call fmi3ExitInitializationMode first)" : "");
    }
    if (!(h > 0) || !isfinite(h))
        return refuse(inst, "fmi3DoStep", "step size %.17g at t = %.17g must be finite and > 0", h, t);
    if (!isfinite(t) || fabs(t - inst->time) > 1e-9 * fmax(1.0, fabs(inst->time)))
        return refuse(inst, "fmi3DoStep", "communication point %.17g is not where the last step ended (%.17g)", t,
                      inst->time);
    fmi3Status status = step_directly(inst, t, h);
    if (status <= fmi3Warning) inst->time = t + h;
    if (lastSuccessfulTime) *lastSuccessfulTime = inst->time;
    return status;
}

fmi3Status fmi3Terminate(fmi3Instance c) {
    INSTANCE(c);
    if (!allowed(inst, "fmi3Terminate", IN(MODE_STEP))) return fmi3Error;
    fmi3Status status = FORWARD(inst, real.fmi3Terminate(inst->inner));
    inst->mode = MODE_TERMINATED;
    return status;
}

fmi3Status fmi3Reset(fmi3Instance c) {
    INSTANCE(c);
    pthread_mutex_lock(&create_lock);
    instance_being_created = inst; /* pythonfmu3 creates the Python slave anew */
    inst->attached = 0;
    inst->step = inst->refuse_step = inst->setup = NULL;
    fmi3Status status = FORWARD(inst, real.fmi3Reset(inst->inner));
    instance_being_created = NULL;
    pthread_mutex_unlock(&create_lock);
    if (status <= fmi3Warning && !(inst->attached && inst->step && inst->setup))
        status = refuse(inst, "fmi3Reset", "the new Python slave did not attach to this binary");
    if (status <= fmi3Warning) inst->mode = MODE_INSTANTIATED, inst->time = 0.0;
    return status;
}

/* ---- get and set ------------------------------------------------------------------------- */

/* The block serves ports after initialisation; the rest goes to Python. */
#define GETTER(Kind, TYPE, C_TYPE, FROM_DOUBLE) GETTER_NAMED(fmi3Get##Kind, Kind, TYPE, C_TYPE, FROM_DOUBLE)
#define GETTER_NAMED(function, Kind, TYPE, C_TYPE, FROM_DOUBLE) \
    fmi3Status function(fmi3Instance c, const fmi3ValueReference vr[], size_t n, C_TYPE value[], size_t nv) { \
        INSTANCE(c); \
        if (!check_access(inst, "fmi3Get" #Kind, TYPE, 0, vr, n, value, nv)) return fmi3Error; \
        if (from_block(inst, vr, n, 0)) { \
            size_t k = 0; \
            for (size_t i = 0; i < n; i++) \
                for (int j = 0; j < VARIABLES[vr[i]].size; j++) \
                    value[k++] = FROM_DOUBLE(inst->block[VARIABLES[vr[i]].position + j]); \
            return fmi3OK; \
        } \
        return FORWARD(inst, real.fmi3Get##Kind(inst->inner, vr, n, value, nv)); \
    }
#define AS_REAL(x) (x)

#define AS_INTEGER(x) ((fmi3Int32)(x))
#define AS_BOOLEAN(x) ((x) != 0.0 ? fmi3True : fmi3False)

static GETTER_NAMED(get_float64_ports, Float64, TYPE_REAL, fmi3Float64, AS_REAL)

/* The independent variable (time) is the time this binary keeps; the others as above. */
fmi3Status fmi3GetFloat64(fmi3Instance c, const fmi3ValueReference vr[], size_t n, fmi3Float64 value[], size_t nv) {
    INSTANCE(c);
    int has_time = 0;
    for (size_t i = 0; i < n && vr; i++)
        has_time |= vr[i] < N_VARIABLES && VARIABLES[vr[i]].causality == CAUSALITY_INDEPENDENT;
    if (!has_time) return get_float64_ports(c, vr, n, value, nv);
    if (!check_access(inst, "fmi3GetFloat64", TYPE_REAL, 0, vr, n, value, nv)) return fmi3Error;
    fmi3Status worst = fmi3OK;
    for (size_t i = 0, k = 0; i < n; k += (size_t)VARIABLES[vr[i]].size, i++) {
        if (VARIABLES[vr[i]].causality == CAUSALITY_INDEPENDENT) {
            value[k] = inst->time;
            continue;
        }
        fmi3Status status = get_float64_ports(c, &vr[i], 1, value + k, (size_t)VARIABLES[vr[i]].size);
        if (status > worst) worst = status;
    }
    return worst;
}
GETTER(Int32, TYPE_INTEGER, fmi3Int32, AS_INTEGER)
GETTER(Boolean, TYPE_BOOLEAN, fmi3Boolean, AS_BOOLEAN)

fmi3Status fmi3GetString(fmi3Instance c, const fmi3ValueReference vr[], size_t n, fmi3String value[], size_t nv) {
    INSTANCE(c);
    if (!check_access(inst, "fmi3GetString", TYPE_STRING, 0, vr, n, value, nv)) return fmi3Error;
    return FORWARD(inst, real.fmi3GetString(inst->inner, vr, n, value, nv));
}

fmi3Status fmi3SetFloat64(fmi3Instance c, const fmi3ValueReference vr[], size_t n, const fmi3Float64 value[],
                          size_t nv) {
    INSTANCE(c);
    if (!check_access(inst, "fmi3SetFloat64", TYPE_REAL, 1, vr, n, value, nv)) return fmi3Error;
    if (from_block(inst, vr, n, 1)) { /* only inputs have positions among settable variables */
        size_t k = 0;
        for (size_t i = 0; i < n; i++)
            for (int j = 0; j < VARIABLES[vr[i]].size; j++) inst->block[VARIABLES[vr[i]].position + j] = value[k++];
        return fmi3OK;
    }
    return FORWARD(inst, real.fmi3SetFloat64(inst->inner, vr, n, value, nv));
}

#define SETTER(Kind, TYPE, C_TYPE) \
    fmi3Status fmi3Set##Kind(fmi3Instance c, const fmi3ValueReference vr[], size_t n, const C_TYPE value[], \
                             size_t nv) { \
        INSTANCE(c); \
        if (!check_access(inst, "fmi3Set" #Kind, TYPE, 1, vr, n, value, nv)) return fmi3Error; \
        return FORWARD(inst, real.fmi3Set##Kind(inst->inner, vr, n, value, nv)); \
    }
SETTER(Int32, TYPE_INTEGER, fmi3Int32)
SETTER(Boolean, TYPE_BOOLEAN, fmi3Boolean)
SETTER(String, TYPE_STRING, fmi3String)

/* The types this FMU has no variable of: a call naming no variable is fine; any value
 * reference is refused, naming the variable's real type (pythonfmu3 would abort). */
#define NO_VARIABLES_GET(Kind, C_TYPE) \
    fmi3Status fmi3Get##Kind(fmi3Instance c, const fmi3ValueReference vr[], size_t n, C_TYPE value[], size_t nv) { \
        INSTANCE(c); \
        return check_access(inst, "fmi3Get" #Kind, -1, 0, vr, n, value, nv) ? fmi3OK : fmi3Error; \
    }
#define NO_VARIABLES_SET(Kind, C_TYPE) \
    fmi3Status fmi3Set##Kind(fmi3Instance c, const fmi3ValueReference vr[], size_t n, const C_TYPE value[], \
                             size_t nv) { \
        INSTANCE(c); \
        return check_access(inst, "fmi3Set" #Kind, -1, 1, vr, n, value, nv) ? fmi3OK : fmi3Error; \
    }
#define NO_VARIABLES(Kind, C_TYPE) NO_VARIABLES_GET(Kind, C_TYPE) NO_VARIABLES_SET(Kind, C_TYPE)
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
    INSTANCE(c);
    (void)sizes;
    return check_access(inst, "fmi3GetBinary", -1, 0, vr, n, value, nv) ? fmi3OK : fmi3Error;
}
fmi3Status fmi3SetBinary(fmi3Instance c, const fmi3ValueReference vr[], size_t n, const size_t sizes[],
                         const fmi3Binary value[], size_t nv) {
    INSTANCE(c);
    (void)sizes;
    return check_access(inst, "fmi3SetBinary", -1, 1, vr, n, value, nv) ? fmi3OK : fmi3Error;
}
fmi3Status fmi3GetClock(fmi3Instance c, const fmi3ValueReference vr[], size_t n, fmi3Clock value[]) {
    INSTANCE(c);
    return check_access(inst, "fmi3GetClock", -1, 0, vr, n, value, n) ? fmi3OK : fmi3Error;
}
fmi3Status fmi3SetClock(fmi3Instance c, const fmi3ValueReference vr[], size_t n, const fmi3Clock value[]) {
    INSTANCE(c);
    return check_access(inst, "fmi3SetClock", -1, 1, vr, n, value, n) ? fmi3OK : fmi3Error;
}

/* ---- FMU states -------------------------------------------------------------------------- */

#define STATE_MAGIC 0x334b4a52u /* "RJK3" */
typedef struct {
    uint32_t magic;
    char token[64];
    Mode mode;
    double time;
    fmi3FMUState inner; /* pythonfmu3's state (a Python object) */
} State;

static State *own_state(Instance *inst, const char *call, fmi3FMUState state) {
    State *s = state;
    if (!s || s->magic != STATE_MAGIC) {
        refuse(inst, call, "%s is not an FMU state made by fmi3GetFMUState or fmi3DeserializeFMUState",
               s ? "the state" : "a NULL state");
        return NULL;
    }
    if (strcmp(s->token, MODEL_GUID)) {
        refuse(inst, call, "the state belongs to another FMU (token %.40s), not to this one (%s)", s->token, MODEL_GUID);
        return NULL;
    }
    return s;
}

/* A new state wrapper, or the caller's to overwrite; fills it from pythonfmu3's state. */
static fmi3Status wrap_state(Instance *inst, const char *call, fmi3FMUState *state, fmi3FMUState inner, Mode mode,
                             double time) {
    State *s = *state ? own_state(inst, call, *state) : calloc(1, sizeof(State));
    if (!s) {
        real.fmi3FreeFMUState(inst->inner, &inner);
        return *state ? fmi3Error : refuse(inst, call, "out of memory");
    }
    if (s->inner) real.fmi3FreeFMUState(inst->inner, &s->inner);
    s->magic = STATE_MAGIC;
    snprintf(s->token, sizeof s->token, "%s", MODEL_GUID);
    s->mode = mode;
    s->time = time;
    s->inner = inner;
    *state = s;
    return fmi3OK;
}

fmi3Status fmi3GetFMUState(fmi3Instance c, fmi3FMUState *state) {
    INSTANCE(c);
    if (!state) return refuse(inst, "fmi3GetFMUState", "NULL state pointer");
    if (*state && !own_state(inst, "fmi3GetFMUState", *state)) return fmi3Error;
    fmi3FMUState inner = NULL;
    fmi3Status status = FORWARD(inst, real.fmi3GetFMUState(inst->inner, &inner));
    if (status > fmi3Warning) {
        if (inner) real.fmi3FreeFMUState(inst->inner, &inner);
        return status;
    }
    fmi3Status wrapped = wrap_state(inst, "fmi3GetFMUState", state, inner, inst->mode, inst->time);
    return wrapped > status ? wrapped : status;
}

fmi3Status fmi3SetFMUState(fmi3Instance c, fmi3FMUState state) {
    INSTANCE(c);
    State *s = own_state(inst, "fmi3SetFMUState", state);
    if (!s) return fmi3Error;
    fmi3Status status = FORWARD(inst, real.fmi3SetFMUState(inst->inner, s->inner));
    if (status <= fmi3Warning) inst->mode = s->mode, inst->time = s->time;
    return status;
}

fmi3Status fmi3FreeFMUState(fmi3Instance c, fmi3FMUState *state) {
    INSTANCE(c);
    if (!state || !*state) return fmi3OK;
    State *s = own_state(inst, "fmi3FreeFMUState", *state);
    if (!s) return fmi3Error;
    fmi3Status status = real.fmi3FreeFMUState(inst->inner, &s->inner);
    s->magic = 0;
    free(s);
    *state = NULL;
    return status;
}

/* Serialised: the header of fmu_runtime.h (magic, token, mode, time, size, CRC-32), then the
 * library's payload. */

fmi3Status fmi3SerializedFMUStateSize(fmi3Instance c, fmi3FMUState state, size_t *size) {
    INSTANCE(c);
    State *s = own_state(inst, "fmi3SerializedFMUStateSize", state);
    if (!s) return fmi3Error;
    if (!size) return refuse(inst, "fmi3SerializedFMUStateSize", "NULL size pointer");
    size_t payload = 0;
    fmi3Status status = FORWARD(inst, real.fmi3SerializedFMUStateSize(inst->inner, s->inner, &payload));
    if (status > fmi3Warning) return status;
    if (payload == 0) return refuse(inst, "fmi3SerializedFMUStateSize", "the slave could not serialise its state");
    *size = STATE_HEADER_SIZE + payload;
    return status;
}

fmi3Status fmi3SerializeFMUState(fmi3Instance c, fmi3FMUState state, fmi3Byte bytes[], size_t size) {
    INSTANCE(c);
    State *s = own_state(inst, "fmi3SerializeFMUState", state);
    if (!s) return fmi3Error;
    if (!bytes || size <= STATE_HEADER_SIZE) return refuse(inst, "fmi3SerializeFMUState", "buffer of %zu bytes too small", size);
    uint64_t payload = size - STATE_HEADER_SIZE;
    unsigned char *out = (unsigned char *)bytes;
    fmi3Status status = FORWARD(inst, real.fmi3SerializeFMUState(inst->inner, s->inner, out + STATE_HEADER_SIZE, payload));
    if (status > fmi3Warning) return status;
    state_header_write(out, STATE_MAGIC, s->token, (uint32_t)s->mode, s->time, payload);
    return status;
}

fmi3Status fmi3DeserializeFMUState(fmi3Instance c, const fmi3Byte bytes[], size_t size, fmi3FMUState *state) {
    INSTANCE(c);
    const char *call = "fmi3DeserializeFMUState";
    uint32_t mode = 0;
    uint64_t payload = 0;
    double time = 0.0;
    char found[65];
    if (!state) return refuse(inst, call, "NULL state pointer");
    switch (state_header_read((const unsigned char *)bytes, size, STATE_MAGIC, MODEL_GUID, MODE_TERMINATED, &mode,
                              &time, &payload, found)) {
    case STATE_TOO_SHORT: return refuse(inst, call, "%zu bytes are no serialised state of this FMU", size);
    case STATE_NOT_OURS: return refuse(inst, call, "the bytes are no serialised state of this FMU");
    case STATE_OTHER_FMU:
        return refuse(inst, call, "the state belongs to another FMU (token %.40s), not %s", found, MODEL_GUID);
    case STATE_DAMAGED: return refuse(inst, call, "the serialised state is damaged (size or checksum do not match)");
    case STATE_FITS: break;
    }
    if (*state && !own_state(inst, call, *state)) return fmi3Error;
    fmi3FMUState inner = NULL;
    fmi3Status status = FORWARD(inst, real.fmi3DeserializeFMUState(inst->inner, bytes + STATE_HEADER_SIZE, payload, &inner));
    if (status > fmi3Warning) {
        if (inner) real.fmi3FreeFMUState(inst->inner, &inner);
        return status;
    }
    fmi3Status wrapped = wrap_state(inst, call, state, inner, (Mode)mode, time);
    return wrapped > status ? wrapped : status;
}

/* ---- what this FMU does not offer (its capability flags say so) ------------------------------ */

static fmi3Status unsupported(fmi3Instance c, const char *call, const char *why) {
    INSTANCE(c);
    return refuse(inst, call, "not supported by this FMU: %s", why);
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
    return unsupported(c, "fmi3GetNumberOfVariableDependencies", "its dependencies are in its model description");
}
fmi3Status fmi3GetVariableDependencies(fmi3Instance c, fmi3ValueReference dependent, size_t elementIndices[],
                                       fmi3ValueReference independents[], size_t independentIndices[],
                                       fmi3DependencyKind kinds[], size_t n) {
    (void)dependent, (void)elementIndices, (void)independents, (void)independentIndices, (void)kinds, (void)n;
    return unsupported(c, "fmi3GetVariableDependencies", "its dependencies are in its model description");
}
fmi3Status fmi3GetDirectionalDerivative(fmi3Instance c, const fmi3ValueReference u[], size_t nu,
                                        const fmi3ValueReference k[], size_t nk, const fmi3Float64 seed[],
                                        size_t ns, fmi3Float64 sensitivity[], size_t nsens) {
    (void)u, (void)nu, (void)k, (void)nk, (void)seed, (void)ns, (void)sensitivity, (void)nsens;
    return unsupported(c, "fmi3GetDirectionalDerivative", NO_DERIVATIVES);
}
fmi3Status fmi3GetAdjointDerivative(fmi3Instance c, const fmi3ValueReference u[], size_t nu,
                                    const fmi3ValueReference k[], size_t nk, const fmi3Float64 seed[], size_t ns,
                                    fmi3Float64 sensitivity[], size_t nsens) {
    (void)u, (void)nu, (void)k, (void)nk, (void)seed, (void)ns, (void)sensitivity, (void)nsens;
    return unsupported(c, "fmi3GetAdjointDerivative", NO_DERIVATIVES);
}
fmi3Status fmi3GetOutputDerivatives(fmi3Instance c, const fmi3ValueReference vr[], size_t n,
                                    const fmi3Int32 orders[], fmi3Float64 values[], size_t nv) {
    (void)vr, (void)n, (void)orders, (void)values, (void)nv;
    return unsupported(c, "fmi3GetOutputDerivatives", NO_DERIVATIVES);
}
fmi3Status fmi3EnterConfigurationMode(fmi3Instance c) {
    return unsupported(c, "fmi3EnterConfigurationMode", NO_STRUCTURE);
}
fmi3Status fmi3ExitConfigurationMode(fmi3Instance c) {
    return unsupported(c, "fmi3ExitConfigurationMode", NO_STRUCTURE);
}
fmi3Status fmi3GetIntervalDecimal(fmi3Instance c, const fmi3ValueReference vr[], size_t n, fmi3Float64 intervals[],
                                  fmi3IntervalQualifier qualifiers[]) {
    (void)vr, (void)n, (void)intervals, (void)qualifiers;
    return unsupported(c, "fmi3GetIntervalDecimal", NO_CLOCKS);
}
fmi3Status fmi3GetIntervalFraction(fmi3Instance c, const fmi3ValueReference vr[], size_t n, fmi3UInt64 counters[],
                                   fmi3UInt64 resolutions[], fmi3IntervalQualifier qualifiers[]) {
    (void)vr, (void)n, (void)counters, (void)resolutions, (void)qualifiers;
    return unsupported(c, "fmi3GetIntervalFraction", NO_CLOCKS);
}
fmi3Status fmi3GetShiftDecimal(fmi3Instance c, const fmi3ValueReference vr[], size_t n, fmi3Float64 shifts[]) {
    (void)vr, (void)n, (void)shifts;
    return unsupported(c, "fmi3GetShiftDecimal", NO_CLOCKS);
}
fmi3Status fmi3GetShiftFraction(fmi3Instance c, const fmi3ValueReference vr[], size_t n, fmi3UInt64 counters[],
                                fmi3UInt64 resolutions[]) {
    (void)vr, (void)n, (void)counters, (void)resolutions;
    return unsupported(c, "fmi3GetShiftFraction", NO_CLOCKS);
}
fmi3Status fmi3SetIntervalDecimal(fmi3Instance c, const fmi3ValueReference vr[], size_t n,
                                  const fmi3Float64 intervals[]) {
    (void)vr, (void)n, (void)intervals;
    return unsupported(c, "fmi3SetIntervalDecimal", NO_CLOCKS);
}
fmi3Status fmi3SetIntervalFraction(fmi3Instance c, const fmi3ValueReference vr[], size_t n,
                                   const fmi3UInt64 counters[], const fmi3UInt64 resolutions[]) {
    (void)vr, (void)n, (void)counters, (void)resolutions;
    return unsupported(c, "fmi3SetIntervalFraction", NO_CLOCKS);
}
fmi3Status fmi3SetShiftDecimal(fmi3Instance c, const fmi3ValueReference vr[], size_t n, const fmi3Float64 shifts[]) {
    (void)vr, (void)n, (void)shifts;
    return unsupported(c, "fmi3SetShiftDecimal", NO_CLOCKS);
}
fmi3Status fmi3SetShiftFraction(fmi3Instance c, const fmi3ValueReference vr[], size_t n, const fmi3UInt64 counters[],
                                const fmi3UInt64 resolutions[]) {
    (void)vr, (void)n, (void)counters, (void)resolutions;
    return unsupported(c, "fmi3SetShiftFraction", NO_CLOCKS);
}
fmi3Status fmi3EvaluateDiscreteStates(fmi3Instance c) {
    return unsupported(c, "fmi3EvaluateDiscreteStates", CO_SIMULATION_ONLY);
}
fmi3Status fmi3UpdateDiscreteStates(fmi3Instance c, fmi3Boolean *discreteStatesNeedUpdate,
                                    fmi3Boolean *terminateSimulation, fmi3Boolean *nominalsChanged,
                                    fmi3Boolean *valuesChanged, fmi3Boolean *nextEventTimeDefined,
                                    fmi3Float64 *nextEventTime) {
    (void)discreteStatesNeedUpdate, (void)terminateSimulation, (void)nominalsChanged, (void)valuesChanged;
    (void)nextEventTimeDefined, (void)nextEventTime;
    return unsupported(c, "fmi3UpdateDiscreteStates", CO_SIMULATION_ONLY);
}
fmi3Status fmi3EnterEventMode(fmi3Instance c) { return unsupported(c, "fmi3EnterEventMode", CO_SIMULATION_ONLY); }
fmi3Status fmi3EnterStepMode(fmi3Instance c) { return unsupported(c, "fmi3EnterStepMode", CO_SIMULATION_ONLY); }
fmi3Status fmi3EnterContinuousTimeMode(fmi3Instance c) {
    return unsupported(c, "fmi3EnterContinuousTimeMode", CO_SIMULATION_ONLY);
}
fmi3Status fmi3CompletedIntegratorStep(fmi3Instance c, fmi3Boolean noSetFMUStatePriorToCurrentPoint,
                                       fmi3Boolean *enterEventMode, fmi3Boolean *terminateSimulation) {
    (void)noSetFMUStatePriorToCurrentPoint, (void)enterEventMode, (void)terminateSimulation;
    return unsupported(c, "fmi3CompletedIntegratorStep", CO_SIMULATION_ONLY);
}
fmi3Status fmi3SetTime(fmi3Instance c, fmi3Float64 time) {
    (void)time;
    return unsupported(c, "fmi3SetTime", CO_SIMULATION_ONLY);
}
fmi3Status fmi3SetContinuousStates(fmi3Instance c, const fmi3Float64 x[], size_t n) {
    (void)x, (void)n;
    return unsupported(c, "fmi3SetContinuousStates", CO_SIMULATION_ONLY);
}
fmi3Status fmi3GetContinuousStateDerivatives(fmi3Instance c, fmi3Float64 d[], size_t n) {
    (void)d, (void)n;
    return unsupported(c, "fmi3GetContinuousStateDerivatives", CO_SIMULATION_ONLY);
}
fmi3Status fmi3GetEventIndicators(fmi3Instance c, fmi3Float64 e[], size_t n) {
    (void)e, (void)n;
    return unsupported(c, "fmi3GetEventIndicators", CO_SIMULATION_ONLY);
}
fmi3Status fmi3GetContinuousStates(fmi3Instance c, fmi3Float64 x[], size_t n) {
    (void)x, (void)n;
    return unsupported(c, "fmi3GetContinuousStates", CO_SIMULATION_ONLY);
}
fmi3Status fmi3GetNominalsOfContinuousStates(fmi3Instance c, fmi3Float64 x[], size_t n) {
    (void)x, (void)n;
    return unsupported(c, "fmi3GetNominalsOfContinuousStates", CO_SIMULATION_ONLY);
}
fmi3Status fmi3GetNumberOfEventIndicators(fmi3Instance c, size_t *n) {
    (void)n;
    return unsupported(c, "fmi3GetNumberOfEventIndicators", CO_SIMULATION_ONLY);
}
fmi3Status fmi3GetNumberOfContinuousStates(fmi3Instance c, size_t *n) {
    (void)n;
    return unsupported(c, "fmi3GetNumberOfContinuousStates", CO_SIMULATION_ONLY);
}
fmi3Status fmi3ActivateModelPartition(fmi3Instance c, fmi3ValueReference clock, fmi3Float64 time) {
    (void)clock, (void)time;
    return unsupported(c, "fmi3ActivateModelPartition", NO_CLOCKS);
}
