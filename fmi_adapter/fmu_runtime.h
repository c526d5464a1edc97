/*
 * What the FMI 2.0 and FMI 3.0 binaries of the project's FMUs share (fmu_binary.c,
 * fmu_binary3.c), none of it FMI: Python for hosts that run none, the FMU's resource
 * path, the files beside the binary, and the CRC-32 of serialised states.
 *
 * Python: pythonfmu's and pythonfmu3's binaries do not link libpython. When no
 * interpreter runs in the process, ensure_python() loads the libpython recorded in
 * resources/python_environment.txt globally and starts it for the recorded environment,
 * without signal handlers (the host owns them); if that environment is gone it looks
 * for another of the same version that imports numpy and scipy ($RIJKE_COSIM_PYTHON,
 * then pythonX.Y on PATH). A running interpreter (fmpy, libcosimpy) is used as it is.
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
    X(PyLong_AsLong) X(PyLong_FromLong) X(Py_DecRef) X(PyErr_Clear)

typedef struct {
#define DECLARE_PY(name) __typeof__(name) *name;
    PYTHON_FUNCTIONS(DECLARE_PY)
#undef DECLARE_PY
} PythonApi;

extern PythonApi python; /* the running interpreter's C API, once ensure_python succeeded */

/* Make sure an interpreter runs in this process (once; callers hold one lock around it).
 * 0 with a message in ``error`` if none can. */
int ensure_python(const char *resources, char *error, size_t size);

/* "file:///a%20b/resources" -> "/a b/resources"; 0 if it is no file URI. A plain
 * absolute path is taken as it is if ``plain_paths`` (FMI 3.0 passes paths). */
int resource_path(const char *uri, char *path, size_t size, int plain_paths);

int is_folder(const char *path);

/* The path of the file ``name`` in this binary's own folder; 0 if it cannot be found. */
int file_beside_binary(const char *name, char *path, size_t size);

uint32_t crc32_update(uint32_t crc, const unsigned char *data, size_t n);

#endif
