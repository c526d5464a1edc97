/* What the FMI 2.0 and FMI 3.0 binaries share: see fmu_runtime.h. */
#define _GNU_SOURCE
#include "fmu_runtime.h"

#include <dlfcn.h>
#include <errno.h>
#include <gnu/libc-version.h>
#include <link.h>
#include <math.h>
#include <pthread.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <unistd.h>

typedef struct {
    char library[4096], executable[4096], version[32];
    char runtime[4096], glibc[32], system[4096]; /* a standalone FMU's (orchestration/standalone.py) */
} EnvironmentRecord;

int is_folder(const char *path) {
    struct stat info;
    return stat(path, &info) == 0 && S_ISDIR(info.st_mode);
}

static void trim(char *s) {
    size_t n = strlen(s);
    while (n && (s[n - 1] == '\n' || s[n - 1] == '\r' || s[n - 1] == ' ' || s[n - 1] == '\t')) s[--n] = '\0';
    size_t start = strspn(s, " \t");
    memmove(s, s + start, strlen(s + start) + 1);
}

/* Read "key = value" lines; returns 0 with a message in error on failure. */
static int read_record(const char *path, EnvironmentRecord *record, char *error, size_t size) {
    FILE *f = fopen(path, "r");
    if (!f) {
        snprintf(error, size, "cannot read %s (%s)", path, strerror(errno));
        return 0;
    }
    memset(record, 0, sizeof *record);
    char line[4200];
    while (fgets(line, sizeof line, f)) {
        char *eq = strchr(line, '=');
        if (line[0] == '#' || !eq) continue;
        *eq = '\0';
        char *key = line, *value = eq + 1;
        trim(key);
        trim(value);
        if (!strcmp(key, "library")) snprintf(record->library, sizeof record->library, "%s", value);
        else if (!strcmp(key, "executable")) snprintf(record->executable, sizeof record->executable, "%s", value);
        else if (!strcmp(key, "version")) snprintf(record->version, sizeof record->version, "%s", value);
        else if (!strcmp(key, "runtime")) snprintf(record->runtime, sizeof record->runtime, "%s", value);
        else if (!strcmp(key, "glibc")) snprintf(record->glibc, sizeof record->glibc, "%s", value);
        else if (!strcmp(key, "system")) snprintf(record->system, sizeof record->system, "%s", value);
    }
    fclose(f);
    if (!record->library[0] || !record->version[0] || !(record->executable[0] || record->runtime[0])) {
        snprintf(error, size, "%s lacks one of library, version, and executable or runtime", path);
        return 0;
    }
    return 1;
}

/* "3.11.7 (main, ...)" starts with "3.11" and the next character is no digit. */
static int same_version(const char *running, const char *recorded) {
    size_t n = strlen(recorded);
    return strncmp(running, recorded, n) == 0 && (running[n] < '0' || running[n] > '9');
}



static int resolve_python(void *handle, PythonApi *py) {
#define RESOLVE_PY(name) if (!(py->name = (__typeof__(name) *)dlsym(handle, #name))) return 0;
    PYTHON_FUNCTIONS(RESOLVE_PY)
#undef RESOLVE_PY
    return 1;
}

/* Start the recorded environment's interpreter; a user's PYTHONHOME still wins. */
static int start_python(const PythonApi *py, const EnvironmentRecord *record, const char *path, char *error,
                        size_t size) {
    PyConfig config;
    py->PyConfig_InitPythonConfig(&config);
    config.install_signal_handlers = 0; /* the host owns SIGINT and the others */
    config.parse_argv = 0;
    PyStatus status = py->PyConfig_SetBytesString(&config, &config.executable, record->executable);
    if (!py->PyStatus_Exception(status)) status = py->Py_InitializeFromConfig(&config);
    py->PyConfig_Clear(&config);
    if (py->PyStatus_Exception(status)) {
        snprintf(error, size, "Python %s could not start for the environment %s recorded in %s: %s", record->version,
                 record->executable, path, status.err_msg ? status.err_msg : "unknown reason");
        return 0;
    }
    py->PyEval_SaveThread(); /* release the GIL: pythonfmu takes it for every call */
    return 1;
}

/* ---- a standalone FMU's bundled runtime ---------------------------------------------- */

/* "2.35" < "2.4"? Compared as numbers, part by part. */
static int version_older(const char *have, const char *need) {
    while (*have || *need) {
        char *h_end, *n_end;
        long h = strtol(have, &h_end, 10), n = strtol(need, &n_end, 10);
        if (h != n) return h < n;
        have = *h_end ? h_end + 1 : h_end;
        need = *n_end ? n_end + 1 : n_end;
    }
    return 0;
}

/* What the runtime needs of the host: a glibc as new as its binaries' symbol versions,
 * and the system libraries it maps (loaded here, globally, so that a missing one is named
 * instead of failing an import deep inside Python). */
static int check_host(const EnvironmentRecord *record, const char *path, char *error, size_t size) {
    const char *have = gnu_get_libc_version();
    if (record->glibc[0] && version_older(have, record->glibc)) {
        snprintf(error, size, "this FMU's Python runtime needs glibc %s or newer (%s); this host has glibc %s",
                 record->glibc, path, have);
        return 0;
    }
    char names[4096];
    snprintf(names, sizeof names, "%s", record->system);
    char *rest = NULL;
    for (char *name = strtok_r(names, " ", &rest); name; name = strtok_r(NULL, " ", &rest)) {
        if (!dlopen(name, RTLD_NOW | RTLD_GLOBAL)) {
            snprintf(error, size, "this FMU's Python runtime needs the system library %s, which this host lacks (%s)",
                     name, dlerror());
            return 0;
        }
    }
    return 1;
}

/* Every file the runtime's MANIFEST.txt lists must be there: a damaged runtime is named
 * by its first missing file, before Python starts and fails somewhere less clear. */
static int check_manifest(const char *runtime, char *error, size_t size) {
    char manifest[4200], line[4200], file[8400];
    snprintf(manifest, sizeof manifest, "%s/MANIFEST.txt", runtime);
    FILE *f = fopen(manifest, "r");
    if (!f) {
        snprintf(error, size, "the FMU's Python runtime is damaged: cannot read %s (%s)", manifest, strerror(errno));
        return 0;
    }
    int ok = 1;
    while (ok && fgets(line, sizeof line, f)) {
        trim(line);
        snprintf(file, sizeof file, "%s/%s", runtime, line);
        if (line[0] && access(file, R_OK) != 0) {
            snprintf(error, size, "the FMU's Python runtime is damaged: %s is missing (%s); unpack the FMU again",
                     file, strerror(errno));
            ok = 0;
        }
    }
    fclose(f);
    return ok;
}

/* Start the bundled runtime isolated from the host's environment: UTF-8 mode, no
 * PYTHONHOME/PYTHONPATH/user site, no site module, its own folder as home, and its
 * standard library, lib-dynload and site-packages as the whole module search path. */
static int start_bundled(const PythonApi *py, const EnvironmentRecord *record, const char *runtime,
                         const char *path, char *error, size_t size) {
    PyPreConfig preconfig;
    py->PyPreConfig_InitIsolatedConfig(&preconfig);
    preconfig.utf8_mode = 1;
    PyStatus status = py->Py_PreInitialize(&preconfig);
    PyConfig config;
    py->PyConfig_InitIsolatedConfig(&config);
    config.install_signal_handlers = 0; /* the host owns SIGINT and the others */
    config.site_import = 0;
    config.write_bytecode = 0; /* the runtime brings its bytecode; nothing is written into the FMU */
    if (!py->PyStatus_Exception(status)) status = py->PyConfig_SetBytesString(&config, &config.home, runtime);
    static const char *const folders[] = {"", "/lib-dynload", "/site-packages"}; /* under lib/pythonX.Y */
    config.module_search_paths_set = 1;
    for (size_t i = 0; i < sizeof folders / sizeof *folders && !py->PyStatus_Exception(status); i++) {
        char folder[4400];
        snprintf(folder, sizeof folder, "%s/lib/python%s%s", runtime, record->version, folders[i]);
        wchar_t *wide = py->Py_DecodeLocale(folder, NULL);
        status = wide ? py->PyWideStringList_Append(&config.module_search_paths, wide) : py->PyStatus_NoMemory();
        py->PyMem_RawFree(wide);
    }
    if (!py->PyStatus_Exception(status)) status = py->Py_InitializeFromConfig(&config);
    py->PyConfig_Clear(&config);
    if (py->PyStatus_Exception(status)) {
        snprintf(error, size, "the Python runtime in %s (%s) could not start: %s", runtime, path,
                 status.err_msg ? status.err_msg : "unknown reason");
        return 0;
    }
    py->PyEval_SaveThread(); /* release the GIL: pythonfmu takes it for every call */
    return 1;
}

/* Load the FMU's bundled libpython ``library``, globally or (``lmid`` given) in a new
 * link-map namespace, whose id goes to ``lmid``, and check that it is the recorded version. */
static int open_bundled(const EnvironmentRecord *record, const char *library, const char *path, PythonApi *py,
                        Lmid_t *lmid, char *error, size_t size) {
    void *handle = lmid ? dlmopen(LM_ID_NEWLM, library, RTLD_NOW) : dlopen(library, RTLD_NOW | RTLD_GLOBAL);
    if (!handle || (lmid && dlinfo(handle, RTLD_DI_LMID, lmid) != 0) || !resolve_python(handle, py)) {
        snprintf(error, size, "cannot load the FMU's Python library %s%s (%s)", library,
                 lmid ? " in a namespace of its own" : "", handle ? "it lacks the Python C API" : dlerror());
        return 0;
    }
    if (!same_version(py->Py_GetVersion(), record->version)) {
        snprintf(error, size, "the FMU's Python library %s is Python %.20s, not %s as %s says", library,
                 py->Py_GetVersion(), record->version, path);
        return 0;
    }
    return 1;
}

/* A standalone FMU in a host with no Python: check the host and the runtime, load its
 * libpython globally (numpy's extensions find the Py* symbols there) and start it. */
static int load_bundled(const char *resources, const EnvironmentRecord *record, const char *path, PythonApi *py,
                        char *error, size_t size) {
    char runtime[4200], library[8400];
    snprintf(runtime, sizeof runtime, "%s/%s", resources, record->runtime);
    snprintf(library, sizeof library, "%s/%s", resources, record->library);
    if (!check_host(record, path, error, size) || !check_manifest(runtime, error, size)) return 0;
    if (!open_bundled(record, library, path, py, NULL, error, size)) return 0;
    return py->Py_IsInitialized() || start_bundled(py, record, runtime, path, error, size);
}

/* ---- a standalone FMU in a host that runs a Python of its own ---------------------------
 * Its slave must not run in the host's interpreter (the host's numpy, or none, is not the
 * one the FMU was built and checked with), so the bundled runtime starts in a link-map
 * namespace of its own (dlmopen): its libpython, libc and numpy are copies that share no
 * symbol with the host's. Two things of a namespace's libc are not separate, and are
 * handled here: the threads' key slots (pthread keys index one array in each thread, so
 * the host's and the namespace's keys are kept apart: the namespace's take
 * [KEYS_SPLIT, KEYS_END), the host's the rest), and the ctype tables of a thread that the
 * namespace's libc did not start (set by enter_runtime_thread on each host thread). */
#define KEYS_SPLIT 256
#define KEYS_END 512
static Lmid_t runtime_namespace = LM_ID_BASE;
static void (*namespace_ctype_init)(void) = NULL;

void enter_runtime_thread(void) {
    static __thread int ready = 0;
    if (namespace_ctype_init && !ready) namespace_ctype_init(), ready = 1;
}

int in_runtime_namespace(void) { return runtime_namespace != LM_ID_BASE; }

/* Run the Python code ``format`` (printf's, with ``...``) in the interpreter of ``py``,
 * with ``path`` bound to ``text``: it goes in as a str decoded from hex, so no character
 * of it can break the code. 0 if the code failed. */
static int run_with_path(const PythonApi *py, const char *text, const char *format, ...)
    __attribute__((format(printf, 3, 4)));
static int run_with_path(const PythonApi *py, const char *text, const char *format, ...) {
    char hex[8200], body[2000], code[11000];
    size_t n = 0;
    hex[0] = '\0';
    for (const unsigned char *c = (const unsigned char *)text; *c && n + 3 < sizeof hex; c++)
        n += (size_t)snprintf(hex + n, sizeof hex - n, "%02x", *c);
    va_list args;
    va_start(args, format);
    vsnprintf(body, sizeof body, format, args);
    va_end(args);
    snprintf(code, sizeof code, "path = bytes.fromhex('%s').decode('utf-8', 'surrogateescape')\n%sdel path\n", hex,
             body);
    PyGILState_STATE gil = py->PyGILState_Ensure();
    int failed = py->PyRun_SimpleStringFlags(code, NULL);
    py->PyGILState_Release(gil);
    return !failed;
}

/* Fill the namespace libc's key slots below KEYS_SPLIT, and hold the host's slots from
 * KEYS_SPLIT to KEYS_END, so that neither hands out a slot the other uses. */
static int separate_thread_keys(void *libc, char *error, size_t size) {
    typedef int KeyCreate(pthread_key_t *, void (*)(void *));
    KeyCreate *create = (KeyCreate *)dlsym(libc, "pthread_key_create");
    pthread_key_t key = 0, held[KEYS_END];
    int n = 0, reserved = 0;
    if (!create) return snprintf(error, size, "the runtime's libc lacks pthread_key_create"), 0;
    do {
        if (create(&key, NULL)) return snprintf(error, size, "the runtime's libc has no thread keys left"), 0;
    } while (key < KEYS_SPLIT - 1);
    do {
        if (pthread_key_create(&key, NULL)) break;
        held[n++] = key;
    } while (key < KEYS_END - 1 && n < KEYS_END);
    for (int i = 0; i < n; i++) {
        if (held[i] < KEYS_SPLIT) pthread_key_delete(held[i]);
        else reserved += held[i] < KEYS_END;
    }
    if (reserved != KEYS_END - KEYS_SPLIT) {
        snprintf(error, size, "the host uses thread keys %d..%d, which the FMU's Python runtime needs for itself",
                 KEYS_SPLIT, KEYS_END - 1);
        return 0;
    }
    return 1;
}

/* A libpython named ``file`` that is mapped in this process but loaded in a namespace
 * other than the host's (another standalone FMU's runtime): its namespace and path.
 * dl_iterate_phdr sees the caller's namespace only, so the mappings are read instead. */
static int namespace_of(const char *file, Lmid_t *lmid, char *path, size_t size) {
    FILE *maps = fopen("/proc/self/maps", "r");
    char line[4600];
    int found = 0;
    while (maps && !found && fgets(line, sizeof line, maps)) {
        trim(line);
        size_t n = strlen(line), mark = strlen(" (deleted)"); /* a host removed the first FMU's files */
        if (n > mark && !strcmp(line + n - mark, " (deleted)")) line[n - mark] = '\0';
        char *name = strchr(line, '/'), *slash = strrchr(line, '/');
        unsigned long start = strtoul(line, NULL, 16);
        if (!name || strcmp(slash + 1, file)) continue;
        Dl_info info;
        struct link_map *map = NULL;
        if (dladdr1((void *)start, &info, (void **)&map, RTLD_DL_LINKMAP) && map &&
            dlinfo(map, RTLD_DI_LMID, lmid) == 0 && *lmid != LM_ID_BASE) {
            snprintf(path, size, "%s", name);
            found = 1;
        }
    }
    if (maps) fclose(maps);
    return found;
}

/* The namespace's libc: its thread keys kept apart from the host's (when ``fresh``) and
 * its ctype set-up for the host's threads. */
static int adopt_namespace(Lmid_t lmid, int fresh, char *error, size_t size) {
    void *libc = dlmopen(lmid, "libc.so.6", RTLD_NOW | RTLD_NOLOAD);
    if (!libc) return snprintf(error, size, "the FMU's Python runtime has no libc in its namespace"), 0;
    if (fresh && !separate_thread_keys(libc, error, size)) return 0;
    namespace_ctype_init = (void (*)(void))dlsym(libc, "__ctype_init");
    if (!namespace_ctype_init) return snprintf(error, size, "the runtime's libc lacks __ctype_init"), 0;
    runtime_namespace = lmid;
    enter_runtime_thread();
    return 1;
}

/* The running runtime also searches this FMU's runtime folders, after its own: a host
 * may remove the first FMU's files (fmpy's simulate_fmu does) while its runtime runs. */
static int extend_path(const PythonApi *py, const EnvironmentRecord *record, const char *runtime, char *error,
                       size_t size) {
    if (run_with_path(py, runtime,
                      "import sys\nroot = path + '/lib/python%s'\nsys.path.extend(p for p in (root, root + "
                      "'/lib-dynload', root + '/site-packages') if p not in sys.path)\n", record->version))
        return 1;
    return snprintf(error, size, "the running Python runtime did not take %s's folders", runtime), 0;
}

/* A standalone FMU in a host with a Python of its own: the runtime that another
 * standalone FMU started in a namespace (one per process: their thread keys would
 * clash), else this one's, started in a new namespace. */
static int load_in_namespace(const char *resources, const EnvironmentRecord *record, const char *path,
                             PythonApi *py, char *error, size_t size) {
    char runtime[4200], library[8400];
    snprintf(runtime, sizeof runtime, "%s/%s", resources, record->runtime);
    snprintf(library, sizeof library, "%s/%s", resources, record->library);
    const char *file = strrchr(library, '/') ? strrchr(library, '/') + 1 : library;
    Lmid_t lmid;
    char running_path[4096];
    if (namespace_of(file, &lmid, running_path, sizeof running_path)) {
        void *running = dlmopen(lmid, running_path, RTLD_NOW | RTLD_NOLOAD);
        if (!running || !resolve_python(running, py) || !py->Py_IsInitialized())
            return snprintf(error, size, "the Python runtime %s of another FMU in this process is unusable",
                            running_path), 0;
        return adopt_namespace(lmid, 0, error, size) && extend_path(py, record, runtime, error, size);
    }
    if (!check_host(record, path, error, size) || !check_manifest(runtime, error, size) ||
        !open_bundled(record, library, path, py, &lmid, error, size))
        return 0;
    return adopt_namespace(lmid, 1, error, size) && start_bundled(py, record, runtime, path, error, size);
}

/* Is the Python that ``py`` resolved a standalone FMU's runtime (loaded globally by the
 * first standalone FMU in a host without Python)? */
static int is_bundled_runtime(const PythonApi *py, const EnvironmentRecord *record) {
    Dl_info info;
    const char *tail = record->library;
    size_t n = strlen(tail);
    if (!dladdr((void *)py->Py_IsInitialized, &info) || !info.dli_fname) return 0;
    size_t m = strlen(info.dli_fname);
    return m > n && info.dli_fname[m - n - 1] == '/' && !strcmp(info.dli_fname + m - n, tail);
}

int publish_binary_functions(void *block, void *step, void *setup, char *error, size_t size) {
    char real[4096];
    Dl_info info;
    if (!dladdr(block, &info) || !info.dli_fname || !realpath(info.dli_fname, real))
        return snprintf(error, size, "the FMU's binary cannot find its own path"), 0;
    if (run_with_path(&python, real, "import sys\nsys.__dict__.setdefault('_rijke_cosim_binaries', {})[path] = "
                      "(%lu, %lu, %lu)\n", (unsigned long)block, (unsigned long)step, (unsigned long)setup))
        return 1;
    return snprintf(error, size, "the FMU's binary could not register itself with its runtime"), 0;
}

static int python_ready = 0;
PythonApi python; /* resolved once Python is ready */

#define PYTHON_VARIABLE "RIJKE_COSIM_PYTHON"
/* What a candidate interpreter prints: its version, its shared library, and whether its
 * environment imports what the FMUs need (the last line is "ok" only if it does). */
#define PROBE_SCRIPT \
    "import sys, sysconfig; print('%d.%d' % sys.version_info[:2]); " \
    "print(sysconfig.get_config_var('LIBDIR') or ''); print(sysconfig.get_config_var('INSTSONAME') or ''); " \
    "import numpy, scipy; print('ok')"

/* Does ``candidate`` run Python of the record's version with numpy and scipy? If so, the
 * record takes its executable and library; else ``tried`` gets why not. */
static int probe_interpreter(const char *candidate, EnvironmentRecord *record, char *tried, size_t size) {
    char reason[256] = "";
    char lines[4][4096] = {"", "", "", ""};
    char library[8200] = "";
    if (access(candidate, X_OK) != 0) {
        snprintf(reason, sizeof reason, "%s", strerror(errno));
    } else {
        char command[8400], quoted[8300];
        size_t n = 0;
        for (const char *p = candidate; *p && n + 5 < sizeof quoted; p++) { /* inside '...': ' as '\'' */
            if (*p == '\'') n += (size_t)snprintf(quoted + n, sizeof quoted - n, "'\\''");
            else quoted[n++] = *p;
        }
        quoted[n] = '\0';
        snprintf(command, sizeof command, "'%s' -I -c \"%s\" 2>/dev/null", quoted, PROBE_SCRIPT);
        FILE *out = popen(command, "r");
        for (int i = 0; out && i < 4 && fgets(lines[i], sizeof lines[i], out); i++) trim(lines[i]);
        if (out) pclose(out);
        snprintf(library, sizeof library, "%s/%s", lines[1], lines[2]);
        if (!lines[0][0]) snprintf(reason, sizeof reason, "runs no Python");
        else if (strcmp(lines[0], record->version))
            snprintf(reason, sizeof reason, "Python %.20s, not %s", lines[0], record->version);
        else if (strcmp(lines[3], "ok")) snprintf(reason, sizeof reason, "its environment cannot import numpy and scipy");
        else if (!lines[2][0] || access(library, R_OK) != 0)
            snprintf(reason, sizeof reason, "no shared library (libpython) beside it");
    }
    if (reason[0]) { /* appended to what was tried before */
        size_t used = strlen(tried);
        snprintf(tried + used, size - used, "%s%s: %s", used ? "; " : "", candidate, reason);
        return 0;
    }
    snprintf(record->executable, sizeof record->executable, "%s", candidate);
    snprintf(record->library, sizeof record->library, "%s", library);
    return 1;
}

/* The recorded interpreter is gone (the environment moved, was rebuilt, or the FMU came
 * to another machine): use one of the same version whose environment imports numpy and
 * scipy. First $RIJKE_COSIM_PYTHON (an interpreter, or an environment's folder), then
 * pythonX.Y on PATH. ``tried`` names each place and why it was not taken. */
static int find_interpreter(EnvironmentRecord *record, char *tried, size_t size) {
    char candidate[4200];
    const char *given = getenv(PYTHON_VARIABLE);
    if (given && *given) {
        if (is_folder(given)) {
            snprintf(candidate, sizeof candidate, "%s/bin/python%s", given, record->version);
            if (access(candidate, X_OK) != 0) snprintf(candidate, sizeof candidate, "%s/bin/python3", given);
        } else {
            snprintf(candidate, sizeof candidate, "%s", given);
        }
        if (probe_interpreter(candidate, record, tried, size)) return 1;
    }
    const char *search = getenv("PATH");
    char folders[8192];
    snprintf(folders, sizeof folders, "%s", search ? search : "");
    char *rest = NULL;
    for (char *folder = strtok_r(folders, ":", &rest); folder; folder = strtok_r(NULL, ":", &rest)) {
        snprintf(candidate, sizeof candidate, "%s/python%s", *folder ? folder : ".", record->version);
        if (access(candidate, F_OK) == 0 && probe_interpreter(candidate, record, tried, size)) return 1;
    }
    if (!tried[0]) snprintf(tried, size, "no python%s on PATH and %s not set", record->version, PYTHON_VARIABLE);
    return 0;
}

/* Make sure an interpreter runs in this process (once; the caller serialises calls). */
int ensure_python(const char *resources, char *error, size_t size) {
    if (python_ready) return 1;
    char path[4096];
    EnvironmentRecord record;
    snprintf(path, sizeof path, "%s/%s", resources, ENVIRONMENT_RECORD);
    if (!read_record(path, &record, error, size)) return 0;
    const char *fix = "rebuild the FMU (rijke-cosim build) in the environment it should run in, or edit that file";
    PythonApi py;
    void *handle = RTLD_DEFAULT;
    int host_python = resolve_python(RTLD_DEFAULT, &py);
    if (record.runtime[0] && (!host_python || !is_bundled_runtime(&py, &record))) { /* a standalone FMU */
        int started = host_python ? load_in_namespace(resources, &record, path, &py, error, size)
                                  : load_bundled(resources, &record, path, &py, error, size);
        if (!started) return 0;
        python = py;
        python_ready = 1;
        return 1;
    }
    if (!resolve_python(RTLD_DEFAULT, &py)) { /* no Python in the process yet */
        char tried[4000] = "";
        if (access(record.executable, X_OK) != 0 && !find_interpreter(&record, tried, sizeof tried)) {
            snprintf(error, size, "the Python environment %s recorded in %s is missing, and no other of Python %s "
                     "with numpy and scipy was found (tried: %s); set " PYTHON_VARIABLE " to one, or %s",
                     record.executable, path, record.version, tried, fix);
            return 0;
        }
        handle = dlopen(record.library, RTLD_NOW | RTLD_GLOBAL);
        if (!handle || !resolve_python(handle, &py)) {
            snprintf(error, size, "cannot load the Python library %s recorded in %s (%s); %s", record.library, path,
                     handle ? "it lacks the Python C API" : dlerror(), fix);
            return 0;
        }
    }
    const char *running = py.Py_GetVersion();
    if (!same_version(running, record.version)) {
        snprintf(error, size, "this FMU was built for Python %s (%s), but the process has Python %.20s; %s",
                 record.version, path, running, fix);
        return 0;
    }
    if (!py.Py_IsInitialized() && !start_python(&py, &record, path, error, size)) return 0;
    python = py;
    python_ready = 1;
    return 1;
}

int resource_path(const char *uri, char *path, size_t size, int plain_paths) {
    if (!uri) return 0;
    const char *p = uri;
    if (plain_paths && p[0] == '/') {
        snprintf(path, size, "%s", p);
        size_t n = strlen(path);
        while (n > 1 && path[n - 1] == '/') path[--n] = '\0';
        return 1;
    }
    if (!strncmp(p, "file://", 7)) p += 7;
    else if (!strncmp(p, "file:", 5)) p += 5;
    else return 0;
    if (!strncmp(p, "localhost/", 10)) p += 9;
    size_t n = 0;
    for (; *p && n + 1 < size; p++) {
        unsigned int byte;
        if (*p == '%' && sscanf(p + 1, "%2x", &byte) == 1) {
            path[n++] = (char)byte;
            p += 2;
        } else {
            path[n++] = *p;
        }
    }
    path[n] = '\0';
    while (n > 1 && path[n - 1] == '/') path[--n] = '\0';
    return 1;
}

uint32_t crc32_update(uint32_t crc, const unsigned char *data, size_t n) {
    for (size_t i = 0; i < n; i++) {
        crc ^= data[i];
        for (int k = 0; k < 8; k++) crc = (crc >> 1) ^ (0xedb88320u & (0u - (crc & 1u)));
    }
    return crc;
}

int file_beside_binary(const char *name, char *path, size_t size) {
    Dl_info info;
    if (!dladdr((void *)&file_beside_binary, &info) || !info.dli_fname) return 0;
    snprintf(path, size, "%s", info.dli_fname);
    char *slash = strrchr(path, '/');
    if (slash) *(slash + 1) = '\0'; else path[0] = '\0';
    strncat(path, name, size - strlen(path) - 1);
    return 1;
}

static void (*release_library_state)(void) = NULL;

static void release_library_state_at_exit(void) {
    if (release_library_state) release_library_state();
}

void *open_library_beside(const char *name, char *error, size_t size) {
    char path[4096];
    if (!file_beside_binary(name, path, sizeof path)) {
        snprintf(error, size, "the FMU's binary cannot find its own path");
        return NULL;
    }
    /* in the runtime's namespace, if it has one: the library calls that runtime's Python */
    void *lib = in_runtime_namespace() ? dlmopen(runtime_namespace, path, RTLD_NOW) : dlopen(path, RTLD_NOW | RTLD_LOCAL);
    if (!lib) {
        snprintf(error, size, "cannot load %s: %s", path, dlerror());
        return NULL;
    }
    release_library_state = (void (*)(void))dlsym(lib, "finalizePythonInterpreter");
    atexit(release_library_state_at_exit); /* registered after the library's destructors: runs first */
    return lib;
}

int real_port_slots(const VariableInfo *variables, int n_variables, int causality, int *slots) {
    int n = 0;
    for (int i = 0; i < n_variables; i++) {
        const VariableInfo *v = &variables[i];
        if (v->type != TYPE_REAL || v->position < 0 || v->causality != causality) continue;
        for (int k = 0; k < v->size; k++) slots[n++] = v->position + k;
    }
    return n;
}

int slots_finite(const double *block, const int *slots, int n) {
    for (int i = 0; i < n; i++)
        if (!isfinite(block[slots[i]])) return 0;
    return 1;
}

long call_step(PyObject *step, PyObject *refuse_step, double t, double h, int inputs_finite, double *block,
               int status_slot, const int *output_slots, int n_outputs, int error_status) {
    PyGILState_STATE gil = python.PyGILState_Ensure();
    PyObject *t_object = python.PyFloat_FromDouble(t), *h_object = python.PyFloat_FromDouble(h);
    PyObject *finite_object = python.PyLong_FromLong(inputs_finite);
    PyObject *result = t_object && h_object && finite_object
                           ? python.PyObject_CallFunctionObjArgs(step, t_object, h_object, finite_object, NULL)
                           : NULL;
    long outcome = result ? python.PyLong_AsLong(result) : -1;
    if (outcome < 0) python.PyErr_Clear();
    if (result) python.Py_DecRef(result);
    if (outcome >= 0 && !(outcome & STEP_REFUSED) && !slots_finite(block, output_slots, n_outputs)) {
        PyObject *refused = python.PyObject_CallFunctionObjArgs(refuse_step, NULL);
        if (refused) python.Py_DecRef(refused);
        else python.PyErr_Clear();
        outcome |= STEP_REFUSED | STEP_LOGGED; /* refuse_step logged why */
        block[status_slot] = fmax(block[status_slot], error_status); /* refused, whatever it managed to log */
    }
    if (t_object) python.Py_DecRef(t_object);
    if (h_object) python.Py_DecRef(h_object);
    if (finite_object) python.Py_DecRef(finite_object);
    python.PyGILState_Release(gil);
    return outcome;
}

#define CRC_OFFSET 88

static uint32_t state_crc(const unsigned char *serialised, size_t payload) {
    uint32_t crc = crc32_update(0xffffffffu, serialised, CRC_OFFSET);
    return ~crc32_update(crc, serialised + STATE_HEADER_SIZE, payload);
}

void state_header_write(unsigned char *out, uint32_t magic, const char *token, uint32_t mode, double time,
                        uint64_t payload) {
    memcpy(out, &magic, 4);
    memset(out + 4, 0, 64);
    memcpy(out + 4, token, strnlen(token, 63));
    memcpy(out + 68, &mode, 4);
    memcpy(out + 72, &time, 8);
    memcpy(out + 80, &payload, 8);
    uint32_t crc = state_crc(out, payload);
    memcpy(out + CRC_OFFSET, &crc, 4);
}

StateCheck state_header_read(const unsigned char *in, size_t size, uint32_t magic, const char *token,
                             uint32_t max_mode, uint32_t *mode, double *time, uint64_t *payload, char found[65]) {
    uint32_t seen = 0, crc = 0;
    memset(found, 0, 65);
    if (!in || size <= STATE_HEADER_SIZE) return STATE_TOO_SHORT;
    memcpy(&seen, in, 4);
    memcpy(found, in + 4, 64);
    memcpy(mode, in + 68, 4);
    memcpy(time, in + 72, 8);
    memcpy(payload, in + 80, 8);
    memcpy(&crc, in + CRC_OFFSET, 4);
    if (seen != magic) return STATE_NOT_OURS;
    if (strcmp(found, token)) return STATE_OTHER_FMU;
    if (*payload != size - STATE_HEADER_SIZE || *mode > max_mode || state_crc(in, *payload) != crc) return STATE_DAMAGED;
    return STATE_FITS;
}
