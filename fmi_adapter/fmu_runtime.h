/*
 * What the FMU binaries need that is not FMI (fmu_core.c builds on it): Python for hosts
 * that run none, the FMU's resource path, the files beside the binary, and the CRC-32 of
 * serialised states.
 *
 * Python: pythonfmu's and pythonfmu3's binaries do not link libpython. When no
 * interpreter runs in the process, ensure_python() loads the libpython recorded in
 * resources/python_environment.txt globally and starts it for the recorded environment,
 * without signal handlers (the host owns them); if that environment is gone it looks
 * for another of the same version that imports numpy and scipy ($RIJKE_COSIM_PYTHON,
 * then pythonX.Y on PATH). A running interpreter (fmpy, libcosimpy) is used as it is.
 * A standalone FMU's record names the runtime it carries instead (resources/runtime,
 * orchestration/standalone.py): the binary checks the host's glibc and system libraries
 * and the runtime's files, and starts that runtime isolated from the host's environment:
 * loaded globally where no interpreter runs, else (a Python host) in a link-map namespace
 * of its own, beside the host's. The first standalone FMU in a process starts its
 * runtime; the later ones use it (two libpython copies loaded globally would clash, and
 * two namespaces' thread keys would).
 */
#ifndef FMU_RUNTIME_H
#define FMU_RUNTIME_H

#include <Python.h> /* types and layouts only: every function is looked up with dlsym */

#include <stddef.h>
#include <stdint.h>

#define ENVIRONMENT_RECORD "python_environment.txt"

/* The variable table both binaries index by value reference (model_table.h, written by
 * fmi_adapter/binary.py from the model description). */
enum { TYPE_REAL, TYPE_INTEGER, TYPE_BOOLEAN, TYPE_STRING };
enum { CAUSALITY_PARAMETER, CAUSALITY_CALCULATED_PARAMETER, CAUSALITY_INPUT, CAUSALITY_OUTPUT, CAUSALITY_LOCAL,
       CAUSALITY_INDEPENDENT /* FMI 3.0's time: the binary answers it */ };
enum { VARIABILITY_CONSTANT, VARIABILITY_FIXED, VARIABILITY_TUNABLE, VARIABILITY_DISCRETE, VARIABILITY_CONTINUOUS };

typedef struct {
    const char *name;
    int type, causality, variability;
    int position; /* index of its first value in the shared block (port_block.py), or -1: served by Python */
    int size;     /* number of values: 1, or an FMI 3.0 array's length */
} VariableInfo;
#define CAUSALITY_NAME_LIST {"parameter", "calculatedParameter", "input", "output", "local", "independent"}

#define PYTHON_FUNCTIONS(X) \
    X(Py_IsInitialized) X(Py_GetVersion) X(PyConfig_InitPythonConfig) X(PyConfig_SetBytesString) \
    X(Py_InitializeFromConfig) X(PyConfig_Clear) X(PyStatus_Exception) X(PyEval_SaveThread) \
    X(PyGILState_Ensure) X(PyGILState_Release) X(PyFloat_FromDouble) X(PyObject_CallFunctionObjArgs) \
    X(PyLong_AsLong) X(PyLong_FromLong) X(Py_DecRef) X(PyErr_Clear) \
    X(PyPreConfig_InitIsolatedConfig) X(Py_PreInitialize) X(PyConfig_InitIsolatedConfig) \
    X(Py_DecodeLocale) X(PyWideStringList_Append) X(PyMem_RawFree) X(PyStatus_NoMemory) X(PyRun_SimpleStringFlags)

typedef struct {
#define DECLARE_PY(name) __typeof__(name) *name;
    PYTHON_FUNCTIONS(DECLARE_PY)
#undef DECLARE_PY
} PythonApi;

extern PythonApi python; /* the running interpreter's C API, once ensure_python succeeded */

/* Make sure an interpreter runs in this process (once; callers hold one lock around it).
 * 0 with a message in ``error`` if none can. */
int ensure_python(const char *resources, char *error, size_t size);

/* A standalone FMU in a host with a Python of its own runs its runtime in a link-map
 * namespace of its own (fmu_runtime.c). Every call from the host that may enter Python
 * first calls enter_runtime_thread() (it readies the namespace's libc for the calling
 * thread, once per thread; nothing without a namespace). */
void enter_runtime_thread(void);
int in_runtime_namespace(void);
/* There, the slave cannot load this binary by its path (it would get a copy of its own in
 * the namespace): the binary registers its functions for the slave in its runtime's sys
 * (sys._rijke_cosim_binaries[real path] = (block, step, setup) addresses). */
int publish_binary_functions(void *block, void *step, void *setup, char *error, size_t size);

/* "file:///a%20b/resources" -> "/a b/resources"; 0 if it is no file URI. A plain
 * absolute path is taken as it is if ``plain_paths`` (FMI 3.0 passes paths). */
int resource_path(const char *uri, char *path, size_t size, int plain_paths);

int is_folder(const char *path);

/* The path of the file ``name`` in this binary's own folder; 0 if it cannot be found. */
int file_beside_binary(const char *name, char *path, size_t size);

uint32_t crc32_update(uint32_t crc, const unsigned char *data, size_t n);

/* ---- the library's binary, beside this one ------------------------------------------- */

/* dlopen the library's own binary ``name`` from this binary's folder (RTLD_LOCAL), and
 * have its interpreter state released once, early at exit (before the library's own two
 * releases: see fmu_core.h, 2.). NULL with a message in ``error`` if it cannot be. */
void *open_library_beside(const char *name, char *error, size_t size);

/* ---- the block shared with the Python slave (port_block.py) ------------------------- */

/* The block slots of every value of the Real variables of ``causality`` that live in the
 * block, into ``slots`` (room for all of them); returns how many. */
int real_port_slots(const VariableInfo *variables, int n_variables, int causality, int *slots);

int slots_finite(const double *block, const int *slots, int n);

#define STEP_REFUSED 1 /* the outcome of call_step: bit 0, the step was refused */
#define STEP_LOGGED 2  /* bit 1: log messages wait in the slave's queue */

/* doStep through the slave's step function: step(t, h, inputs_finite) -> outcome bits;
 * if the Real outputs at ``output_slots`` are then not finite, refuse_step() undoes the
 * step (and says which) and the block's status becomes at least ``error_status``.
 * Returns the outcome, or -1 if the step function failed (a Python exception cannot
 * escape the slave's guard; were one to, it is cleared here). Takes the GIL. */
long call_step(PyObject *step, PyObject *refuse_step, double t, double h, int inputs_finite, double *block,
               int status_slot, const int *output_slots, int n_outputs, int error_status);

/* ---- serialised FMU states --------------------------------------------------------- */

/* The header before a state's payload: magic, the FMU's token (zero-padded), mode, time,
 * payload size, CRC-32 of all but itself (header fields and payload alike). */
#define STATE_HEADER_SIZE (4 + 64 + 4 + 8 + 8 + 4)

void state_header_write(unsigned char *out, uint32_t magic, const char *token, uint32_t mode, double time,
                        uint64_t payload);

typedef enum { STATE_FITS, STATE_TOO_SHORT, STATE_NOT_OURS, STATE_OTHER_FMU, STATE_DAMAGED } StateCheck;

/* Check serialised bytes against this FMU (``magic``, ``token``, modes 0..max_mode): the
 * mode, time and payload size on success, and the token found (for a message). */
StateCheck state_header_read(const unsigned char *in, size_t size, uint32_t magic, const char *token,
                             uint32_t max_mode, uint32_t *mode, double *time, uint64_t *payload, char found[65]);

#endif
