/*
 * The version-neutral core of the project's FMU binaries: one instance, one status, the
 * modes and the calling sequence, the block shared with the Python slave, direct
 * stepping, FMU states with their header, refusals and logging. fmi2_entry.c and
 * fmi3_entry.c map the standard's signatures onto it; each binary is one entry file,
 * this core and fmu_runtime.c, compiled with FMI_VERSION 2 or 3.
 *
 * What the binaries add to the libraries' own (pythonfmu 0.7, pythonfmu3 0.3), and why:
 *  1. Python for hosts that run none (C/C++ tools): the libraries' binaries do not link
 *     libpython; fmu_runtime.c starts it.
 *  2. No abort at exit: the libraries release their interpreter state twice at exit (a
 *     C++ static destructor, then a library destructor on the freed block). Releasing it
 *     once, from an atexit handler that runs before both, leaves them an empty pointer.
 *  3. The calling sequence: every call is checked against the instance's mode and the
 *     variable table (value reference, type, causality, variability and, in FMI 3.0, the
 *     number of values an array holds) and refused with an error status and a logged
 *     message before Python sees it. The libraries answer some such calls with garbage
 *     and abort the host on others.
 *  4. The error status: the libraries can only say Discard or Fatal. The slave writes its
 *     status into the shared block; the binary reads it after every call it forwards.
 *  5. Port values from memory: after initialisation the Real inputs and outputs and the
 *     Integer/Boolean outputs live in a block shared with the Python slave, so their
 *     get/set calls never enter Python; doStep, parameters, states and strings do. The
 *     value-reference lists a host gets or sets every step are kept, so that the next
 *     call from the same array is one comparison and, for consecutive positions, one copy.
 *  6. FMU states wrapped with this model's token, mode and time; serialised with a header
 *     (magic, token, size, CRC-32), so a foreign or damaged state is refused as a whole.
 *  7. A short way into doStep: the slave hands the binary its step function, which is
 *     called directly (one Python call, no per-call name look-ups or log polling); the
 *     binary checks that the Real inputs and outputs are finite and has the slave undo a
 *     step whose outputs are not.
 * What only one version needs (FMI 2.0's printf-format log messages, FMI 3.0's start time
 * passed on, its time variable and its doStep outputs) is in its entry file.
 */
#ifndef FMU_CORE_H
#define FMU_CORE_H

#include <dlfcn.h>
#include <stddef.h>
#include <stdint.h>

#include "fmu_runtime.h" /* Python for hosts without one, VariableInfo, the state header */

#include "model_table.h" /* MODEL_GUID (FMI 3.0: the token), N_VARIABLES, VARIABLES[], BLOCK_* */

#if FMI_VERSION != 2 && FMI_VERSION != 3
#error "compile with -DFMI_VERSION=2 or -DFMI_VERSION=3"
#endif

/* The status of both versions: fmi2Status and fmi3Status have these values (the entry
 * files assert it). */
typedef enum { STATUS_OK, STATUS_WARNING, STATUS_DISCARD, STATUS_ERROR, STATUS_FATAL } Status;

typedef enum { MODE_INSTANTIATED, MODE_INITIALIZATION, MODE_STEP, MODE_TERMINATED } Mode;
#define IN(mode) (1 << (mode))
#define ANY_MODE (IN(MODE_INSTANTIATED) | IN(MODE_INITIALIZATION) | IN(MODE_STEP) | IN(MODE_TERMINATED))

/* A list of value references that a get or set served from the block: hosts name the
 * same references from the same array every step (fmpy's, libcosim's and this project's
 * masters do), so the next call with that array compares its contents with the copy
 * instead of checking every reference again, and copies the values of consecutive
 * positions at once. */
#define PORT_LISTS 16
typedef struct {
    const unsigned int *vr; /* the host's array, NULL for an unused entry */
    size_t n, n_values;
    int type, setting;
    unsigned int *copy; /* its contents when checked */
    int first;          /* >= 0: the values lie at first, first + 1, ...; else -1 */
} PortList;

typedef struct Instance {
    void *inner; /* the library's instance */
    void *host;  /* the entry's: the host's callbacks and what to pass them */
    char *name;
    Mode mode;
    double time;   /* where the last step ended (the start time before the first) */
    double *block; /* [BLOCK_STATUS]: the slave's status of the last call; then the ports */
    int attached;  /* the Python slave uses the block (else every call goes to Python) */
    PyObject *step, *refuse_step, *setup; /* the slave's functions (borrowed), or NULL */
    PortList ports[PORT_LISTS];           /* the lists last served from the block */
    int next_port_list;
} Instance;

/* ---- what each entry file implements for the core ------------------------------------ */

/* The library's functions that an entry forwards to, from an X macro of their names (each
 * name##TYPE is the standard's type of the function): the struct ``real`` that holds
 * them, and library_resolve, which finds them in the library's binary. */
#define LIBRARY_FUNCTIONS(FUNCTIONS)                                                                                   \
    static struct {                                                                                                    \
        FUNCTIONS(LIBRARY_DECLARE)                                                                                     \
    } real;                                                                                                            \
    int library_resolve(void *library, char *error, size_t size) {                                                     \
        FUNCTIONS(LIBRARY_RESOLVE)                                                                                     \
        return 1;                                                                                                      \
    }
#define LIBRARY_DECLARE(name) name##TYPE *name;
#define LIBRARY_RESOLVE(name)                                                                                          \
    if (!(real.name = (name##TYPE *)dlsym(library, #name)))                                                            \
        return snprintf(error, size, "pythonfmu-export.so lacks %s", #name), 0;

/* Send text to the host's logger as the version wants it. */
void host_log(const Instance *inst, Status status, const char *category, const char *text);
/* Resolve the library's functions in its loaded binary; 0 with a message if one lacks. */
int library_resolve(void *library, char *error, size_t size);
void library_free_instance(Instance *inst);
Status library_exit_initialization(Instance *inst);
Status library_do_step(Instance *inst, double t, double h); /* a slave that did not attach */
Status library_terminate(Instance *inst);
Status library_reset(Instance *inst);
Status library_flush_log(Instance *inst); /* any forwarded call: the library sends the queued messages */
Status library_get_state(Instance *inst, void **state);
Status library_set_state(Instance *inst, void *state);
Status library_free_state(Instance *inst, void **state);
Status library_state_size(Instance *inst, void *state, size_t *size);
Status library_serialize_state(Instance *inst, void *state, unsigned char *bytes, size_t size);
Status library_deserialize_state(Instance *inst, const unsigned char *bytes, size_t size, void **state);

/* ---- instances ------------------------------------------------------------------------ */

/* A new instance with its block; NULL if out of memory. ``host`` is the entry's (freed
 * with the instance). */
Instance *instance_new(const char *name, void *host);
void instance_free(Instance *inst); /* the library's instance too, if there is one */

/* What instantiation checks in both versions: the token (the GUID), then, once the
 * entry has found the resource folder, Python running and the library's binary loaded
 * (start_runtime). 0 with a message in ``error``. */
int token_matches(const char *token, char *error, size_t size);
int start_runtime(const char *resources, char *error, size_t size);

/* Around the library's creation of a Python slave (instantiate, reset): one at a time,
 * and the slave attaches to the instance being created (fmi_adapter_block). */
void creation_begin(Instance *inst);
void creation_end(void);

/* ---- refusals and the library's status ------------------------------------------------ */

Status refuse(const Instance *inst, const char *call, const char *format, ...) __attribute__((format(printf, 3, 4)));
/* The worse of a forwarded call's status and the one the slave wrote into the block. */
Status with_slave_status(const Instance *inst, Status status);
#define FORWARD(inst, call) ((inst)->block[BLOCK_STATUS] = 0, with_slave_status((inst), (Status)(call)))
/* Every call on an instance starts here: a NULL instance is refused, not dereferenced;
 * the calling thread readied for a runtime in its own namespace (fmu_runtime.h). */
#define INSTANCE(c, error)                                                                                             \
    Instance *inst = (Instance *)(c);                                                                                  \
    enter_runtime_thread();                                                                                            \
    if (!inst) return error

int allowed(const Instance *inst, const char *call, int modes);
Status then_mode(Instance *inst, Status status, Mode next); /* the mode a call leads to if it succeeded */
Status unsupported(const Instance *inst, const char *call, const char *why);

/* ---- the calling sequence -------------------------------------------------------------- */

/* The start and stop time of an experiment (FMI 2.0 setupExperiment, FMI 3.0 enter
 * initialisation mode); STATUS_OK or the refusal. */
Status check_experiment(const Instance *inst, const char *call, double start, int stop_defined, double stop);
/* The slave's setup(start_time), called directly; 0 if it refused. */
int pass_start_time(Instance *inst, double start);
/* doStep: checked, then stepped through the slave's step function. */
Status exit_initialization(Instance *inst, const char *call);
Status do_step(Instance *inst, const char *call, double t, double h);
Status terminate(Instance *inst, const char *call);
/* The library creates the Python slave anew; ``need_attached``: a slave that does not
 * attach to this binary is refused. */
Status reset(Instance *inst, const char *call, int need_attached);

/* ---- get and set ---------------------------------------------------------------------- */

/* How a get or set is served. */
typedef enum {
    ACCESS_REFUSED, /* said why (logged) */
    ACCESS_RUN,     /* from the block: the values lie at block[first], block[first + 1], ... */
    ACCESS_BLOCK,   /* from the block: each variable's values at its position */
    ACCESS_LIBRARY  /* forwarded to the library */
} Access;

/* The modes in which each version allows gets and sets (its entry says). */
extern const int GET_MODES, SET_MODES;

/* ``n_values``: the number of values the references hold (FMI 2.0: n). ``type`` -1 for
 * a type that the FMU has no variable of. */
Access access_values(Instance *inst, const char *call, int type, int setting, const unsigned int vr[], size_t n,
                     const void *values, size_t n_values, int *first);
int check_access(const Instance *inst, const char *call, int type, int setting, const unsigned int vr[], size_t n,
                 const void *values, size_t n_values);

/* The values of a get (``value``, its C type) from the block, converted by CONVERT. */
#define GET_FROM_BLOCK(inst, how, first, vr, n, n_values, value, CONVERT)                                               \
    do {                                                                                                               \
        if ((how) == ACCESS_RUN) {                                                                                     \
            const double *from_ = (inst)->block + (first);                                                             \
            for (size_t k_ = 0; k_ < (n_values); k_++) (value)[k_] = CONVERT(from_[k_]);                               \
        } else {                                                                                                       \
            size_t k_ = 0;                                                                                             \
            for (size_t i_ = 0; i_ < (n); i_++)                                                                        \
                for (int j_ = 0; j_ < VARIABLES[(vr)[i_]].size; j_++)                                                  \
                    (value)[k_++] = CONVERT((inst)->block[VARIABLES[(vr)[i_]].position + j_]);                         \
        }                                                                                                              \
    } while (0)

/* The Real values of a set into the block. */
void set_into_block(Instance *inst, Access how, int first, const unsigned int vr[], size_t n, const double value[],
                    size_t n_values);

/* ---- FMU states -------------------------------------------------------------------------- */

Status state_get(Instance *inst, const char *call, void **state);
Status state_set(Instance *inst, const char *call, void *state);
Status state_free(Instance *inst, const char *call, void **state);
Status state_size(Instance *inst, const char *call, void *state, size_t *size);
Status state_serialize(Instance *inst, const char *call, void *state, unsigned char *bytes, size_t size);
Status state_deserialize(Instance *inst, const char *call, const unsigned char *bytes, size_t size, void **state);

#endif
