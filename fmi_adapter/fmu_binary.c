/*
 * The linux64 binary of the project's FMUs: a small FMI 2.0 co-simulation layer in front
 * of pythonfmu's own binary (pythonfmu-export.so, beside this file). Generic: the model
 * enters only through model_table.h, written by fmi_adapter/binary.py at build time.
 *
 * What it adds to pythonfmu 0.7, and why:
 *  1. Python for hosts that run none (C/C++ tools): pythonfmu's binary does not link
 *     libpython; fmu_runtime.c starts it (shared with the FMI 3.0 binary).
 *  2. No abort at exit: pythonfmu releases its interpreter state twice at exit (a C++
 *     static destructor, then a library destructor on the freed block). Releasing it once,
 *     from an atexit handler that runs before both, leaves them an empty pointer.
 *  3. The FMI calling sequence: every call is checked against the instance's state and
 *     the variable table (value reference, type, causality, variability; FMI 2.0 §4.2.4)
 *     and refused with fmi2Error and a logged message before Python sees it.
 *  4. fmi2Error: pythonfmu can only say fmi2Discard or fmi2Fatal. The slave writes its
 *     status into the shared block; this binary reads it after every call it forwards.
 *  5. Safe log messages: FMI hands the logger a printf format; pythonfmu passes the
 *     slave's text as that format, so every message gets its '%' escaped here.
 *  6. Port values from memory: after initialisation the Real inputs and outputs and the
 *     Integer/Boolean outputs live in a block shared with the Python slave, so their
 *     get/set calls never enter Python; doStep, parameters, states and strings do.
 *  7. FMU states wrapped with this model's GUID, mode and time; serialised with a header
 *     (magic, GUID, size, CRC-32), so a foreign or damaged state is refused as a whole.
 *  8. A short way into doStep: the slave hands this binary its step function, which is
 *     called directly (one Python call, no per-call name look-ups or log polling);
 *     queued log messages still go out through pythonfmu, right after the step. The
 *     binary checks that the Real inputs and outputs are finite (a C loop over their
 *     slots) and has the slave undo a step whose outputs are not.
 */
#define _GNU_SOURCE
#include <dlfcn.h>
#include <errno.h>
#include <math.h>
#include <pthread.h>
#include <stdarg.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <unistd.h>

#include "fmi2Functions.h"
#include "fmu_runtime.h" /* Python for hosts without one, resource paths, CRC-32 */

#include "model_table.h" /* MODEL_GUID, N_VARIABLES, VARIABLES[], N_PORTS, BLOCK_STATUS, BLOCK_SIZE */

#define REAL_LIBRARY "pythonfmu-export.so"
static const char *const TYPE_NAMES[] = {"Real", "Integer", "Boolean", "String"};
static const char *const CAUSALITY_NAMES[] = CAUSALITY_NAME_LIST;

/* ---- pythonfmu's binary ---------------------------------------------------------------- */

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

static pthread_mutex_t load_lock = PTHREAD_MUTEX_INITIALIZER;
/* pythonfmu creates a Python slave (fmi2Instantiate, fmi2Reset) without guarding against
 * other threads doing the same: hosts that create instances from several threads at once
 * lost one now and then ("the Python slave could not be created"). One at a time, then;
 * stepping stays concurrent (as concurrent as the GIL lets it be). */
static pthread_mutex_t create_lock = PTHREAD_MUTEX_INITIALIZER;
static void *real_library = NULL;

/* ---- instances ------------------------------------------------------------------------- */

typedef enum { MODE_INSTANTIATED, MODE_INITIALIZATION, MODE_STEP_COMPLETE, MODE_TERMINATED } Mode;
static const char *const MODE_NAMES[] = {"instantiated", "in initialization mode", "stepping", "terminated"};

/* A list of value references that a get or set served from the block: a host names the
 * same references from the same array every step (fmpy's, libcosim's and this project's
 * masters do), so the next call with that array compares its contents with the copy
 * (one memcmp) instead of checking every reference again, and copies values of
 * consecutive positions with one memcpy. */
#define PORT_LISTS 16
typedef struct {
    const fmi2ValueReference *vr; /* the host's array, NULL for an unused entry */
    size_t n;
    int type, setting;
    fmi2ValueReference *copy; /* its contents when checked */
    int first;                /* >= 0: the positions are first, first + 1, ...; else -1 */
} PortList;

typedef struct {
    fmi2Component inner;            /* pythonfmu's instance */
    fmi2CallbackFunctions host;     /* the host's callbacks */
    fmi2CallbackFunctions to_inner; /* ours, given to pythonfmu: its logger escapes '%' */
    char *name;
    Mode mode;
    double time;     /* where the last step ended (the start time before the first) */
    double *block;   /* [BLOCK_STATUS]: the slave's status of the last call; then the ports (model_table.h) */
    int attached;    /* the Python slave uses the block (else every call goes to Python) */
    PyObject *step;  /* the slave's step function (borrowed: the slave keeps it), or NULL */
    PyObject *refuse_step; /* the slave's function undoing the last step (borrowed) */
    PortList ports[PORT_LISTS]; /* the get/set lists last served from the block (see port_list) */
    int next_port_list;
} Instance;

/* The instance whose Python slave is being created on this thread (see fmi_adapter_block). */
static __thread Instance *instance_being_created = NULL;

/* Send text to the host's logger as a printf format that prints the text as written. */
static void log_text(const Instance *inst, fmi2Status status, const char *category, const char *text) {
    if (!inst->host.logger || !text) return;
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
    inst->host.logger(inst->host.componentEnvironment, inst->name, status, category, escaped);
    free(escaped);
}

static void inner_logger(fmi2ComponentEnvironment env, fmi2String name, fmi2Status status, fmi2String category,
                         fmi2String message, ...) {
    (void)name; /* pythonfmu passes its text with no arguments: it is the message itself */
    log_text((const Instance *)env, status, category ? category : "logAll", message);
}

static fmi2Status refuse(const Instance *inst, const char *call, const char *format, ...)
    __attribute__((format(printf, 3, 4)));
static fmi2Status refuse(const Instance *inst, const char *call, const char *format, ...) {
    char reason[6000], text[6200];
    va_list args;
    va_start(args, format);
    vsnprintf(reason, sizeof reason, format, args);
    va_end(args);
    snprintf(text, sizeof text, "%s: %s", call, reason);
    log_text(inst, fmi2Error, "logStatusError", text);
    return fmi2Error;
}

/* The worse of a forwarded call's status and the one the slave wrote into the block. */
static fmi2Status with_slave_status(const Instance *inst, fmi2Status status) {
    int flag = (int)inst->block[BLOCK_STATUS];
    return (flag > (int)status && flag <= fmi2Error) ? (fmi2Status)flag : status;
}
/* Every call on an instance starts here: a NULL instance is refused, not dereferenced. */
#define INSTANCE(c) Instance *inst = (c); if (!inst) return fmi2Error
#define FORWARD(inst, call) (inst->block[BLOCK_STATUS] = 0, with_slave_status(inst, call))

/* Load pythonfmu's binary from this library's own folder (once per process). */
static int load_real_library(char *error, size_t size) {
    if (real_library) return 1;
    void *lib = open_library_beside(REAL_LIBRARY, error, size);
    if (!lib) return 0;
#define RESOLVE(name) \
    if (!(real.name = (name##TYPE *)dlsym(lib, #name))) { \
        snprintf(error, size, "%s lacks %s", REAL_LIBRARY, #name); \
        return 0; \
    }
    FMI2_CS_FUNCTIONS(RESOLVE)
#undef RESOLVE
    real_library = lib;
    return 1;
}

/* Python's side of the shared block: the slave of the instance being created asks for it
 * (through ctypes) with the number of port values it expects; NULL if it does not match. */
double *fmi_adapter_block(size_t slots) {
    Instance *inst = instance_being_created;
    if (!inst || slots != BLOCK_SIZE - BLOCK_FIRST_PORT) return NULL;
    inst->attached = 1;
    return inst->block;
}

/* The block slots of the Real inputs and outputs (the same for every instance; found
 * once, under load_lock). */
static int real_inputs[BLOCK_SIZE], real_outputs[BLOCK_SIZE], n_real_inputs = -1, n_real_outputs = 0;

static void find_real_ports(void) {
    if (n_real_inputs >= 0) return;
    n_real_inputs = real_port_slots(VARIABLES, N_VARIABLES, CAUSALITY_INPUT, real_inputs);
    n_real_outputs = real_port_slots(VARIABLES, N_VARIABLES, CAUSALITY_OUTPUT, real_outputs);
}

/* The slave of the instance being created hands over two functions (see 8. above):
 * step(t, h, inputs_finite) -> int, bit 0 set if the step was refused, bit 1 if log
 * messages wait; inputs_finite = 1 tells the slave that every Real input is finite, so
 * its own input check can only pass and is skipped. The Real outputs are checked here
 * after the step; if one is not finite, refuse_step() undoes the step and says which. */
void fmi_adapter_step_function(PyObject *step, PyObject *refuse_step) {
    Instance *inst = instance_being_created;
    if (inst && inst->attached) inst->step = step, inst->refuse_step = refuse_step;
}

static void free_instance(Instance *inst) {
    for (int i = 0; i < PORT_LISTS; i++) free(inst->ports[i].copy);
    free(inst->name);
    free(inst->block);
    free(inst);
}

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation, const fmi2CallbackFunctions *functions,
                              fmi2Boolean visible, fmi2Boolean loggingOn) {
    Instance *inst = calloc(1, sizeof *inst);
    if (!inst) return NULL;
    inst->name = strdup(instanceName ? instanceName : "");
    inst->block = calloc(BLOCK_SIZE, sizeof(double));
    if (functions) inst->host = *functions;
    if (!inst->name || !inst->block || !functions) {
        free_instance(inst);
        return NULL;
    }
    inst->to_inner = inst->host;
    inst->to_inner.logger = inner_logger;
    inst->to_inner.componentEnvironment = inst;
    char error[6000] = "", resources[4096];
    int ok = 1;
    if (fmuType != fmi2CoSimulation) ok = 0, snprintf(error, sizeof error, "this FMU supports co-simulation only");
    else if (!fmuGUID || strcmp(fmuGUID, MODEL_GUID))
        ok = 0, snprintf(error, sizeof error, "GUID %s does not match this FMU's %s", fmuGUID ? fmuGUID : "(null)",
                         MODEL_GUID);
    else if (!resource_path(fmuResourceLocation, resources, sizeof resources, 0))
        ok = 0, snprintf(error, sizeof error, "resource location %s is not a file URI",
                         fmuResourceLocation ? fmuResourceLocation : "(null)");
    else if (!is_folder(resources))
        ok = 0, snprintf(error, sizeof error, "resource location %s names no folder (decoded: %s)", fmuResourceLocation,
                         resources);
    if (ok) {
        pthread_mutex_lock(&load_lock);
        ok = ensure_python(resources, error, sizeof error) && load_real_library(error, sizeof error);
        find_real_ports();
        pthread_mutex_unlock(&load_lock);
    }
    if (ok) {
        /* pythonfmu takes the location as a path behind "file://" and decodes nothing: give
         * it the decoded path (percent-encoded UTF-8, a literal %, spaces) */
        char location[4200];
        snprintf(location, sizeof location, "file://%s", resources);
        pthread_mutex_lock(&create_lock);
        instance_being_created = inst;
        inst->inner = real.fmi2Instantiate(instanceName, fmuType, fmuGUID, location, &inst->to_inner, visible,
                                           loggingOn);
        instance_being_created = NULL;
        pthread_mutex_unlock(&create_lock);
        if (!inst->inner) ok = 0, snprintf(error, sizeof error, "the Python slave could not be created");
    }
    if (!ok) {
        refuse(inst, "fmi2Instantiate", "%s", error);
        free_instance(inst);
        return NULL;
    }
    return inst;
}

void fmi2FreeInstance(fmi2Component c) {
    Instance *inst = c;
    if (!inst) return;
    real.fmi2FreeInstance(inst->inner);
    free_instance(inst);
}

/* ---- the calling sequence ---------------------------------------------------------------- */

static int allowed(Instance *inst, const char *call, int modes) {
    if (modes & (1 << inst->mode)) return 1;
    refuse(inst, call, "not allowed when the FMU is %s", MODE_NAMES[inst->mode]);
    return 0;
}
#define IN(mode) (1 << (mode))
#define ANY_MODE (IN(MODE_INSTANTIATED) | IN(MODE_INITIALIZATION) | IN(MODE_STEP_COMPLETE) | IN(MODE_TERMINATED))

/* May this variable be set now (FMI 2.0 §4.2.4, footnotes 1, 3 and 6)? NULL if so. */
static const char *set_refusal(const Instance *inst, const VariableInfo *v) {
    int parameter = v->causality == CAUSALITY_PARAMETER, input = v->causality == CAUSALITY_INPUT;
    if (!parameter && !input) return "its causality forbids setting it";
    if (inst->mode == MODE_STEP_COMPLETE && parameter && v->variability != VARIABILITY_TUNABLE)
        return "it is a fixed parameter, settable only before fmi2ExitInitializationMode";
    if (inst->mode == MODE_TERMINATED) return "the FMU is terminated";
    return NULL;
}

/* Check every value reference of a get/set call; 1 if all may be served now. */
static int check_access(Instance *inst, const char *call, int type, int setting, const fmi2ValueReference vr[],
                        size_t n, const void *values) {
    if (n > 0 && (!vr || !values)) {
        refuse(inst, call, "NULL value reference or value array for %zu values", n);
        return 0;
    }
    for (size_t i = 0; i < n; i++) {
        if (vr[i] >= N_VARIABLES) {
            refuse(inst, call, "value reference %u is not a variable of this FMU (it has 0..%d)", vr[i],
                   N_VARIABLES - 1);
            return 0;
        }
        const VariableInfo *v = &VARIABLES[vr[i]];
        if (v->type != type) {
            refuse(inst, call, "value reference %u (%s) is a %s variable, not %s", vr[i], v->name,
                   TYPE_NAMES[v->type], TYPE_NAMES[type]);
            return 0;
        }
        const char *why = setting ? set_refusal(inst, v) : NULL;
        if (why) {
            refuse(inst, call, "cannot set %s (%s %s): %s", v->name, CAUSALITY_NAMES[v->causality],
                   TYPE_NAMES[v->type], why);
            return 0;
        }
    }
    return 1;
}

/* 1 if every value reference is a port in the block and the block is authoritative now
 * (after initialisation; inputs also before it, since the slave reads them there). */
static int from_block(const Instance *inst, const fmi2ValueReference vr[], size_t n, int setting) {
    if (!inst->attached) return 0;
    if (!(inst->mode == MODE_STEP_COMPLETE || inst->mode == MODE_TERMINATED || setting)) return 0;
    for (size_t i = 0; i < n; i++)
        if (vr[i] >= N_VARIABLES || VARIABLES[vr[i]].position < 0) return 0;
    return 1;
}

/* The common case of the two above, checked in one pass: every value reference a port of
 * this type in the block, after initialisation, and an input if setting. Then every check
 * of check_access passes and from_block holds (a master's get and set of every step). */
static int block_ports(const Instance *inst, int type, int setting, const fmi2ValueReference vr[], size_t n) {
    for (size_t i = 0; i < n; i++) {
        if (vr[i] >= N_VARIABLES) return 0;
        const VariableInfo *v = &VARIABLES[vr[i]];
        if (v->type != type || v->position < 0 || (setting && v->causality != CAUSALITY_INPUT)) return 0;
    }
    return 1;
}

/* The kept list for a get or set that block_ports admits (checked once, see PortList), or
 * NULL: not such a call (check_access then says why, or the call goes to Python), or no
 * memory to keep it (block_ports' answer stands: *served). */
static const PortList *port_list(Instance *inst, int type, int setting, const fmi2ValueReference vr[], size_t n,
                                 const void *values, int *served) {
    *served = 0;
    if (!inst->attached || inst->mode != MODE_STEP_COMPLETE || n == 0 || !vr || !values) return NULL;
    for (int i = 0; i < PORT_LISTS; i++) {
        const PortList *kept = &inst->ports[i];
        if (kept->vr == vr && kept->n == n && kept->type == type && kept->setting == setting &&
            !memcmp(kept->copy, vr, n * sizeof *vr))
            return *served = 1, kept;
    }
    if (!(*served = block_ports(inst, type, setting, vr, n))) return NULL;
    PortList *entry = &inst->ports[inst->next_port_list];
    fmi2ValueReference *copy = realloc(entry->copy, n * sizeof *vr);
    if (!copy) return NULL;
    memcpy(copy, vr, n * sizeof *vr);
    int first = VARIABLES[vr[0]].position;
    for (size_t i = 1; i < n && first >= 0; i++)
        if (VARIABLES[vr[i]].position != first + (int)i) first = -1;
    *entry = (PortList){vr, n, type, setting, copy, first};
    inst->next_port_list = (inst->next_port_list + 1) % PORT_LISTS;
    return entry;
}

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean loggingOn, size_t n, const fmi2String categories[]) {
    INSTANCE(c);
    return FORWARD(inst, real.fmi2SetDebugLogging(inst->inner, loggingOn, n, categories));
}

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean toleranceDefined, fmi2Real tolerance,
                               fmi2Real startTime, fmi2Boolean stopTimeDefined, fmi2Real stopTime) {
    INSTANCE(c);
    if (!allowed(inst, "fmi2SetupExperiment", IN(MODE_INSTANTIATED))) return fmi2Error;
    if (!isfinite(startTime))
        return refuse(inst, "fmi2SetupExperiment", "start time %g is not finite", startTime);
    if (stopTimeDefined && !(stopTime >= startTime))
        return refuse(inst, "fmi2SetupExperiment", "stop time %g is before the start time %g", stopTime, startTime);
    fmi2Status status = FORWARD(inst, real.fmi2SetupExperiment(inst->inner, toleranceDefined, tolerance, startTime,
                                                               stopTimeDefined, stopTime));
    if (status <= fmi2Warning) inst->time = startTime;
    return status;
}

/* The mode a forwarded call leads to if it succeeded; a refused call changes nothing. */
static fmi2Status then_mode(Instance *inst, fmi2Status status, Mode next) {
    if (status <= fmi2Warning) inst->mode = next;
    return status;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c) {
    INSTANCE(c);
    if (!allowed(inst, "fmi2EnterInitializationMode", IN(MODE_INSTANTIATED))) return fmi2Error;
    return then_mode(inst, FORWARD(inst, real.fmi2EnterInitializationMode(inst->inner)), MODE_INITIALIZATION);
}

fmi2Status fmi2ExitInitializationMode(fmi2Component c) {
    INSTANCE(c);
    if (!allowed(inst, "fmi2ExitInitializationMode", IN(MODE_INITIALIZATION))) return fmi2Error;
    /* refused: still in initialisation mode, so the parameters may be corrected */
    return then_mode(inst, FORWARD(inst, real.fmi2ExitInitializationMode(inst->inner)), MODE_STEP_COMPLETE);
}

/* doStep through the slave's step function (see 8. above). A Python exception cannot
 * escape the slave's guard; were one to, it is cleared here and the step refused. */
static fmi2Status step_directly(Instance *inst, double t, double h) {
    inst->block[BLOCK_STATUS] = 0;
    long outcome = call_step(inst->step, inst->refuse_step, t, h,
                             slots_finite(inst->block, real_inputs, n_real_inputs), inst->block, BLOCK_STATUS,
                             real_outputs, n_real_outputs, fmi2Error);
    fmi2Status status = outcome < 0 ? refuse(inst, "fmi2DoStep", "the slave's step function failed unexpectedly")
                        : with_slave_status(inst, (outcome & STEP_REFUSED) ? fmi2Discard : fmi2OK);
    if (outcome > 0 && (outcome & STEP_LOGGED)) {
        /* pythonfmu sends the slave's queued messages after every call it forwards: a get
         * of no variables is the cheapest one */
        fmi2ValueReference no_reference = 0;
        fmi2Real no_value = 0.0;
        real.fmi2GetReal(inst->inner, &no_reference, 0, &no_value);
        inst->block[BLOCK_STATUS] = 0;
    }
    return status;
}

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real currentCommunicationPoint, fmi2Real communicationStepSize,
                      fmi2Boolean noSetFMUStatePriorToCurrentPoint) {
    INSTANCE(c);
    const double t = currentCommunicationPoint, h = communicationStepSize;
    if (inst->mode != MODE_STEP_COMPLETE) {
        return refuse(inst, "fmi2DoStep", "not allowed when the FMU is %s%s", MODE_NAMES[inst->mode],
                      inst->mode < MODE_STEP_COMPLETE ? " (call fmi2ExitInitializationMode first)" : "");
    }
    if (!(h > 0) || !isfinite(h))
        return refuse(inst, "fmi2DoStep", "step size %.17g at t = %.17g must be finite and > 0", h, t);
    if (!isfinite(t) || fabs(t - inst->time) > 1e-9 * fmax(1.0, fabs(inst->time)))
        return refuse(inst, "fmi2DoStep", "communication point %.17g is not where the last step ended (%.17g)", t,
                      inst->time);
    fmi2Status status = inst->step ? step_directly(inst, t, h)
                                   : FORWARD(inst, real.fmi2DoStep(inst->inner, t, h, noSetFMUStatePriorToCurrentPoint));
    if (status <= fmi2Warning) inst->time = t + h;
    return status;
}

fmi2Status fmi2Terminate(fmi2Component c) {
    INSTANCE(c);
    if (!allowed(inst, "fmi2Terminate", IN(MODE_STEP_COMPLETE))) return fmi2Error;
    fmi2Status status = FORWARD(inst, real.fmi2Terminate(inst->inner));
    inst->mode = MODE_TERMINATED;
    return status;
}

fmi2Status fmi2Reset(fmi2Component c) {
    INSTANCE(c);
    pthread_mutex_lock(&create_lock);
    instance_being_created = inst; /* pythonfmu creates the Python slave anew */
    inst->attached = 0;
    inst->step = inst->refuse_step = NULL;
    fmi2Status status = FORWARD(inst, real.fmi2Reset(inst->inner));
    instance_being_created = NULL;
    pthread_mutex_unlock(&create_lock);
    if (status <= fmi2Warning) inst->mode = MODE_INSTANTIATED, inst->time = 0.0;
    return status;
}

/* Get/set: the block serves ports after initialisation; the rest goes to Python. */
#define GETTER(Kind, TYPE, C_TYPE, FROM_DOUBLE) \
    fmi2Status fmi2Get##Kind(fmi2Component c, const fmi2ValueReference vr[], size_t n, C_TYPE value[]) { \
        INSTANCE(c); \
        int served; \
        const PortList *kept = port_list(inst, TYPE, 0, vr, n, value, &served); \
        if (kept && kept->first >= 0) { \
            const double *from = inst->block + kept->first; \
            for (size_t i = 0; i < n; i++) value[i] = FROM_DOUBLE(from[i]); \
            return fmi2OK; \
        } \
        if (!served && !check_access(inst, "fmi2Get" #Kind, TYPE, 0, vr, n, value)) return fmi2Error; \
        if (served || from_block(inst, vr, n, 0)) { \
            for (size_t i = 0; i < n; i++) value[i] = FROM_DOUBLE(inst->block[VARIABLES[vr[i]].position]); \
            return fmi2OK; \
        } \
        return FORWARD(inst, real.fmi2Get##Kind(inst->inner, vr, n, value)); \
    }
#define AS_REAL(x) (x)
#define AS_INTEGER(x) ((fmi2Integer)(x))
#define AS_BOOLEAN(x) ((x) != 0.0 ? fmi2True : fmi2False)
GETTER(Real, TYPE_REAL, fmi2Real, AS_REAL)
GETTER(Integer, TYPE_INTEGER, fmi2Integer, AS_INTEGER)
GETTER(Boolean, TYPE_BOOLEAN, fmi2Boolean, AS_BOOLEAN)

fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2String value[]) {
    INSTANCE(c);
    if (!check_access(inst, "fmi2GetString", TYPE_STRING, 0, vr, n, value)) return fmi2Error;
    return FORWARD(inst, real.fmi2GetString(inst->inner, vr, n, value));
}

fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Real value[]) {
    INSTANCE(c);
    int served;
    const PortList *kept = port_list(inst, TYPE_REAL, 1, vr, n, value, &served);
    if (kept && kept->first >= 0) {
        memcpy(inst->block + kept->first, value, n * sizeof *value);
        return fmi2OK;
    }
    if (!served && !check_access(inst, "fmi2SetReal", TYPE_REAL, 1, vr, n, value)) return fmi2Error;
    if (served || from_block(inst, vr, n, 1)) { /* only inputs have positions among settable variables */
        for (size_t i = 0; i < n; i++) inst->block[VARIABLES[vr[i]].position] = value[i];
        return fmi2OK;
    }
    return FORWARD(inst, real.fmi2SetReal(inst->inner, vr, n, value));
}

#define SETTER(Kind, TYPE, C_TYPE) \
    fmi2Status fmi2Set##Kind(fmi2Component c, const fmi2ValueReference vr[], size_t n, const C_TYPE value[]) { \
        INSTANCE(c); \
        if (!check_access(inst, "fmi2Set" #Kind, TYPE, 1, vr, n, value)) return fmi2Error; \
        return FORWARD(inst, real.fmi2Set##Kind(inst->inner, vr, n, value)); \
    }
SETTER(Integer, TYPE_INTEGER, fmi2Integer)
SETTER(Boolean, TYPE_BOOLEAN, fmi2Boolean)
SETTER(String, TYPE_STRING, fmi2String)

/* ---- FMU states -------------------------------------------------------------------------- */

#define STATE_MAGIC 0x534b4a52u /* "RJKS" */
typedef struct {
    uint32_t magic;
    char guid[64];
    Mode mode;
    double time;
    fmi2FMUstate inner; /* pythonfmu's state (a Python object) */
} State;

static State *own_state(Instance *inst, const char *call, fmi2FMUstate state) {
    State *s = state;
    if (!s || s->magic != STATE_MAGIC) {
        refuse(inst, call, "%s is not an FMU state made by fmi2GetFMUstate or fmi2DeSerializeFMUstate",
               s ? "the state" : "a NULL state");
        return NULL;
    }
    if (strcmp(s->guid, MODEL_GUID)) {
        refuse(inst, call, "the state belongs to another FMU (GUID %.40s), not to this one (%s)", s->guid, MODEL_GUID);
        return NULL;
    }
    return s;
}

fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *state) {
    INSTANCE(c);
    if (!state) return refuse(inst, "fmi2GetFMUstate", "NULL state pointer");
    State *s = *state ? own_state(inst, "fmi2GetFMUstate", *state) : calloc(1, sizeof(State));
    if (!s) return *state ? fmi2Error : refuse(inst, "fmi2GetFMUstate", "out of memory");
    fmi2FMUstate inner = NULL;
    fmi2Status status = FORWARD(inst, real.fmi2GetFMUstate(inst->inner, &inner));
    if (status > fmi2Warning) {
        if (inner) real.fmi2FreeFMUstate(inst->inner, &inner);
        if (!*state) free(s);
        return status;
    }
    if (s->inner) real.fmi2FreeFMUstate(inst->inner, &s->inner); /* a state given to be overwritten */
    s->magic = STATE_MAGIC;
    snprintf(s->guid, sizeof s->guid, "%s", MODEL_GUID);
    s->mode = inst->mode;
    s->time = inst->time;
    s->inner = inner;
    *state = s;
    return status;
}

fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate state) {
    INSTANCE(c);
    State *s = own_state(inst, "fmi2SetFMUstate", state);
    if (!s) return fmi2Error;
    fmi2Status status = FORWARD(inst, real.fmi2SetFMUstate(inst->inner, s->inner));
    if (status <= fmi2Warning) inst->mode = s->mode, inst->time = s->time;
    return status;
}

fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *state) {
    INSTANCE(c);
    if (!state || !*state) return fmi2OK;
    State *s = own_state(inst, "fmi2FreeFMUstate", *state);
    if (!s) return fmi2Error;
    fmi2Status status = real.fmi2FreeFMUstate(inst->inner, &s->inner);
    s->magic = 0;
    free(s);
    *state = NULL;
    return status;
}

/* Serialised: the header of fmu_runtime.h (magic, GUID, mode, time, size, CRC-32), then the
 * library's payload. */

fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate state, size_t *size) {
    INSTANCE(c);
    State *s = own_state(inst, "fmi2SerializedFMUstateSize", state);
    if (!s || !size) return fmi2Error;
    size_t payload = 0;
    fmi2Status status = FORWARD(inst, real.fmi2SerializedFMUstateSize(inst->inner, s->inner, &payload));
    if (status > fmi2Warning) return status;
    if (payload == 0) return refuse(inst, "fmi2SerializedFMUstateSize", "the slave could not serialise its state");
    *size = STATE_HEADER_SIZE + payload;
    return status;
}

fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate state, fmi2Byte bytes[], size_t size) {
    INSTANCE(c);
    State *s = own_state(inst, "fmi2SerializeFMUstate", state);
    if (!s) return fmi2Error;
    if (!bytes || size <= STATE_HEADER_SIZE) return refuse(inst, "fmi2SerializeFMUstate", "buffer of %zu bytes too small", size);
    uint64_t payload = size - STATE_HEADER_SIZE;
    unsigned char *out = (unsigned char *)bytes;
    fmi2Status status = FORWARD(inst, real.fmi2SerializeFMUstate(inst->inner, s->inner, (fmi2Byte *)out + STATE_HEADER_SIZE,
                                                                 payload));
    if (status > fmi2Warning) return status;
    state_header_write(out, STATE_MAGIC, s->guid, (uint32_t)s->mode, s->time, payload);
    return status;
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte bytes[], size_t size, fmi2FMUstate *state) {
    INSTANCE(c);
    const char *call = "fmi2DeSerializeFMUstate";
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
        return refuse(inst, call, "the state belongs to another FMU (GUID %.40s), not %s", found, MODEL_GUID);
    case STATE_DAMAGED: return refuse(inst, call, "the serialised state is damaged (size or checksum do not match)");
    case STATE_FITS: break;
    }
    State *s = *state ? own_state(inst, call, *state) : calloc(1, sizeof(State));
    if (!s) return *state ? fmi2Error : refuse(inst, call, "out of memory");
    fmi2FMUstate inner = NULL;
    fmi2Status status = FORWARD(inst, real.fmi2DeSerializeFMUstate(inst->inner, bytes + STATE_HEADER_SIZE, payload, &inner));
    if (status > fmi2Warning) {
        if (inner) real.fmi2FreeFMUstate(inst->inner, &inner);
        if (!*state) free(s);
        return status;
    }
    if (s->inner) real.fmi2FreeFMUstate(inst->inner, &s->inner);
    s->magic = STATE_MAGIC;
    snprintf(s->guid, sizeof s->guid, "%s", MODEL_GUID);
    s->mode = (Mode)mode;
    s->time = time;
    s->inner = inner;
    *state = s;
    return status;
}

/* ---- not supported by co-simulation with pythonfmu -------------------------------------- */

static fmi2Status unsupported(fmi2Component c, const char *call) {
    INSTANCE(c);
    return refuse(inst, call, "not supported by this FMU (its capability flags say so)");
}
fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference vUnknown[], size_t nUnknown,
                                        const fmi2ValueReference vKnown[], size_t nKnown,
                                        const fmi2Real dvKnown[], fmi2Real dvUnknown[]) {
    (void)vUnknown, (void)nUnknown, (void)vKnown, (void)nKnown, (void)dvKnown, (void)dvUnknown;
    return unsupported(c, "fmi2GetDirectionalDerivative");
}
fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                                       const fmi2Integer order[], const fmi2Real value[]) {
    (void)vr, (void)n, (void)order, (void)value;
    return unsupported(c, "fmi2SetRealInputDerivatives");
}
fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                                        const fmi2Integer order[], fmi2Real value[]) {
    (void)vr, (void)n, (void)order, (void)value;
    return unsupported(c, "fmi2GetRealOutputDerivatives");
}
fmi2Status fmi2CancelStep(fmi2Component c) { return unsupported(c, "fmi2CancelStep"); }

/* doStep always completes before it returns, so there is never a pending status. */
fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *v) {
    (void)s, (void)v;
    return unsupported(c, "fmi2GetStatus");
}
fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *v) {
    INSTANCE(c);
    if (s == fmi2LastSuccessfulTime && v) {
        *v = inst->time;
        return fmi2OK;
    }
    return unsupported(c, "fmi2GetRealStatus");
}
fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer *v) {
    (void)s, (void)v;
    return unsupported(c, "fmi2GetIntegerStatus");
}
fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *v) {
    (void)s, (void)v;
    return unsupported(c, "fmi2GetBooleanStatus");
}
fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *v) {
    (void)s, (void)v;
    return unsupported(c, "fmi2GetStringStatus");
}
