/*
 * A minimal FMI 2.0 co-simulation master in C, for the tests: no Python in the process
 * until an FMU brings its own. It reads a script from standard input, one command a line:
 *
 *   fmu NAME UNZIP_DIR MODEL_IDENTIFIER GUID   load and instantiate (initialisation order)
 *   real NAME VR VALUE | string NAME VR TEXT     set before initialisation
 *   connect SRC VR DST VR                        Real output -> Real input
 *   step NAME ...                                Gauss-Seidel stepping order
 *   output NAME VR                               a Real printed in every row
 *   run STEPS STEP_SIZE                          co-simulate and print the rows
 *
 * Initialisation: setupExperiment and enterInitializationMode for all; the values set;
 * then, in the order of the fmu lines, each FMU's connected inputs are set from its
 * sources and it leaves initialisation; finally every connection is exchanged. Each step:
 * in stepping order, an FMU takes its inputs from its sources, then steps. A row
 * "time,out1,out2,..." is printed after initialisation and after every step.
 * The FMUs' log messages go to stderr, and so do two timings, as lines starting with '#':
 * each fmi2Instantiate's, and the stepping loop's (for benchmarks/standalone_cost.py).
 * Exit code 1 on any failed call, 2 on a bad script.
 */
#include <dlfcn.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "fmi2Functions.h"
#include "host_logger.h"

#define MAX_FMUS 8
#define MAX_LINKS 256

typedef struct {
    char name[64];
    fmi2Component c;
    fmi2SetupExperimentTYPE *setup;
    fmi2EnterInitializationModeTYPE *enter;
    fmi2ExitInitializationModeTYPE *exit_init;
    fmi2SetRealTYPE *set_real;
    fmi2SetStringTYPE *set_string;
    fmi2GetRealTYPE *get_real;
    fmi2DoStepTYPE *do_step;
    fmi2TerminateTYPE *terminate;
    fmi2FreeInstanceTYPE *free_instance;
} Fmu;

typedef struct { int src, dst; fmi2ValueReference out, in; } Link;

static Fmu fmus[MAX_FMUS];
static int n_fmus = 0, order[MAX_FMUS], n_order = 0;
static Link links[MAX_LINKS];
static int n_links = 0, out_fmu[MAX_LINKS];
static fmi2ValueReference out_vr[MAX_LINKS];
static int n_out = 0;


static double seconds(void) {
    struct timespec now;
    clock_gettime(CLOCK_MONOTONIC, &now);
    return (double)now.tv_sec + 1e-9 * (double)now.tv_nsec;
}

static fmi2CallbackFunctions callbacks = {logger, calloc, free, NULL, NULL};

#define CHECK(call) do { fmi2Status s_ = (call); if (s_ > fmi2Warning) { \
    fprintf(stderr, "%s failed with status %d\n", #call, (int)s_); exit(1); } } while (0)

static int find(const char *name) {
    for (int i = 0; i < n_fmus; i++) if (!strcmp(fmus[i].name, name)) return i;
    fprintf(stderr, "unknown FMU %s\n", name);
    exit(2);
}

static void load(const char *name, const char *dir, const char *model, const char *guid) {
    char path[8192], resources[8192];
    Fmu *f = &fmus[n_fmus];
    snprintf(f->name, sizeof f->name, "%s", name);
    snprintf(path, sizeof path, "%s/binaries/linux64/%s.so", dir, model);
    snprintf(resources, sizeof resources, "file://%s/resources", dir);
    void *lib = dlopen(path, RTLD_NOW | RTLD_LOCAL);
    if (!lib) { fprintf(stderr, "dlopen %s: %s\n", path, dlerror()); exit(1); }
#define LOAD(field, fn) if (!(f->field = (fn##TYPE *)dlsym(lib, #fn))) { fprintf(stderr, "missing %s\n", #fn); exit(1); }
    LOAD(setup, fmi2SetupExperiment) LOAD(enter, fmi2EnterInitializationMode) LOAD(exit_init, fmi2ExitInitializationMode)
    LOAD(set_real, fmi2SetReal) LOAD(set_string, fmi2SetString) LOAD(get_real, fmi2GetReal) LOAD(do_step, fmi2DoStep)
    LOAD(terminate, fmi2Terminate) LOAD(free_instance, fmi2FreeInstance)
    fmi2InstantiateTYPE *instantiate = (fmi2InstantiateTYPE *)dlsym(lib, "fmi2Instantiate");
    if (!instantiate) { fprintf(stderr, "missing fmi2Instantiate\n"); exit(1); }
    double start = seconds();
    f->c = instantiate(name, fmi2CoSimulation, guid, resources, &callbacks, fmi2False, fmi2True);
    fprintf(stderr, "# fmi2Instantiate %s %.6f s\n", name, seconds() - start);
    if (!f->c) { fprintf(stderr, "fmi2Instantiate of %s failed\n", name); exit(1); }
    CHECK(f->setup(f->c, fmi2False, 0.0, 0.0, fmi2False, 0.0));
    CHECK(f->enter(f->c));
    n_fmus++;
}

/* Set the connected inputs of FMU dst (or of every FMU, dst < 0) from their sources. */
static void exchange(int dst) {
    for (int i = 0; i < n_links; i++) {
        Link *l = &links[i];
        if (dst >= 0 && l->dst != dst) continue;
        fmi2Real v;
        CHECK(fmus[l->src].get_real(fmus[l->src].c, &l->out, 1, &v));
        CHECK(fmus[l->dst].set_real(fmus[l->dst].c, &l->in, 1, &v));
    }
}

static void print_row(double t) {
    printf("%.17g", t);
    for (int i = 0; i < n_out; i++) {
        fmi2Real v;
        CHECK(fmus[out_fmu[i]].get_real(fmus[out_fmu[i]].c, &out_vr[i], 1, &v));
        printf(",%.17g", v);
    }
    printf("\n");
}

static void run(int steps, double h) {
    for (int i = 0; i < n_fmus; i++) {
        exchange(i);
        CHECK(fmus[i].exit_init(fmus[i].c));
    }
    exchange(-1);
    print_row(0.0);
    double start = seconds();
    for (int n = 0; n < steps; n++) {
        for (int k = 0; k < n_order; k++) {
            exchange(order[k]);
            CHECK(fmus[order[k]].do_step(fmus[order[k]].c, n * h, h, fmi2True));
        }
        print_row((n + 1) * h);
    }
    fprintf(stderr, "# stepped %d steps in %.6f s\n", steps, seconds() - start);
    for (int i = 0; i < n_fmus; i++) {
        CHECK(fmus[i].terminate(fmus[i].c));
        fmus[i].free_instance(fmus[i].c);
    }
}

int main(void) {
    char line[8192], a[64], b[4096], c[256], d[256];
    while (fgets(line, sizeof line, stdin)) {
        line[strcspn(line, "\n")] = '\0';
        char *rest = strchr(line, ' ');
        if (!rest) continue;
        *rest++ = '\0';
        if (!strcmp(line, "fmu") && sscanf(rest, "%63s %4095s %255s %255s", a, b, c, d) == 4 && n_fmus < MAX_FMUS) {
            load(a, b, c, d);
        } else if (!strcmp(line, "real") && sscanf(rest, "%63s %255s %255s", a, c, d) == 3) {
            fmi2ValueReference vr = (fmi2ValueReference)strtoul(c, NULL, 10);
            fmi2Real v = strtod(d, NULL);
            CHECK(fmus[find(a)].set_real(fmus[find(a)].c, &vr, 1, &v));
        } else if (!strcmp(line, "string") && sscanf(rest, "%63s %255s", a, c) == 2) {
            fmi2ValueReference vr = (fmi2ValueReference)strtoul(c, NULL, 10);
            fmi2String v = strchr(strchr(rest, ' ') + 1, ' ') + 1;
            CHECK(fmus[find(a)].set_string(fmus[find(a)].c, &vr, 1, &v));
        } else if (!strcmp(line, "connect") && sscanf(rest, "%63s %255s %63s %255s", a, c, b, d) == 4 &&
                   n_links < MAX_LINKS) {
            links[n_links++] = (Link){find(a), find(b), (fmi2ValueReference)strtoul(c, NULL, 10),
                                      (fmi2ValueReference)strtoul(d, NULL, 10)};
        } else if (!strcmp(line, "step")) {
            for (char *name = strtok(rest, " "); name && n_order < MAX_FMUS; name = strtok(NULL, " "))
                order[n_order++] = find(name);
        } else if (!strcmp(line, "output") && sscanf(rest, "%63s %255s", a, c) == 2 && n_out < MAX_LINKS) {
            out_fmu[n_out] = find(a);
            out_vr[n_out++] = (fmi2ValueReference)strtoul(c, NULL, 10);
        } else if (!strcmp(line, "run") && sscanf(rest, "%255s %255s", c, d) == 2) {
            run(atoi(c), strtod(d, NULL));
        } else {
            fprintf(stderr, "bad line: %s %s\n", line, rest);
            return 2;
        }
    }
    return 0;
}
