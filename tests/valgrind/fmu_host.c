/* A minimal FMI 2.0 co-simulation host for running an FMU's binary under valgrind
 * (tests/test_valgrind_fmus.py). It loads the shared library with dlopen, runs a short
 * simulation with FMU-state get/set/serialize/deserialize (intact and corrupted), a
 * call with a pointer that is not an instance (freed heap memory: any read of it is an
 * invalid read valgrind reports), frees the instance and dlcloses the library, and
 * repeats that `cycles` times. Plain C, so that valgrind's report is about the FMU and
 * not about a host runtime.
 *
 * usage: fmu_host LIBRARY RESOURCE_URI GUID CYCLES STEPS INPUT_VR OUTPUT_VR INPUT_VALUE
 *                 [INTEGER_VR INTEGER_VALUE]...   (Integer parameters set before init)
 * exit status: 0 when every call returned the expected status, 1 otherwise.
 */
#include <dlfcn.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

typedef void *fmi2Component;
typedef void *fmi2FMUstate;
typedef unsigned int fmi2ValueReference;
typedef double fmi2Real;
typedef int fmi2Boolean;
typedef int fmi2Status;
typedef const char *fmi2String;
typedef char fmi2Byte;

typedef struct {
  void (*logger)(void *, fmi2String, fmi2Status, fmi2String, fmi2String, ...);
  void *(*allocateMemory)(size_t, size_t);
  void (*freeMemory)(void *);
  void (*stepFinished)(void *, fmi2Status);
  void *componentEnvironment;
} fmi2CallbackFunctions;

static long messages = 0;

static void logger(void *env, fmi2String name, fmi2Status status, fmi2String category,
                   fmi2String format, ...) {
  char buffer[512];
  va_list args;
  (void)env;
  (void)name;
  (void)status;
  (void)category;
  va_start(args, format);
  vsnprintf(buffer, sizeof buffer, format, args);
  va_end(args);
  messages++;
}

static int failures = 0;

#define EXPECT(call, expected)                                                        \
  do {                                                                                \
    fmi2Status s_ = (call);                                                           \
    if (s_ != (expected)) {                                                           \
      fprintf(stderr, "cycle %d: %s returned %d, expected %d\n", cycle, #call, s_,    \
              (expected));                                                            \
      failures++;                                                                     \
    }                                                                                 \
  } while (0)

#define LOAD(name)                                                                    \
  name##_t name = (name##_t)dlsym(lib, #name);                                        \
  if (!name) {                                                                        \
    fprintf(stderr, "missing symbol %s\n", #name);                                    \
    return 1;                                                                         \
  }

typedef fmi2Component (*fmi2Instantiate_t)(fmi2String, int, fmi2String, fmi2String,
                                           const fmi2CallbackFunctions *, fmi2Boolean,
                                           fmi2Boolean);
typedef void (*fmi2FreeInstance_t)(fmi2Component);
typedef fmi2Status (*fmi2SetupExperiment_t)(fmi2Component, fmi2Boolean, fmi2Real, fmi2Real,
                                            fmi2Boolean, fmi2Real);
typedef fmi2Status (*fmi2EnterInitializationMode_t)(fmi2Component);
typedef fmi2Status (*fmi2ExitInitializationMode_t)(fmi2Component);
typedef fmi2Status (*fmi2SetReal_t)(fmi2Component, const fmi2ValueReference *, size_t,
                                    const fmi2Real *);
typedef fmi2Status (*fmi2GetReal_t)(fmi2Component, const fmi2ValueReference *, size_t,
                                    fmi2Real *);
typedef fmi2Status (*fmi2DoStep_t)(fmi2Component, fmi2Real, fmi2Real, fmi2Boolean);
typedef fmi2Status (*fmi2GetFMUstate_t)(fmi2Component, fmi2FMUstate *);
typedef fmi2Status (*fmi2SetFMUstate_t)(fmi2Component, fmi2FMUstate);
typedef fmi2Status (*fmi2FreeFMUstate_t)(fmi2Component, fmi2FMUstate *);
typedef fmi2Status (*fmi2SerializedFMUstateSize_t)(fmi2Component, fmi2FMUstate, size_t *);
typedef fmi2Status (*fmi2SerializeFMUstate_t)(fmi2Component, fmi2FMUstate, fmi2Byte *,
                                              size_t);
typedef fmi2Status (*fmi2DeSerializeFMUstate_t)(fmi2Component, const fmi2Byte *, size_t,
                                                fmi2FMUstate *);
typedef fmi2Status (*fmi2SetDebugLogging_t)(fmi2Component, fmi2Boolean, size_t,
                                            const fmi2String *);
typedef fmi2Status (*fmi2Terminate_t)(fmi2Component);
typedef fmi2Status (*fmi2SetInteger_t)(fmi2Component, const fmi2ValueReference *, size_t,
                                       const int *);
typedef fmi2Status (*fmi2Reset_t)(fmi2Component);

int main(int argc, char **argv) {
  if (argc < 9 || (argc - 9) % 2 != 0) {
    fprintf(stderr,
            "usage: %s LIBRARY RESOURCE_URI GUID CYCLES STEPS INPUT_VR OUTPUT_VR VALUE\n",
            argv[0]);
    return 2;
  }
  const char *path = argv[1], *resources = argv[2], *guid = argv[3];
  int cycles = atoi(argv[4]), steps = atoi(argv[5]);
  fmi2ValueReference input = (fmi2ValueReference)atoi(argv[6]);
  fmi2ValueReference output = (fmi2ValueReference)atoi(argv[7]);
  fmi2Real value = atof(argv[8]);
  fmi2CallbackFunctions callbacks = {logger, calloc, free, NULL, NULL};

  for (int cycle = 0; cycle < cycles; cycle++) {
    void *lib = dlopen(path, RTLD_NOW | RTLD_LOCAL);
    if (!lib) {
      fprintf(stderr, "dlopen: %s\n", dlerror());
      return 1;
    }
    LOAD(fmi2Instantiate) LOAD(fmi2FreeInstance) LOAD(fmi2SetupExperiment)
    LOAD(fmi2EnterInitializationMode) LOAD(fmi2ExitInitializationMode) LOAD(fmi2SetReal)
    LOAD(fmi2GetReal) LOAD(fmi2DoStep) LOAD(fmi2GetFMUstate) LOAD(fmi2SetFMUstate)
    LOAD(fmi2FreeFMUstate) LOAD(fmi2SerializedFMUstateSize) LOAD(fmi2SerializeFMUstate)
    LOAD(fmi2DeSerializeFMUstate) LOAD(fmi2SetDebugLogging) LOAD(fmi2Terminate)
    LOAD(fmi2Reset) LOAD(fmi2SetInteger)

    fmi2Component c = fmi2Instantiate("valgrind", 1, guid, resources, &callbacks, 0, 0);
    if (!c) {
      fprintf(stderr, "cycle %d: fmi2Instantiate failed\n", cycle);
      return 1;
    }
    fmi2String events[] = {"logEvents"};
    EXPECT(fmi2SetDebugLogging(c, 1, 1, events), 0);
    EXPECT(fmi2SetupExperiment(c, 0, 0.0, 0.0, 0, 0.0), 0);
    for (int a = 9; a + 1 < argc; a += 2) {
      fmi2ValueReference ivr = (fmi2ValueReference)atoi(argv[a]);
      int ivalue = atoi(argv[a + 1]);
      EXPECT(fmi2SetInteger(c, &ivr, 1, &ivalue), 0);
    }
    EXPECT(fmi2EnterInitializationMode(c), 0);
    EXPECT(fmi2ExitInitializationMode(c), 0);
    fmi2FMUstate saved = NULL;
    double t = 0.0, h = 0.05, out = 0.0;
    for (int k = 0; k < steps; k++) {
      double v = value * (1.0 + 0.01 * k);
      EXPECT(fmi2SetReal(c, &input, 1, &v), 0);
      fmi2Status s = fmi2GetReal(c, &output, 1, &out);
      if (s > 1) {
        fprintf(stderr, "cycle %d: fmi2GetReal returned %d\n", cycle, s);
        failures++;
      }
      s = fmi2DoStep(c, t, h, 1);
      if (s > 1) {
        fprintf(stderr, "cycle %d: fmi2DoStep returned %d\n", cycle, s);
        failures++;
      }
      t = (k + 1) * h;
      if (k == steps / 2) EXPECT(fmi2GetFMUstate(c, &saved), 0);
    }
    /* State: serialize, deserialize intact and corrupted, restore. */
    size_t size = 0;
    EXPECT(fmi2SerializedFMUstateSize(c, saved, &size), 0);
    fmi2Byte *bytes = malloc(size);
    EXPECT(fmi2SerializeFMUstate(c, saved, bytes, size), 0);
    fmi2FMUstate copy = NULL;
    EXPECT(fmi2DeSerializeFMUstate(c, bytes, size, &copy), 0);
    bytes[size / 2] ^= 0x10;
    fmi2FMUstate bad = NULL;
    EXPECT(fmi2DeSerializeFMUstate(c, bytes, size, &bad), 3);
    EXPECT(fmi2SetFMUstate(c, copy), 0);
    free(bytes);
    /* NaN input and a wrong communication point are errors with messages. */
    double nan = 0.0 / 0.0;
    EXPECT(fmi2SetReal(c, &input, 1, &nan), 3);
    EXPECT(fmi2SetFMUstate(c, saved), 0);
    EXPECT(fmi2DoStep(c, t + 1.0, h, 1), 3);
    /* A pointer this library never handed out: freed heap memory. */
    void *foreign = malloc(64);
    free(foreign);
    EXPECT(fmi2DoStep(foreign, 0.0, h, 1), 3);
    EXPECT(fmi2GetReal(foreign, &output, 1, &out), 3);
    fmi2FreeInstance(foreign);
    EXPECT(fmi2Reset(c), 0);
    EXPECT(fmi2FreeFMUstate(c, &copy), 0);
    /* `saved` is freed with the instance. */
    fmi2FreeInstance(c);
    if (dlclose(lib) != 0) {
      fprintf(stderr, "dlclose: %s\n", dlerror());
      return 1;
    }
  }
  printf("cycles %d, messages %ld, failures %d\n", cycles, messages, failures);
  return failures == 0 ? 0 : 1;
}
