/*
 * fmi2_driver: runs an unzipped FMI 2.0 Co-Simulation FMU through its default
 * experiment and prints its outputs, the way a plain C importer on the platform would.
 *
 *     fmi2_driver UNZIPPED_FMU_DIR [PLATFORM_FOLDER]
 *
 * It reads modelDescription.xml (GUID, CoSimulation modelIdentifier, DefaultExperiment,
 * the Real/Integer/Boolean outputs), loads binaries/<platform>/<modelIdentifier>.<ext>
 * (the platform this driver was compiled for unless PLATFORM_FOLDER is given), passes
 * the archive's resources/ folder as a file: URI, and calls fmi2Instantiate,
 * fmi2SetupExperiment, fmi2EnterInitializationMode, fmi2ExitInitializationMode, then
 * fmi2DoStep from startTime to stopTime in steps of stepSize, fmi2Terminate and
 * fmi2FreeInstance. stdout is CSV: a header `time,<output>...`, then one row per
 * communication point (t0 included), reals printed with 17 significant digits so they
 * read back bit for bit. Messages from the FMU's logger go to stderr. Exit status 0 only
 * if every call returned fmi2OK.
 *
 * The FMI 2.0 types are declared here (C ABI of fmi2TypesPlatform.h / fmi2FunctionTypes.h)
 * so the driver builds with nothing but a C compiler for each platform.
 */
#ifndef _WIN32
#define _XOPEN_SOURCE 700 /* realpath */
#endif
#include <ctype.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#ifdef _WIN32
#include <windows.h>
#else
#include <dlfcn.h>
#include <limits.h>
#endif

typedef void *fmi2Component;
typedef void *fmi2ComponentEnvironment;
typedef unsigned int fmi2ValueReference;
typedef double fmi2Real;
typedef int fmi2Integer;
typedef int fmi2Boolean;
typedef const char *fmi2String;
typedef enum { fmi2OK, fmi2Warning, fmi2Discard, fmi2Error, fmi2Fatal, fmi2Pending } fmi2Status;
typedef enum { fmi2ModelExchange, fmi2CoSimulation } fmi2Type;

typedef void (*fmi2CallbackLogger)(fmi2ComponentEnvironment, fmi2String, fmi2Status, fmi2String,
                                   fmi2String, ...);
typedef void *(*fmi2CallbackAllocateMemory)(size_t, size_t);
typedef void (*fmi2CallbackFreeMemory)(void *);
typedef void (*fmi2StepFinished)(fmi2ComponentEnvironment, fmi2Status);

typedef struct {
    fmi2CallbackLogger logger;
    fmi2CallbackAllocateMemory allocateMemory;
    fmi2CallbackFreeMemory freeMemory;
    fmi2StepFinished stepFinished;
    fmi2ComponentEnvironment componentEnvironment;
} fmi2CallbackFunctions;

typedef const char *(*fmi2GetVersionTYPE)(void);
typedef const char *(*fmi2GetTypesPlatformTYPE)(void);
typedef fmi2Component (*fmi2InstantiateTYPE)(fmi2String, fmi2Type, fmi2String, fmi2String,
                                             const fmi2CallbackFunctions *, fmi2Boolean,
                                             fmi2Boolean);
typedef void (*fmi2FreeInstanceTYPE)(fmi2Component);
typedef fmi2Status (*fmi2SetupExperimentTYPE)(fmi2Component, fmi2Boolean, fmi2Real, fmi2Real,
                                              fmi2Boolean, fmi2Real);
typedef fmi2Status (*fmi2ComponentTYPE)(fmi2Component);
typedef fmi2Status (*fmi2GetRealTYPE)(fmi2Component, const fmi2ValueReference *, size_t,
                                      fmi2Real *);
typedef fmi2Status (*fmi2GetIntegerTYPE)(fmi2Component, const fmi2ValueReference *, size_t,
                                         fmi2Integer *);
typedef fmi2Status (*fmi2DoStepTYPE)(fmi2Component, fmi2Real, fmi2Real, fmi2Boolean);

#ifdef _WIN64
#define HOST_PLATFORM "win64"
#define LIBRARY_EXTENSION ".dll"
#elif defined(__APPLE__)
#define HOST_PLATFORM "darwin64"
#define LIBRARY_EXTENSION ".dylib"
#elif defined(__linux__) && defined(__aarch64__)
#define HOST_PLATFORM "aarch64-linux"
#define LIBRARY_EXTENSION ".so"
#elif defined(__linux__) && defined(__x86_64__)
#define HOST_PLATFORM "linux64"
#define LIBRARY_EXTENSION ".so"
#else
#error "no FMI 2.0 binary folder known for this platform"
#endif

enum { KIND_REAL, KIND_INTEGER, KIND_BOOLEAN };

typedef struct {
    char *name;
    fmi2ValueReference vr;
    int kind;
} Output;

static void die(const char *format, ...) {
    va_list args;
    va_start(args, format);
    fputs("fmi2_driver: ", stderr);
    vfprintf(stderr, format, args);
    fputc('\n', stderr);
    va_end(args);
    exit(2);
}

static char *read_file(const char *path) {
    FILE *f = fopen(path, "rb");
    if (!f) die("cannot open %s", path);
    if (fseek(f, 0, SEEK_END) != 0) die("cannot seek %s", path);
    long size = ftell(f);
    if (size < 0 || fseek(f, 0, SEEK_SET) != 0) die("cannot read %s", path);
    char *text = malloc((size_t)size + 1);
    if (!text) die("out of memory reading %s", path);
    if (fread(text, 1, (size_t)size, f) != (size_t)size) die("cannot read %s", path);
    text[size] = '\0';
    fclose(f);
    return text;
}

/* The end of the tag that starts at `tag` ('<'): its closing '>' outside quotes. */
static const char *tag_end(const char *tag) {
    char quote = 0;
    for (const char *p = tag; *p; p++) {
        if (quote) {
            if (*p == quote) quote = 0;
        } else if (*p == '"' || *p == '\'') {
            quote = *p;
        } else if (*p == '>') {
            return p;
        }
    }
    return NULL;
}

/* The value of attribute `name` in the tag [tag, end), or NULL. Copied, entities kept
 * as written (the values read here are identifiers, numbers and GUIDs). */
static char *attribute(const char *tag, const char *end, const char *name) {
    size_t len = strlen(name);
    char quote = 0;
    for (const char *p = tag; p < end; p++) {
        if (quote) {
            if (*p == quote) quote = 0;
            continue;
        }
        if (*p == '"' || *p == '\'') {
            quote = *p;
            continue;
        }
        if (!isspace((unsigned char)*p)) continue;
        const char *q = p + 1;
        if ((size_t)(end - q) <= len || strncmp(q, name, len) != 0) continue;
        q += len;
        while (q < end && isspace((unsigned char)*q)) q++;
        if (q >= end || *q != '=') continue;
        q++;
        while (q < end && isspace((unsigned char)*q)) q++;
        if (q >= end || (*q != '"' && *q != '\'')) continue;
        char close = *q++;
        const char *stop = memchr(q, close, (size_t)(end - q));
        if (!stop) return NULL;
        char *value = malloc((size_t)(stop - q) + 1);
        if (!value) die("out of memory");
        memcpy(value, q, (size_t)(stop - q));
        value[stop - q] = '\0';
        return value;
    }
    return NULL;
}

/* The first element `<element` at or after `from`; sets *end to its closing '>'. */
static const char *find_element(const char *from, const char *element, const char **end) {
    size_t len = strlen(element);
    for (const char *p = strstr(from, element); p; p = strstr(p + 1, element)) {
        char next = p[len];
        if (p[0] == '<' && (isspace((unsigned char)next) || next == '>' || next == '/')) {
            *end = tag_end(p);
            if (!*end) die("modelDescription.xml: unterminated %s tag", element);
            return p;
        }
    }
    return NULL;
}

static double number_attribute(const char *tag, const char *end, const char *name,
                               double fallback) {
    char *text = attribute(tag, end, name);
    if (!text) return fallback;
    char *rest;
    double value = strtod(text, &rest);
    if (rest == text || *rest != '\0') die("modelDescription.xml: %s=\"%s\" is not a number", name, text);
    free(text);
    return value;
}

/* The file: URI of `dir`/resources with `dir` made absolute (the folder need not exist:
 * an FMU without resources gets the location too), percent-encoding what a URI path may
 * not hold, as FMI 2.0 asks for fmuResourceLocation. */
static char *resource_uri(const char *dir) {
    const char *path = dir;
#ifdef _WIN32
    char absolute[4096];
    DWORD n = GetFullPathNameA(path, sizeof absolute, absolute, NULL);
    if (n == 0 || n >= sizeof absolute) die("cannot resolve %s", path);
    for (char *c = absolute; *c; c++)
        if (*c == '\\') *c = '/';
    const char *prefix = "file:///";
#else
    char absolute[PATH_MAX];
    if (!realpath(path, absolute)) die("cannot resolve %s", path);
    const char *prefix = "file://";
#endif
    size_t len = strlen(absolute);
    char *uri = malloc(strlen(prefix) + 3 * len + sizeof "/resources");
    if (!uri) die("out of memory");
    char *out = uri + sprintf(uri, "%s", prefix);
    for (const unsigned char *c = (const unsigned char *)absolute; *c; c++) {
        if (isalnum(*c) || strchr("/-._~:", *c)) {
            *out++ = (char)*c;
        } else {
            out += sprintf(out, "%%%02X", *c);
        }
    }
    strcpy(out, "/resources");
    return uri;
}

static void *load_library(const char *path) {
#ifdef _WIN32
    /* LoadLibrary wants backslashes. */
    char native[4096];
    snprintf(native, sizeof native, "%s", path);
    for (char *c = native; *c; c++)
        if (*c == '/') *c = '\\';
    HMODULE library = LoadLibraryA(native);
    if (!library) die("cannot load %s (error %lu)", path, (unsigned long)GetLastError());
    return (void *)library;
#else
    void *library = dlopen(path, RTLD_NOW | RTLD_LOCAL);
    if (!library) die("cannot load %s: %s", path, dlerror());
    return library;
#endif
}

static void *symbol(void *library, const char *name) {
#ifdef _WIN32
    void *address = (void *)GetProcAddress((HMODULE)library, name);
#else
    void *address = dlsym(library, name);
#endif
    if (!address) die("the binary exports no %s", name);
    return address;
}

/* FMI 2.0's logger: `message` is a printf format for the arguments that follow. */
static void logger(fmi2ComponentEnvironment env, fmi2String instance, fmi2Status status,
                   fmi2String category, fmi2String message, ...) {
    (void)env;
    fprintf(stderr, "[%s] %s (status %d): ", category ? category : "",
            instance ? instance : "", (int)status);
    if (message) {
        va_list args;
        va_start(args, message);
        vfprintf(stderr, message, args);
        va_end(args);
    }
    fputc('\n', stderr);
}

static void check(fmi2Status status, const char *call) {
    if (status != fmi2OK) die("%s returned status %d", call, (int)status);
}

int main(int argc, char **argv) {
    if (argc < 2 || argc > 3) {
        fprintf(stderr, "usage: %s UNZIPPED_FMU_DIR [PLATFORM_FOLDER]\n", argv[0]);
        return 2;
    }
    const char *dir = argv[1];
    const char *platform = argc == 3 ? argv[2] : HOST_PLATFORM;

    char path[4096];
    snprintf(path, sizeof path, "%s/modelDescription.xml", dir);
    char *xml = read_file(path);

    const char *end;
    const char *root = find_element(xml, "<fmiModelDescription", &end);
    if (!root) die("%s: no fmiModelDescription element", path);
    char *version = attribute(root, end, "fmiVersion");
    if (!version || strcmp(version, "2.0") != 0)
        die("%s: fmiVersion is %s, this driver runs FMI 2.0", path, version ? version : "missing");
    char *guid = attribute(root, end, "guid");
    if (!guid) die("%s: no guid", path);

    const char *cs = find_element(xml, "<CoSimulation", &end);
    if (!cs) die("%s: the FMU has no CoSimulation interface", path);
    char *identifier = attribute(cs, end, "modelIdentifier");
    if (!identifier) die("%s: CoSimulation has no modelIdentifier", path);

    double start = 0.0, stop = 1.0, step = 0.01, tolerance = 0.0;
    int tolerance_defined = 0;
    const char *experiment = find_element(xml, "<DefaultExperiment", &end);
    if (experiment) {
        start = number_attribute(experiment, end, "startTime", start);
        stop = number_attribute(experiment, end, "stopTime", stop);
        step = number_attribute(experiment, end, "stepSize", step);
        tolerance = number_attribute(experiment, end, "tolerance", -1.0);
        tolerance_defined = tolerance > 0.0;
    }
    if (!(step > 0.0) || !(stop >= start)) die("%s: DefaultExperiment has no usable step", path);

    Output outputs[256];
    size_t n_outputs = 0;
    for (const char *sv = find_element(xml, "<ScalarVariable", &end); sv;
         sv = find_element(end, "<ScalarVariable", &end)) {
        char *causality = attribute(sv, end, "causality");
        int is_output = causality && strcmp(causality, "output") == 0;
        free(causality);
        if (!is_output) continue;
        const char *type = end + 1;
        while (*type && isspace((unsigned char)*type)) type++;
        int kind;
        if (strncmp(type, "<Real", 5) == 0) kind = KIND_REAL;
        else if (strncmp(type, "<Integer", 8) == 0) kind = KIND_INTEGER;
        else if (strncmp(type, "<Boolean", 8) == 0) kind = KIND_BOOLEAN;
        else continue; /* String and Enumeration outputs are not printed */
        if (n_outputs == sizeof outputs / sizeof outputs[0]) die("%s: more than 256 outputs", path);
        char *name = attribute(sv, end, "name");
        char *vr = attribute(sv, end, "valueReference");
        if (!name || !vr) die("%s: an output without name or valueReference", path);
        outputs[n_outputs].name = name;
        outputs[n_outputs].vr = (fmi2ValueReference)strtoul(vr, NULL, 10);
        outputs[n_outputs].kind = kind;
        n_outputs++;
        free(vr);
    }

    snprintf(path, sizeof path, "%s/binaries/%s/%s%s", dir, platform, identifier,
             LIBRARY_EXTENSION);
    void *library = load_library(path);
    fmi2GetVersionTYPE get_version = (fmi2GetVersionTYPE)symbol(library, "fmi2GetVersion");
    fmi2GetTypesPlatformTYPE get_types_platform =
        (fmi2GetTypesPlatformTYPE)symbol(library, "fmi2GetTypesPlatform");
    fmi2InstantiateTYPE instantiate = (fmi2InstantiateTYPE)symbol(library, "fmi2Instantiate");
    fmi2FreeInstanceTYPE free_instance = (fmi2FreeInstanceTYPE)symbol(library, "fmi2FreeInstance");
    fmi2SetupExperimentTYPE setup_experiment =
        (fmi2SetupExperimentTYPE)symbol(library, "fmi2SetupExperiment");
    fmi2ComponentTYPE enter_init = (fmi2ComponentTYPE)symbol(library, "fmi2EnterInitializationMode");
    fmi2ComponentTYPE exit_init = (fmi2ComponentTYPE)symbol(library, "fmi2ExitInitializationMode");
    fmi2ComponentTYPE terminate = (fmi2ComponentTYPE)symbol(library, "fmi2Terminate");
    fmi2GetRealTYPE get_real = (fmi2GetRealTYPE)symbol(library, "fmi2GetReal");
    fmi2GetIntegerTYPE get_integer = (fmi2GetIntegerTYPE)symbol(library, "fmi2GetInteger");
    fmi2GetIntegerTYPE get_boolean = (fmi2GetIntegerTYPE)symbol(library, "fmi2GetBoolean");
    fmi2DoStepTYPE do_step = (fmi2DoStepTYPE)symbol(library, "fmi2DoStep");

    if (strcmp(get_version(), "2.0") != 0) die("fmi2GetVersion() = %s", get_version());
    if (strcmp(get_types_platform(), "default") != 0)
        die("fmi2GetTypesPlatform() = %s", get_types_platform());
    fprintf(stderr, "fmi2_driver: %s: fmi2GetVersion() = %s\n", path, get_version());

    char *resources = resource_uri(dir);
    fmi2CallbackFunctions callbacks = {logger, calloc, free, NULL, NULL};
    fmi2Component c = instantiate(identifier, fmi2CoSimulation, guid, resources, &callbacks, 0, 0);
    if (!c) die("fmi2Instantiate returned NULL (resources at %s)", resources);
    check(setup_experiment(c, tolerance_defined, tolerance, start, 1, stop), "fmi2SetupExperiment");
    check(enter_init(c), "fmi2EnterInitializationMode");
    check(exit_init(c), "fmi2ExitInitializationMode");

    printf("time");
    for (size_t i = 0; i < n_outputs; i++) printf(",%s", outputs[i].name);
    printf("\n");
    /* Points are counted (t = t0 + k h), so the last one lands on stopTime. */
    long steps = (long)((stop - start) / step + 0.5);
    for (long k = 0;; k++) {
        double t = start + (double)k * step;
        printf("%.17g", t);
        for (size_t i = 0; i < n_outputs; i++) {
            if (outputs[i].kind == KIND_REAL) {
                fmi2Real value;
                check(get_real(c, &outputs[i].vr, 1, &value), "fmi2GetReal");
                printf(",%.17g", value);
            } else {
                fmi2Integer value;
                if (outputs[i].kind == KIND_INTEGER)
                    check(get_integer(c, &outputs[i].vr, 1, &value), "fmi2GetInteger");
                else
                    check(get_boolean(c, &outputs[i].vr, 1, &value), "fmi2GetBoolean");
                printf(",%d", value);
            }
        }
        printf("\n");
        if (k == steps) break;
        check(do_step(c, t, step, 1), "fmi2DoStep");
    }
    check(terminate(c), "fmi2Terminate");
    free_instance(c);
    fflush(stdout);
    return 0;
}
