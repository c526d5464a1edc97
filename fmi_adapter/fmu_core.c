/* The version-neutral core of the FMU binaries: see fmu_core.h. */
#define _GNU_SOURCE
#include "fmu_core.h"

#include <math.h>
#include <pthread.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

/* What the versions call things, in the messages the core writes. */
#if FMI_VERSION == 2
#define PREFIX "fmi2"
static const char *const TYPE_NAMES[] = {"Real", "Integer", "Boolean", "String"};
static const char *const MODE_NAMES[] = {"instantiated", "in initialization mode", "stepping", "terminated"};
#define TOKEN_NAME "GUID"
#define TOKEN_IN_FULL "GUID"
#define STATE_CALLS "fmi2GetFMUstate or fmi2DeSerializeFMUstate"
#define STATE_MAGIC 0x534b4a52u /* "RJKS" */
#else
#define PREFIX "fmi3"
static const char *const TYPE_NAMES[] = {"Float64", "Int32", "Boolean", "String"};
static const char *const MODE_NAMES[] = {"instantiated", "in initialization mode", "in step mode", "terminated"};
#define TOKEN_NAME "token"
#define TOKEN_IN_FULL "instantiation token"
#define STATE_CALLS "fmi3GetFMUState or fmi3DeserializeFMUState"
#define STATE_MAGIC 0x334b4a52u /* "RJK3" */
#endif
static const char *const CAUSALITY_NAMES[] = CAUSALITY_NAME_LIST;
#define REAL_LIBRARY "pythonfmu-export.so"

/* ---- instances ------------------------------------------------------------------------- */

static pthread_mutex_t load_lock = PTHREAD_MUTEX_INITIALIZER;
/* The libraries create a Python slave (instantiate, reset) without guarding against other
 * threads doing the same: hosts that create instances from several threads at once lost
 * one now and then ("the Python slave could not be created"). One at a time, then;
 * stepping stays concurrent (as concurrent as the GIL lets it be). */
static pthread_mutex_t create_lock = PTHREAD_MUTEX_INITIALIZER;
static void *real_library = NULL;

/* The instance whose Python slave is being created on this thread (see fmi_adapter_block). */
static __thread Instance *instance_being_created = NULL;

/* The block slots of the Real inputs and outputs (the same for every instance; found
 * once, under load_lock). */
static int real_inputs[BLOCK_SIZE], real_outputs[BLOCK_SIZE], n_real_inputs = -1, n_real_outputs = 0;

Instance *instance_new(const char *name, void *host) {
    Instance *inst = calloc(1, sizeof *inst);
    if (!inst) return free(host), NULL;
    inst->host = host;
    inst->name = strdup(name ? name : "");
    inst->block = calloc(BLOCK_SIZE, sizeof(double));
    if (!inst->host || !inst->name || !inst->block) {
        instance_free(inst);
        return NULL;
    }
    return inst;
}

void instance_free(Instance *inst) {
    if (inst->inner) library_free_instance(inst);
    for (int i = 0; i < PORT_LISTS; i++) free(inst->ports[i].copy);
    free(inst->name);
    free(inst->block);
    free(inst->host);
    free(inst);
}

/* Load the library's binary from this library's own folder (once per process). */
static int load_real_library(char *error, size_t size) {
    if (real_library) return 1;
    void *lib = open_library_beside(REAL_LIBRARY, error, size);
    if (!lib || !library_resolve(lib, error, size)) return 0;
    real_library = lib;
    return 1;
}

int token_matches(const char *token, char *error, size_t size) {
    if (token && !strcmp(token, MODEL_GUID)) return 1;
    snprintf(error, size, TOKEN_IN_FULL " %s does not match this FMU's %s", token ? token : "(null)", MODEL_GUID);
    return 0;
}

double *fmi_adapter_block(size_t slots);
void fmi_adapter_step_function(PyObject *step, PyObject *refuse_step);
void fmi_adapter_setup_function(PyObject *setup);

int start_runtime(const char *resources, char *error, size_t size) {
    static int published = 0; /* this binary's functions, for a slave in the runtime's namespace */
    pthread_mutex_lock(&load_lock);
    enter_runtime_thread();
    int ok = ensure_python(resources, error, size) && load_real_library(error, size);
    if (ok && !published && in_runtime_namespace()) {
        ok = publish_binary_functions((void *)fmi_adapter_block, (void *)fmi_adapter_step_function,
                                      (void *)fmi_adapter_setup_function, error, size);
        published = ok;
    }
    if (ok && n_real_inputs < 0) {
        n_real_inputs = real_port_slots(VARIABLES, N_VARIABLES, CAUSALITY_INPUT, real_inputs);
        n_real_outputs = real_port_slots(VARIABLES, N_VARIABLES, CAUSALITY_OUTPUT, real_outputs);
    }
    pthread_mutex_unlock(&load_lock);
    return ok;
}

void creation_begin(Instance *inst) {
    pthread_mutex_lock(&create_lock);
    instance_being_created = inst;
}

void creation_end(void) {
    instance_being_created = NULL;
    pthread_mutex_unlock(&create_lock);
}

/* Python's side of the shared block: the slave of the instance being created asks for it
 * (through ctypes) with the number of port values it expects; NULL if it does not match. */
double *fmi_adapter_block(size_t slots) {
    Instance *inst = instance_being_created;
    if (!inst || slots != BLOCK_SIZE - BLOCK_FIRST_PORT) return NULL;
    inst->attached = 1;
    return inst->block;
}

/* The slave of the instance being created hands over two functions (see 7. in
 * fmu_core.h): step(t, h, inputs_finite) -> int, bit 0 set if the step was refused, bit 1
 * if log messages wait; inputs_finite = 1 tells the slave that every Real input is
 * finite, so its own input check can only pass and is skipped. refuse_step() undoes a
 * step whose outputs are not finite and says which. */
void fmi_adapter_step_function(PyObject *step, PyObject *refuse_step) {
    Instance *inst = instance_being_created;
    if (inst && inst->attached) inst->step = step, inst->refuse_step = refuse_step;
}

/* setup(start_time): pythonfmu3 passes no start time to the slave; the FMI 3.0 entry
 * does (pythonfmu's setupExperiment does it for FMI 2.0). */
void fmi_adapter_setup_function(PyObject *setup) {
    Instance *inst = instance_being_created;
    if (inst && inst->attached) inst->setup = setup;
}

/* ---- refusals and the library's status ---------------------------------------------------- */

Status refuse(const Instance *inst, const char *call, const char *format, ...) {
    char reason[6000], text[6200];
    va_list args;
    va_start(args, format);
    vsnprintf(reason, sizeof reason, format, args);
    va_end(args);
    snprintf(text, sizeof text, "%s: %s", call, reason);
    host_log(inst, STATUS_ERROR, "logStatusError", text);
    return STATUS_ERROR;
}

Status with_slave_status(const Instance *inst, Status status) {
    int flag = (int)inst->block[BLOCK_STATUS];
    return (flag > (int)status && flag <= STATUS_ERROR) ? (Status)flag : status;
}

int allowed(const Instance *inst, const char *call, int modes) {
    if (modes & IN(inst->mode)) return 1;
    refuse(inst, call, "not allowed when the FMU is %s", MODE_NAMES[inst->mode]);
    return 0;
}

Status then_mode(Instance *inst, Status status, Mode next) {
    if (status <= STATUS_WARNING) inst->mode = next;
    return status;
}

Status unsupported(const Instance *inst, const char *call, const char *why) {
    return refuse(inst, call, "not supported by this FMU: %s", why);
}

/* ---- the calling sequence ---------------------------------------------------------------- */

Status check_experiment(const Instance *inst, const char *call, double start, int stop_defined, double stop) {
    if (!isfinite(start)) return refuse(inst, call, "start time %g is not finite", start);
    if (stop_defined && !(stop >= start)) return refuse(inst, call, "stop time %g is before the start time %g", stop, start);
    return STATUS_OK;
}

int pass_start_time(Instance *inst, double start) {
    inst->block[BLOCK_STATUS] = 0;
    PyGILState_STATE gil = python.PyGILState_Ensure();
    PyObject *t = python.PyFloat_FromDouble(start);
    PyObject *result = t ? python.PyObject_CallFunctionObjArgs(inst->setup, t, NULL) : NULL;
    if (!result) python.PyErr_Clear();
    else python.Py_DecRef(result);
    if (t) python.Py_DecRef(t);
    python.PyGILState_Release(gil);
    return result != NULL && inst->block[BLOCK_STATUS] < STATUS_ERROR;
}

Status exit_initialization(Instance *inst, const char *call) {
    if (!allowed(inst, call, IN(MODE_INITIALIZATION))) return STATUS_ERROR;
    /* refused: still in initialisation mode, so the parameters may be corrected */
    return then_mode(inst, FORWARD(inst, library_exit_initialization(inst)), MODE_STEP);
}

/* doStep through the slave's step function (see 7. in fmu_core.h). A Python exception
 * cannot escape the slave's guard; were one to, it is cleared and the step refused. */
static Status step_directly(Instance *inst, const char *call, double t, double h) {
    inst->block[BLOCK_STATUS] = 0;
    long outcome = call_step(inst->step, inst->refuse_step, t, h, slots_finite(inst->block, real_inputs, n_real_inputs),
                             inst->block, BLOCK_STATUS, real_outputs, n_real_outputs, STATUS_ERROR);
    Status status = outcome < 0 ? refuse(inst, call, "the slave's step function failed unexpectedly")
                                : with_slave_status(inst, (outcome & STEP_REFUSED) ? STATUS_DISCARD : STATUS_OK);
    if (outcome > 0 && (outcome & STEP_LOGGED)) {
        library_flush_log(inst);
        inst->block[BLOCK_STATUS] = 0;
    }
    return status;
}

Status do_step(Instance *inst, const char *call, double t, double h) {
    if (inst->mode != MODE_STEP) {
        return refuse(inst, call, "not allowed when the FMU is %s%s", MODE_NAMES[inst->mode],
                      inst->mode < MODE_STEP ? " (call " PREFIX "ExitInitializationMode first)" : "");
    }
    if (!(h > 0) || !isfinite(h)) return refuse(inst, call, "step size %.17g at t = %.17g must be finite and > 0", h, t);
    if (!isfinite(t) || fabs(t - inst->time) > 1e-9 * fmax(1.0, fabs(inst->time)))
        return refuse(inst, call, "communication point %.17g is not where the last step ended (%.17g)", t, inst->time);
    Status status = inst->step ? step_directly(inst, call, t, h) : FORWARD(inst, library_do_step(inst, t, h));
    if (status <= STATUS_WARNING) inst->time = t + h;
    return status;
}

Status terminate(Instance *inst, const char *call) {
    if (!allowed(inst, call, IN(MODE_STEP))) return STATUS_ERROR;
    Status status = FORWARD(inst, library_terminate(inst));
    inst->mode = MODE_TERMINATED;
    return status;
}

Status reset(Instance *inst, const char *call, int need_attached) {
    creation_begin(inst); /* the library creates the Python slave anew */
    inst->attached = 0;
    inst->step = inst->refuse_step = inst->setup = NULL;
    Status status = FORWARD(inst, library_reset(inst));
    creation_end();
    if (status <= STATUS_WARNING && need_attached && !(inst->attached && inst->step && inst->setup))
        status = refuse(inst, call, "the new Python slave did not attach to this binary");
    if (status <= STATUS_WARNING) inst->mode = MODE_INSTANTIATED, inst->time = 0.0;
    return status;
}

/* ---- get and set ------------------------------------------------------------------------- */

/* May this variable be set now (FMI 2.0 section 4.2.4, FMI 3.0's state machine)? NULL if so. */
static const char *set_refusal(const Instance *inst, const VariableInfo *v) {
    int parameter = v->causality == CAUSALITY_PARAMETER, input = v->causality == CAUSALITY_INPUT;
    if (!parameter && !input) return "its causality forbids setting it";
    if (inst->mode == MODE_STEP && parameter && v->variability != VARIABILITY_TUNABLE)
        return "it is a fixed parameter, settable only before " PREFIX "ExitInitializationMode";
    if (inst->mode == MODE_TERMINATED) return "the FMU is terminated";
    return NULL;
}

/* One value reference of a get or set; 1 if it may be served now. */
static int check_reference(const Instance *inst, const char *call, int type, int setting, unsigned int vr) {
    if (vr >= N_VARIABLES) {
        refuse(inst, call, "value reference %u is not a variable of this FMU (it has 0..%d)", vr, N_VARIABLES - 1);
        return 0;
    }
    const VariableInfo *v = &VARIABLES[vr];
    if (v->type != type) {
        /* type -1: a type this FMU has no variable of, named after the call (fmi3GetFloat32: Float32) */
        refuse(inst, call, "value reference %u (%s) is a %s variable, not %s", vr, v->name, TYPE_NAMES[v->type],
               type >= 0 ? TYPE_NAMES[type] : call + 7);
        return 0;
    }
    const char *why = setting ? set_refusal(inst, v) : NULL;
    if (why) {
        refuse(inst, call, "cannot set %s (%s %s): %s", v->name, CAUSALITY_NAMES[v->causality], TYPE_NAMES[v->type],
               why);
        return 0;
    }
    return 1;
}

int check_access(const Instance *inst, const char *call, int type, int setting, const unsigned int vr[], size_t n,
                 const void *values, size_t n_values) {
    if (!allowed(inst, call, setting ? SET_MODES : GET_MODES)) return 0;
    if ((n > 0 && !vr) || (n_values > 0 && !values)) {
        refuse(inst, call, "NULL value reference or value array (%zu references, %zu values)", n, n_values);
        return 0;
    }
    size_t held = 0;
    for (size_t i = 0; i < n; i++) {
        if (!check_reference(inst, call, type, setting, vr[i])) return 0;
        held += (size_t)VARIABLES[vr[i]].size;
    }
    if (held != n_values) {
        refuse(inst, call, "%zu values given for %zu value references that hold %zu", n_values, n, held);
        return 0;
    }
    return 1;
}

/* 1 if every value reference is a port in the block and the block is authoritative now
 * (after initialisation; inputs also before it, since the slave reads them there). */
static int from_block(const Instance *inst, const unsigned int vr[], size_t n, int setting) {
    if (!inst->attached) return 0;
    if (!(inst->mode == MODE_STEP || inst->mode == MODE_TERMINATED || setting)) return 0;
    for (size_t i = 0; i < n; i++)
        if (VARIABLES[vr[i]].position < 0) return 0;
    return 1;
}

/* The common case of the two above, checked in one pass: every value reference a port of
 * this type in the block, holding n_values in all, and an input if setting. Then every
 * check of check_access passes and from_block holds (a master's get and set of every step). */
static int block_ports(int type, int setting, const unsigned int vr[], size_t n, size_t n_values) {
    size_t held = 0;
    for (size_t i = 0; i < n; i++) {
        if (vr[i] >= N_VARIABLES) return 0;
        const VariableInfo *v = &VARIABLES[vr[i]];
        if (v->type != type || v->position < 0 || (setting && v->causality != CAUSALITY_INPUT)) return 0;
        held += (size_t)v->size;
    }
    return held == n_values;
}

/* The kept list for a get or set that block_ports admits (checked once, see PortList), or
 * NULL: not such a call (check_access then says why, or the call goes to Python), or no
 * memory to keep it (block_ports' answer stands: *served). */
static const PortList *port_list(Instance *inst, int type, int setting, const unsigned int vr[], size_t n,
                                 size_t n_values, const void *values, int *served) {
    *served = 0;
    if (!inst->attached || inst->mode != MODE_STEP || n == 0 || !vr || !values) return NULL;
    for (int i = 0; i < PORT_LISTS; i++) {
        const PortList *kept = &inst->ports[i];
        if (kept->vr == vr && kept->n == n && kept->n_values == n_values && kept->type == type &&
            kept->setting == setting && !memcmp(kept->copy, vr, n * sizeof *vr))
            return *served = 1, kept;
    }
    if (!(*served = block_ports(type, setting, vr, n, n_values))) return NULL;
    PortList *entry = &inst->ports[inst->next_port_list];
    unsigned int *copy = realloc(entry->copy, n * sizeof *vr);
    if (!copy) return NULL;
    memcpy(copy, vr, n * sizeof *vr);
    int first = VARIABLES[vr[0]].position, next = first;
    for (size_t i = 0; i < n && first >= 0; next += VARIABLES[vr[i]].size, i++)
        if (VARIABLES[vr[i]].position != next) first = -1;
    *entry = (PortList){vr, n, n_values, type, setting, copy, first};
    inst->next_port_list = (inst->next_port_list + 1) % PORT_LISTS;
    return entry;
}

Access access_values(Instance *inst, const char *call, int type, int setting, const unsigned int vr[], size_t n,
                     const void *values, size_t n_values, int *first) {
    int served;
    const PortList *kept = port_list(inst, type, setting, vr, n, n_values, values, &served);
    if (kept && kept->first >= 0) return *first = kept->first, ACCESS_RUN;
    if (!served && !check_access(inst, call, type, setting, vr, n, values, n_values)) return ACCESS_REFUSED;
    /* only inputs have positions among settable variables */
    return served || from_block(inst, vr, n, setting) ? ACCESS_BLOCK : ACCESS_LIBRARY;
}

void set_into_block(Instance *inst, Access how, int first, const unsigned int vr[], size_t n, const double value[],
                    size_t n_values) {
    if (how == ACCESS_RUN) {
        memcpy(inst->block + first, value, n_values * sizeof *value);
        return;
    }
    size_t k = 0;
    for (size_t i = 0; i < n; i++)
        for (int j = 0; j < VARIABLES[vr[i]].size; j++) inst->block[VARIABLES[vr[i]].position + j] = value[k++];
}

/* ---- FMU states -------------------------------------------------------------------------- */

typedef struct {
    uint32_t magic;
    char token[64];
    Mode mode;
    double time;
    void *inner; /* the library's state (a Python object) */
} State;

static State *own_state(const Instance *inst, const char *call, void *state) {
    State *s = state;
    if (!s || s->magic != STATE_MAGIC) {
        refuse(inst, call, "%s is not an FMU state made by " STATE_CALLS, s ? "the state" : "a NULL state");
        return NULL;
    }
    if (strcmp(s->token, MODEL_GUID)) {
        refuse(inst, call, "the state belongs to another FMU (" TOKEN_NAME " %.40s), not to this one (%s)", s->token,
               MODEL_GUID);
        return NULL;
    }
    return s;
}

/* A new state wrapper, or the caller's to overwrite, filled with the library's state. */
static Status wrap_state(Instance *inst, const char *call, void **state, void *inner, Mode mode, double time) {
    State *s = *state ? own_state(inst, call, *state) : calloc(1, sizeof(State));
    if (!s) {
        library_free_state(inst, &inner);
        return *state ? STATUS_ERROR : refuse(inst, call, "out of memory");
    }
    if (s->inner) library_free_state(inst, &s->inner);
    s->magic = STATE_MAGIC;
    snprintf(s->token, sizeof s->token, "%s", MODEL_GUID);
    s->mode = mode;
    s->time = time;
    s->inner = inner;
    *state = s;
    return STATUS_OK;
}

/* The worse of the library's status and the wrapping's; the library's state is freed if
 * the library failed. */
static Status wrapped(Instance *inst, const char *call, void **state, Status status, void *inner, Mode mode,
                      double time) {
    if (status > STATUS_WARNING) {
        if (inner) library_free_state(inst, &inner);
        return status;
    }
    Status wrapping = wrap_state(inst, call, state, inner, mode, time);
    return wrapping > status ? wrapping : status;
}

Status state_get(Instance *inst, const char *call, void **state) {
    if (!state) return refuse(inst, call, "NULL state pointer");
    if (*state && !own_state(inst, call, *state)) return STATUS_ERROR;
    void *inner = NULL;
    Status status = FORWARD(inst, library_get_state(inst, &inner));
    return wrapped(inst, call, state, status, inner, inst->mode, inst->time);
}

Status state_set(Instance *inst, const char *call, void *state) {
    State *s = own_state(inst, call, state);
    if (!s) return STATUS_ERROR;
    Status status = FORWARD(inst, library_set_state(inst, s->inner));
    if (status <= STATUS_WARNING) inst->mode = s->mode, inst->time = s->time;
    return status;
}

Status state_free(Instance *inst, const char *call, void **state) {
    if (!state || !*state) return STATUS_OK;
    State *s = own_state(inst, call, *state);
    if (!s) return STATUS_ERROR;
    Status status = library_free_state(inst, &s->inner);
    s->magic = 0;
    free(s);
    *state = NULL;
    return status;
}

/* Serialised: the header of fmu_runtime.h (magic, token, mode, time, size, CRC-32), then
 * the library's payload. */

Status state_size(Instance *inst, const char *call, void *state, size_t *size) {
    State *s = own_state(inst, call, state);
    if (!s) return STATUS_ERROR;
    if (!size) return refuse(inst, call, "NULL size pointer");
    size_t payload = 0;
    Status status = FORWARD(inst, library_state_size(inst, s->inner, &payload));
    if (status > STATUS_WARNING) return status;
    if (payload == 0) return refuse(inst, call, "the slave could not serialise its state");
    *size = STATE_HEADER_SIZE + payload;
    return status;
}

Status state_serialize(Instance *inst, const char *call, void *state, unsigned char *bytes, size_t size) {
    State *s = own_state(inst, call, state);
    if (!s) return STATUS_ERROR;
    if (!bytes || size <= STATE_HEADER_SIZE) return refuse(inst, call, "buffer of %zu bytes too small", size);
    uint64_t payload = size - STATE_HEADER_SIZE;
    Status status = FORWARD(inst, library_serialize_state(inst, s->inner, bytes + STATE_HEADER_SIZE, payload));
    if (status > STATUS_WARNING) return status;
    state_header_write(bytes, STATE_MAGIC, s->token, (uint32_t)s->mode, s->time, payload);
    return status;
}

Status state_deserialize(Instance *inst, const char *call, const unsigned char *bytes, size_t size, void **state) {
    uint32_t mode = 0;
    uint64_t payload = 0;
    double time = 0.0;
    char found[65];
    if (!state) return refuse(inst, call, "NULL state pointer");
    switch (state_header_read(bytes, size, STATE_MAGIC, MODEL_GUID, MODE_TERMINATED, &mode, &time, &payload, found)) {
    case STATE_TOO_SHORT: return refuse(inst, call, "%zu bytes are no serialised state of this FMU", size);
    case STATE_NOT_OURS: return refuse(inst, call, "the bytes are no serialised state of this FMU");
    case STATE_OTHER_FMU:
        return refuse(inst, call, "the state belongs to another FMU (" TOKEN_NAME " %.40s), not %s", found, MODEL_GUID);
    case STATE_DAMAGED: return refuse(inst, call, "the serialised state is damaged (size or checksum do not match)");
    case STATE_FITS: break;
    }
    if (*state && !own_state(inst, call, *state)) return STATUS_ERROR;
    void *inner = NULL;
    Status status = FORWARD(inst, library_deserialize_state(inst, bytes + STATE_HEADER_SIZE, payload, &inner));
    return wrapped(inst, call, state, status, inner, (Mode)mode, time);
}
