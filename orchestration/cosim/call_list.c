/* A communication step's FMI calls as one list, run in C: the master's hot loop.

   Python builds a CallList once per run from the algorithm's plan (algorithms.py): the
   sets of connected inputs, the doSteps and the gets of the outputs, in order, each with
   its FMI function's address, its instance and its buffers. run(t, h) makes the calls one
   after another and stops at the first whose status is worse than a warning, returning
   (its index, its status); None when all succeeded. Through ctypes each call had its
   arguments converted and the GIL handed over, with Python around it; here the list costs
   one call from Python and one release of the GIL (an FMU may take it again, as a Python
   FMU does to run its slave).

   An entry: (DO_STEP2, doStep, instance); (VALUES2, get or set, instance, references,
   count, values); (DO_STEP3, doStep, instance, its four output flags); (VALUES3, get or
   set, instance, references, count, values, number of values); (GATHER, 0, indices,
   source, count, destination): destination[j] = source[indices[j]], doubles. Addresses
   are integers; the Python objects that own the buffers are kept alive by the list
   ("owners"). */
#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>

enum kind { DO_STEP2 = 1, VALUES2 = 2, DO_STEP3 = 3, VALUES3 = 4, GATHER = 5 };

typedef int (*do_step2_f)(void *, double, double, int);
typedef int (*values2_f)(void *, const unsigned int *, size_t, void *);
typedef int (*do_step3_f)(void *, double, double, bool, bool *, bool *, bool *, double *);
typedef int (*values3_f)(void *, const unsigned int *, size_t, void *, size_t);

typedef struct {
    int kind;
    void *function;
    void *instance;
    const unsigned int *references; /* GATHER: the source's values (double) */
    size_t count;                   /* value references; GATHER: values copied */
    void *values;                   /* GATHER: the destination (double) */
    size_t n_values;                /* FMI 3.0: values of the references */
    const Py_ssize_t *indices;      /* GATHER: positions in the source */
    void *flags[4];                 /* FMI 3.0 doStep: its four outputs */
} fmi_call;

typedef struct {
    PyObject_HEAD
    fmi_call *calls;
    Py_ssize_t n_calls;
    PyObject *owners;
} CallList;

/* Item i of an entry: an address (0 -> NULL) or a count; -1 with the error set, so that
 * parsing stops at the first bad item. */
static int address_at(PyObject *item, Py_ssize_t i, void **out) {
    unsigned long long value = PyLong_AsUnsignedLongLong(PyTuple_GET_ITEM(item, i)); /* OverflowError if negative */
    if (value == (unsigned long long)-1 && PyErr_Occurred()) return -1;
    *out = (void *)(uintptr_t)value;
    return 0;
}

static int count_at(PyObject *item, Py_ssize_t i, size_t *out) {
    *out = PyLong_AsSize_t(PyTuple_GET_ITEM(item, i)); /* OverflowError if negative */
    return *out == (size_t)-1 && PyErr_Occurred() ? -1 : 0;
}

static int parse_call(PyObject *item, fmi_call *call) {
    if (!PyTuple_Check(item) || PyTuple_GET_SIZE(item) < 3) {
        PyErr_SetString(PyExc_TypeError, "a call is a tuple (kind, function, instance, ...)");
        return -1;
    }
    Py_ssize_t size = PyTuple_GET_SIZE(item);
    static const Py_ssize_t sizes[] = {0, 3, 6, 7, 7, 6};
    long kind = PyLong_AsLong(PyTuple_GET_ITEM(item, 0));
    if (kind == -1 && PyErr_Occurred()) return -1;
    if (kind < DO_STEP2 || kind > GATHER || size != sizes[kind]) {
        PyErr_Format(PyExc_ValueError, "call of kind %ld with %zd items", kind, size);
        return -1;
    }
    call->kind = (int)kind;
    if (address_at(item, 1, &call->function) < 0 || address_at(item, 2, &call->instance) < 0) return -1;
    if (kind == DO_STEP3)
        for (int j = 0; j < 4; j++)
            if (address_at(item, 3 + j, &call->flags[j]) < 0) return -1;
    if (kind == VALUES2 || kind == VALUES3 || kind == GATHER) {
        void *references;
        if (address_at(item, 3, &references) < 0 || count_at(item, 4, &call->count) < 0 ||
            address_at(item, 5, &call->values) < 0)
            return -1;
        call->references = references;
    }
    if (kind == VALUES3 && count_at(item, 6, &call->n_values) < 0) return -1;
    if (kind == GATHER) call->indices = (const Py_ssize_t *)call->instance;
    return 0;
}

static PyObject *CallList_new(PyTypeObject *type, PyObject *args, PyObject *kwds) {
    PyObject *items, *owners;
    static char *keywords[] = {"calls", "owners", NULL};
    if (!PyArg_ParseTupleAndKeywords(args, kwds, "OO", keywords, &items, &owners)) return NULL;
    PyObject *sequence = PySequence_Fast(items, "calls must be a sequence");
    if (sequence == NULL) return NULL;
    CallList *self = (CallList *)type->tp_alloc(type, 0);
    if (self == NULL) goto fail;
    self->n_calls = PySequence_Fast_GET_SIZE(sequence);
    self->calls = PyMem_Calloc(self->n_calls ? self->n_calls : 1, sizeof(fmi_call));
    if (self->calls == NULL) { PyErr_NoMemory(); goto fail; }
    for (Py_ssize_t i = 0; i < self->n_calls; i++)
        if (parse_call(PySequence_Fast_GET_ITEM(sequence, i), &self->calls[i]) < 0) goto fail;
    Py_INCREF(owners);
    self->owners = owners;
    Py_DECREF(sequence);
    return (PyObject *)self;
fail:
    Py_DECREF(sequence);
    Py_XDECREF(self);
    return NULL;
}

static void CallList_dealloc(CallList *self) {
    PyMem_Free(self->calls);
    Py_XDECREF(self->owners);
    Py_TYPE(self)->tp_free((PyObject *)self);
}

static int make_call(const fmi_call *c, double t, double h) {
    switch (c->kind) {
    case DO_STEP2:
        return ((do_step2_f)c->function)(c->instance, t, h, 1);
    case VALUES2:
        return ((values2_f)c->function)(c->instance, c->references, c->count, c->values);
    case DO_STEP3:
        return ((do_step3_f)c->function)(c->instance, t, h, true, c->flags[0], c->flags[1], c->flags[2], c->flags[3]);
    case VALUES3:
        return ((values3_f)c->function)(c->instance, c->references, c->count, c->values, c->n_values);
    default: { /* GATHER */
        const double *source = (const double *)c->references;
        double *destination = c->values;
        for (size_t j = 0; j < c->count; j++) destination[j] = source[c->indices[j]];
        return 0;
    }
    }
}

static PyObject *CallList_run(CallList *self, PyObject *const *args, Py_ssize_t nargs) {
    if (nargs != 2) {
        PyErr_SetString(PyExc_TypeError, "run(t, h) takes two numbers");
        return NULL;
    }
    double t = PyFloat_AsDouble(args[0]);
    if (t == -1.0 && PyErr_Occurred()) return NULL;
    double h = PyFloat_AsDouble(args[1]);
    if (h == -1.0 && PyErr_Occurred()) return NULL;
    Py_ssize_t failed = -1;
    int status = 0;
    Py_BEGIN_ALLOW_THREADS
    for (Py_ssize_t i = 0; i < self->n_calls; i++) {
        status = make_call(&self->calls[i], t, h);
        if (status > 1) { /* worse than a warning: fmi2Discard, Error, Fatal, Pending */
            failed = i;
            break;
        }
    }
    Py_END_ALLOW_THREADS
    if (failed < 0) Py_RETURN_NONE;
    return Py_BuildValue("(ni)", failed, status);
}

static PyMethodDef CallList_methods[] = {
    {"run", (PyCFunction)(void (*)(void))CallList_run, METH_FASTCALL,
     "run(t, h): make the calls in order; None, or (index, status) of the first that failed"},
    {NULL, NULL, 0, NULL},
};

static PyTypeObject CallListType = {
    PyVarObject_HEAD_INIT(NULL, 0)
    .tp_name = "rijke_cosim.orchestration.cosim.call_list.CallList",
    .tp_basicsize = sizeof(CallList),
    .tp_dealloc = (destructor)CallList_dealloc,
    .tp_flags = Py_TPFLAGS_DEFAULT,
    .tp_doc = "A communication step's FMI calls, made in C: CallList(calls, owners).",
    .tp_methods = CallList_methods,
    .tp_new = CallList_new,
};

static struct PyModuleDef module = {
    PyModuleDef_HEAD_INIT, .m_name = "call_list", .m_doc = "A communication step's FMI calls, made in C.", .m_size = -1,
};

PyMODINIT_FUNC PyInit_call_list(void) {
    if (PyType_Ready(&CallListType) < 0) return NULL;
    PyObject *m = PyModule_Create(&module);
    if (m == NULL) return NULL;
    Py_INCREF(&CallListType);
    if (PyModule_AddObject(m, "CallList", (PyObject *)&CallListType) < 0) {
        Py_DECREF(&CallListType);
        Py_DECREF(m);
        return NULL;
    }
    PyModule_AddIntConstant(m, "DO_STEP2", DO_STEP2);
    PyModule_AddIntConstant(m, "VALUES2", VALUES2);
    PyModule_AddIntConstant(m, "DO_STEP3", DO_STEP3);
    PyModule_AddIntConstant(m, "VALUES3", VALUES3);
    PyModule_AddIntConstant(m, "GATHER", GATHER);
    return m;
}
