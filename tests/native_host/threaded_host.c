/*
 * A threaded FMI 2.0 host in C, for the tests, as a parallel master uses an FMU: THREADS
 * threads each instantiate one instance of the same FMU at once (behind a barrier), set it
 * up, then all step it at once, STEPS steps of H, and print the listed Real outputs after
 * the last step, one line per instance. The resource location it passes is the folder's
 * file URI, percent-encoded as FMI 2.0 asks:
 *
 *   threaded_host UNZIP_DIR MODEL_IDENTIFIER GUID THREADS STEPS H VR [VR ...]
 *
 * Exit code 0 if every call of every thread succeeded, 1 otherwise (the failed calls and
 * the FMUs' messages go to stderr). No Python in the process until the FMU brings its own.
 */
#include <dlfcn.h>
#include <pthread.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"
#define HOST_LOG_LEVEL fmi2Warning
#include "host_logger.h"

#define MAX_THREADS 64
#define MAX_OUTPUTS 64

static struct {
    fmi2InstantiateTYPE *instantiate;
    fmi2SetupExperimentTYPE *setup;
    fmi2EnterInitializationModeTYPE *enter;
    fmi2ExitInitializationModeTYPE *exit_init;
    fmi2GetRealTYPE *get_real;
    fmi2DoStepTYPE *do_step;
    fmi2TerminateTYPE *terminate;
    fmi2FreeInstanceTYPE *free_instance;
} api;

static const char *guid;
static char location[4200];
static int steps, n_outputs;
static double h;
static fmi2ValueReference outputs[MAX_OUTPUTS];
static pthread_barrier_t created, stepping;

typedef struct {
    int index, failed;
    double values[MAX_OUTPUTS];
} Job;


static const fmi2CallbackFunctions callbacks = {logger, calloc, free, NULL, NULL};

static void *run(void *arg) {
    Job *job = arg;
    char name[32];
    snprintf(name, sizeof name, "instance%d", job->index);
    pthread_barrier_wait(&created); /* every thread instantiates at once */
    fmi2Component c = api.instantiate(name, fmi2CoSimulation, guid, location, &callbacks, fmi2False, fmi2True);
    int ok = c != NULL;
    if (!ok) fprintf(stderr, "%s: fmi2Instantiate returned NULL\n", name);
    ok = ok && api.setup(c, fmi2False, 0.0, 0.0, fmi2False, 0.0) <= fmi2Warning;
    ok = ok && api.enter(c) <= fmi2Warning && api.exit_init(c) <= fmi2Warning;
    pthread_barrier_wait(&stepping); /* and steps at once */
    for (int n = 0; ok && n < steps; n++) {
        if (api.do_step(c, n * h, h, fmi2True) > fmi2Warning) {
            fprintf(stderr, "%s: fmi2DoStep failed at step %d\n", name, n);
            ok = 0;
        }
    }
    ok = ok && api.get_real(c, outputs, n_outputs, job->values) <= fmi2Warning;
    if (c) {
        api.terminate(c);
        api.free_instance(c);
    }
    job->failed = !ok;
    return NULL;
}

/* "file://" + the folder's resources, percent-encoded as FMI asks (RFC 3986: every byte
 * but the unreserved ones and '/'), e.g. /tmp/a b/ü -> file:///tmp/a%20b/%C3%BC/resources */
static void file_uri(const char *folder, char *uri, size_t size) {
    size_t n = (size_t)snprintf(uri, size, "file://");
    for (const unsigned char *p = (const unsigned char *)folder; *p && n + 4 < size; p++) {
        if ((*p >= 'a' && *p <= 'z') || (*p >= 'A' && *p <= 'Z') || (*p >= '0' && *p <= '9') || strchr("-._~/", *p))
            uri[n++] = (char)*p;
        else
            n += (size_t)snprintf(uri + n, size - n, "%%%02X", *p);
    }
    snprintf(uri + n, size - n, "/resources");
}

static void *symbol(void *lib, const char *name) {
    void *f = dlsym(lib, name);
    if (!f) {
        fprintf(stderr, "the FMU's binary lacks %s\n", name);
        exit(1);
    }
    return f;
}

int main(int argc, char **argv) {
    if (argc < 8) {
        fprintf(stderr, "usage: %s UNZIP_DIR MODEL_IDENTIFIER GUID THREADS STEPS H VR [VR ...]\n", argv[0]);
        return 2;
    }
    char binary[4200];
    snprintf(binary, sizeof binary, "%s/binaries/linux64/%s.so", argv[1], argv[2]);
    file_uri(argv[1], location, sizeof location);
    guid = argv[3];
    int threads = atoi(argv[4]);
    steps = atoi(argv[5]);
    h = atof(argv[6]);
    n_outputs = argc - 7;
    if (threads < 1 || threads > MAX_THREADS || n_outputs > MAX_OUTPUTS) return 2;
    for (int i = 0; i < n_outputs; i++) outputs[i] = (fmi2ValueReference)strtoul(argv[7 + i], NULL, 10);
    void *lib = dlopen(binary, RTLD_NOW | RTLD_LOCAL);
    if (!lib) {
        fprintf(stderr, "cannot load %s: %s\n", binary, dlerror());
        return 1;
    }
    api.instantiate = symbol(lib, "fmi2Instantiate");
    api.setup = symbol(lib, "fmi2SetupExperiment");
    api.enter = symbol(lib, "fmi2EnterInitializationMode");
    api.exit_init = symbol(lib, "fmi2ExitInitializationMode");
    api.get_real = symbol(lib, "fmi2GetReal");
    api.do_step = symbol(lib, "fmi2DoStep");
    api.terminate = symbol(lib, "fmi2Terminate");
    api.free_instance = symbol(lib, "fmi2FreeInstance");
    pthread_barrier_init(&created, NULL, (unsigned)threads);
    pthread_barrier_init(&stepping, NULL, (unsigned)threads);
    pthread_t ids[MAX_THREADS];
    Job jobs[MAX_THREADS];
    for (int i = 0; i < threads; i++) {
        jobs[i] = (Job){.index = i};
        pthread_create(&ids[i], NULL, run, &jobs[i]);
    }
    int failed = 0;
    for (int i = 0; i < threads; i++) {
        pthread_join(ids[i], NULL);
        failed |= jobs[i].failed;
        for (int k = 0; k < n_outputs; k++) printf("%s%.17g", k ? "," : "", jobs[i].values[k]);
        printf("\n");
    }
    return failed;
}
