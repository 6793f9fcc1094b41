/*
 * A minimal FMI 2.0 co-simulation FMU for the importer's and the master's tests (built
 * as a shared library by twolink-testkit's build.rs with the feature `mock-fmu`; never
 * shipped). Model "integrator": y(t_{k+1}) = y(t_k) + h * u(t_k),
 * plus instrumentation:
 *
 *   vr 0  u            input  Real
 *   vr 1  y            output Real   (the integral)
 *   vr 2  t_seen       output Real   (the last currentCommunicationPoint received)
 *   vr 3  discard_at   parameter Real: fmi2DoStep returns fmi2Discard for a step that
 *                      would end after this time (logged with printf-style arguments)
 *   vr 4  steps        output Integer (number of completed steps)
 *   vr 5  gain         parameter Real: y' = gain * u (default 1)
 *
 * fmi2DoStep checks that the communication point is exactly t0 + n*h, computed in the
 * same floating-point operations the standard's fixed-step master uses, and returns
 * fmi2Error (with a log line) otherwise.
 *
 * The FMI types are spelled out (ABI-identical to fmi2TypesPlatform.h / fmi2FunctionTypes.h).
 */
#include <stdlib.h>
#include <string.h>

typedef void *fmi2Component;
typedef void *fmi2ComponentEnvironment;
typedef unsigned int fmi2ValueReference;
typedef double fmi2Real;
typedef int fmi2Integer;
typedef int fmi2Boolean;
typedef const char *fmi2String;
typedef int fmi2Status;
typedef int fmi2Type;
typedef int fmi2StatusKind;

enum { OK = 0, WARNING = 1, DISCARD = 2, ERROR = 3, FATAL = 4 };

typedef void (*Logger)(fmi2ComponentEnvironment, fmi2String, fmi2Status, fmi2String,
                       fmi2String, ...);
typedef struct {
  Logger logger;
  void *(*allocateMemory)(size_t, size_t);
  void (*freeMemory)(void *);
  void (*stepFinished)(fmi2ComponentEnvironment, fmi2Status);
  fmi2ComponentEnvironment componentEnvironment;
} Callbacks;

typedef struct {
  Callbacks cb;
  char name[64];
  double t0, h, u, y, t_seen, discard_at, gain, last_ok;
  int n, steps;
} Mock;

#define M ((Mock *)c)
#define EXPORT __attribute__((visibility("default")))

EXPORT fmi2Component fmi2Instantiate(fmi2String name, fmi2Type type, fmi2String guid,
                                     fmi2String resources, const Callbacks *cb,
                                     fmi2Boolean visible, fmi2Boolean logging) {
  (void)visible;
  (void)logging;
  (void)resources;
  if (type != 1 || strcmp(guid, "{mock-guid}") != 0) {
    if (cb && cb->logger)
      cb->logger(cb->componentEnvironment, name, ERROR, "logError",
                 "wrong type %d or GUID %s", type, guid);
    return NULL;
  }
  Mock *m = (Mock *)calloc(1, sizeof(Mock));
  m->cb = *cb;
  strncpy(m->name, name, sizeof m->name - 1);
  m->discard_at = 1e300;
  m->gain = 1.0;
  return m;
}

EXPORT void fmi2FreeInstance(fmi2Component c) { free(c); }

EXPORT fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean tol_defined, fmi2Real tol,
                                      fmi2Real start, fmi2Boolean stop_defined, fmi2Real stop) {
  (void)tol_defined;
  (void)tol;
  (void)stop_defined;
  (void)stop;
  M->t0 = start;
  M->last_ok = start;
  return OK;
}

EXPORT fmi2Status fmi2EnterInitializationMode(fmi2Component c) { (void)c; return OK; }
EXPORT fmi2Status fmi2ExitInitializationMode(fmi2Component c) { (void)c; return OK; }
EXPORT fmi2Status fmi2Terminate(fmi2Component c) { (void)c; return OK; }

static double *real_ref(Mock *m, fmi2ValueReference vr) {
  switch (vr) {
  case 0: return &m->u;
  case 1: return &m->y;
  case 2: return &m->t_seen;
  case 3: return &m->discard_at;
  case 5: return &m->gain;
  default: return NULL;
  }
}

EXPORT fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference *vr, size_t n,
                              fmi2Real *v) {
  for (size_t i = 0; i < n; i++) {
    double *p = real_ref(M, vr[i]);
    if (!p) return ERROR;
    v[i] = *p;
  }
  return OK;
}

EXPORT fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference *vr, size_t n,
                              const fmi2Real *v) {
  for (size_t i = 0; i < n; i++) {
    double *p = real_ref(M, vr[i]);
    if (!p || vr[i] == 1 || vr[i] == 2) {
      M->cb.logger(M->cb.componentEnvironment, M->name, ERROR, "logError",
                   "cannot set vr %u", vr[i]);
      return ERROR;
    }
    *p = v[i];
  }
  return OK;
}

EXPORT fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference *vr, size_t n,
                                 fmi2Integer *v) {
  for (size_t i = 0; i < n; i++) {
    if (vr[i] != 4) return ERROR;
    v[i] = M->steps;
  }
  return OK;
}

EXPORT fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference *vr, size_t n,
                                 const fmi2Integer *v) {
  (void)c; (void)vr; (void)n; (void)v;
  return ERROR;
}
EXPORT fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference *vr, size_t n,
                                 const fmi2Boolean *v) {
  (void)c; (void)vr; (void)n; (void)v;
  return ERROR;
}
EXPORT fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference *vr, size_t n,
                                const fmi2String *v) {
  (void)c; (void)vr; (void)n; (void)v;
  return ERROR;
}

EXPORT fmi2Status fmi2DoStep(fmi2Component c, fmi2Real t, fmi2Real h, fmi2Boolean no_set) {
  (void)no_set;
  if (M->n == 0) M->h = h;
  double expected = M->t0 + (double)M->n * M->h;
  if (t != expected || h != M->h) {
    M->cb.logger(M->cb.componentEnvironment, M->name, ERROR, "logError",
                 "communication point %.17g (h %.17g), expected %.17g (h %.17g)", t, h,
                 expected, M->h);
    return ERROR;
  }
  M->t_seen = t;
  if (t + h > M->discard_at) {
    M->cb.logger(M->cb.componentEnvironment, M->name, DISCARD, "logStatusDiscard",
                 "discarding the step from t = %g: it would pass discard_at = %g", t,
                 M->discard_at);
    return DISCARD;
  }
  M->y += h * M->gain * M->u;
  M->n += 1;
  M->steps += 1;
  M->last_ok = M->t0 + (double)M->n * M->h;
  return OK;
}

EXPORT fmi2Status fmi2GetRealStatus(fmi2Component c, fmi2StatusKind kind, fmi2Real *v) {
  if (kind != 2) return DISCARD;
  *v = M->last_ok;
  return OK;
}
