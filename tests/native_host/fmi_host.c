/*
 * A minimal FMI 2.0 co-simulation host in C: no Python in the process until the FMU
 * brings its own interpreter (pythonfmu FMUs need LD_PRELOAD=libpythonX.Y.so).
 *
 *   fmi_host UNZIP_DIR MODEL_IDENTIFIER GUID STEPS STEP_SIZE [r:VR=VALUE] [s:VR=TEXT] [o:VR] ...
 *
 * r: and s: set a Real / String before initialisation; o: prints a Real output.
 * Prints "time,out1,out2,..." after initialisation and after every step; the FMU's log
 * messages go to stderr. Exit code 1 on any failed call.
 */
#include <dlfcn.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"

static void logger(fmi2ComponentEnvironment env, fmi2String name, fmi2Status status, fmi2String category,
                   fmi2String message, ...) {
    (void)env; (void)category;
    fprintf(stderr, "[%s] status %d: %s\n", name, (int)status, message);
}

#define LOAD(name) name##TYPE *name = (name##TYPE *)dlsym(lib, #name); \
    if (!name) { fprintf(stderr, "missing %s\n", #name); return 1; }
#define CHECK(call) do { fmi2Status s_ = (call); if (s_ > fmi2Warning) { \
    fprintf(stderr, "%s failed with status %d\n", #call, (int)s_); return 1; } } while (0)

int main(int argc, char **argv) {
    if (argc < 6) { fprintf(stderr, "usage: %s UNZIP_DIR MODEL_ID GUID STEPS STEP [r:VR=V] [s:VR=T] [o:VR]\n", argv[0]); return 2; }
    const char *dir = argv[1], *model = argv[2], *guid = argv[3];
    int steps = atoi(argv[4]);
    double h = atof(argv[5]);
    char path[4096], resources[4096];
    snprintf(path, sizeof path, "%s/binaries/linux64/%s.so", dir, model);
    snprintf(resources, sizeof resources, "file://%s/resources", dir);
    void *lib = dlopen(path, RTLD_NOW | RTLD_LOCAL);
    if (!lib) { fprintf(stderr, "dlopen %s: %s\n", path, dlerror()); return 1; }
    LOAD(fmi2Instantiate) LOAD(fmi2SetupExperiment) LOAD(fmi2EnterInitializationMode)
    LOAD(fmi2ExitInitializationMode) LOAD(fmi2SetReal) LOAD(fmi2SetString) LOAD(fmi2GetReal)
    LOAD(fmi2DoStep) LOAD(fmi2Terminate) LOAD(fmi2FreeInstance)

    fmi2CallbackFunctions callbacks = {logger, calloc, free, NULL, NULL};
    fmi2Component c = fmi2Instantiate("native", fmi2CoSimulation, guid, resources, &callbacks, fmi2False, fmi2True);
    if (!c) { fprintf(stderr, "fmi2Instantiate failed\n"); return 1; }
    CHECK(fmi2SetupExperiment(c, fmi2False, 0.0, 0.0, fmi2False, 0.0));
    CHECK(fmi2EnterInitializationMode(c));
    fmi2ValueReference outputs[256];
    size_t n_out = 0;
    for (int i = 6; i < argc; i++) {
        char kind = argv[i][0];
        fmi2ValueReference vr = (fmi2ValueReference)strtoul(argv[i] + 2, NULL, 10);
        const char *eq = strchr(argv[i], '=');
        if (kind == 'r' && eq) { fmi2Real v = atof(eq + 1); CHECK(fmi2SetReal(c, &vr, 1, &v)); }
        else if (kind == 's' && eq) { fmi2String v = eq + 1; CHECK(fmi2SetString(c, &vr, 1, &v)); }
        else if (kind == 'o' && n_out < 256) outputs[n_out++] = vr;
        else { fprintf(stderr, "bad argument %s\n", argv[i]); return 2; }
    }
    CHECK(fmi2ExitInitializationMode(c));
    fmi2Real values[256];
    for (int n = 0; n <= steps; n++) {
        if (n > 0) CHECK(fmi2DoStep(c, (n - 1) * h, h, fmi2True));
        CHECK(fmi2GetReal(c, outputs, n_out, values));
        printf("%.17g", n * h);
        for (size_t k = 0; k < n_out; k++) printf(",%.17g", values[k]);
        printf("\n");
    }
    CHECK(fmi2Terminate(c));
    fmi2FreeInstance(c);
    return 0;
}
