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
 *   vr 6  terminate_at parameter Real (FMI 3.0): fmi3DoStep sets terminateSimulation
 *                      for the step that reaches this time
 *   vr 7  early_at     parameter Real (FMI 3.0): fmi3DoStep returns early at this time
 *                      (earlyReturn, lastSuccessfulTime = early_at) for a step past it
 *
 * fmi2DoStep checks that the communication point is exactly t0 + n*h, computed in the
 * same floating-point operations the standard's fixed-step master uses, and returns
 * fmi2Error (with a log line) otherwise.
 *
 * The same binary is an FMI 3.0 Co-Simulation FMU too (the fmi3* functions below, on
 * the same instance type): the FMI 3.0 importer's tests run it with a description of
 * the same variables in FMI 3.0 (Float64, Int32).
 *
 * The FMI types are spelled out (ABI-identical to fmi2TypesPlatform.h / fmi2FunctionTypes.h
 * and fmi3PlatformTypes.h / fmi3FunctionTypes.h).
 */
#include <stdarg.h>
#include <stdbool.h>
#include <stdio.h>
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

typedef void (*Logger3)(void *env, int status, const char *category, const char *message);

typedef struct {
  Callbacks cb;
  Logger3 log3;
  void *env3;
  char name[64];
  double t0, h, u, y, t_seen, discard_at, gain, last_ok, terminate_at, early_at;
  int n, steps;
} Mock;

#define M ((Mock *)c)

/* The experiment's start (both versions' initialisation). */
static void start_experiment(Mock *m, double start) {
  m->t0 = start;
  m->last_ok = start;
}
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
  m->terminate_at = 1e300;
  m->early_at = 1e300;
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
  start_experiment(M, start);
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
  case 6: return &m->terminate_at;
  case 7: return &m->early_at;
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

/* ---- FMI 3.0 ---------------------------------------------------------------------- */

static void log3(Mock *m, int status, const char *fmt, ...) {
  char text[256];
  va_list ap;
  va_start(ap, fmt);
  vsnprintf(text, sizeof text, fmt, ap);
  va_end(ap);
  if (m->log3) m->log3(m->env3, status, status == OK ? "logEvents" : "logStatusError", text);
}

EXPORT void *fmi3InstantiateCoSimulation(const char *name, const char *token,
                                         const char *resources, bool visible, bool logging,
                                         bool event_mode, bool early_return_allowed,
                                         const unsigned int *required, size_t n_required,
                                         void *env, Logger3 logger, void *intermediate) {
  (void)visible;
  (void)logging;
  (void)required;
  (void)n_required;
  (void)intermediate;
  Mock probe = {0};
  probe.log3 = logger;
  probe.env3 = env;
  /* FMI 3.0 passes the resources folder as a path with a trailing separator. */
  size_t len = resources ? strlen(resources) : 0;
  if (strcmp(token, "{mock-guid}") != 0 || len == 0 || strncmp(resources, "file:", 5) == 0 ||
      resources[len - 1] != '/' || event_mode || early_return_allowed) {
    log3(&probe, ERROR, "token %s, resources %s, eventModeUsed %d, earlyReturnAllowed %d",
         token, resources ? resources : "NULL", event_mode, early_return_allowed);
    return NULL;
  }
  Mock *m = (Mock *)calloc(1, sizeof(Mock));
  m->log3 = logger;
  m->env3 = env;
  strncpy(m->name, name, sizeof m->name - 1);
  m->discard_at = 1e300;
  m->terminate_at = 1e300;
  m->early_at = 1e300;
  m->gain = 1.0;
  return m;
}

EXPORT void fmi3FreeInstance(void *c) { free(c); }

EXPORT int fmi3EnterInitializationMode(void *c, bool tol_defined, double tol, double start,
                                       bool stop_defined, double stop) {
  (void)tol_defined;
  (void)tol;
  (void)stop_defined;
  (void)stop;
  start_experiment(M, start);
  return OK;
}

EXPORT int fmi3ExitInitializationMode(void *c) { (void)c; return OK; }
EXPORT int fmi3Terminate(void *c) { (void)c; return OK; }

EXPORT int fmi3GetFloat64(void *c, const unsigned int *vr, size_t n, double *v, size_t nv) {
  if (nv != n) {
    log3(M, ERROR, "nValues %zu for %zu scalars", nv, n);
    return ERROR;
  }
  for (size_t i = 0; i < n; i++) {
    double *p = real_ref(M, vr[i]);
    if (!p) return ERROR;
    v[i] = *p;
  }
  return OK;
}

EXPORT int fmi3SetFloat64(void *c, const unsigned int *vr, size_t n, const double *v,
                          size_t nv) {
  if (nv != n) {
    log3(M, ERROR, "nValues %zu for %zu scalars", nv, n);
    return ERROR;
  }
  for (size_t i = 0; i < n; i++) {
    double *p = real_ref(M, vr[i]);
    if (!p || vr[i] == 1 || vr[i] == 2) {
      log3(M, ERROR, "cannot set vr %u", vr[i]);
      return ERROR;
    }
    *p = v[i];
  }
  return OK;
}

EXPORT int fmi3GetInt32(void *c, const unsigned int *vr, size_t n, int *v, size_t nv) {
  if (nv != n) return ERROR;
  for (size_t i = 0; i < n; i++) {
    if (vr[i] != 4) return ERROR;
    v[i] = M->steps;
  }
  return OK;
}

#define REFUSE(name, type)                                                              \
  EXPORT int name(void *c, const unsigned int *vr, size_t n, type v, size_t nv) {       \
    (void)vr; (void)n; (void)v; (void)nv;                                               \
    log3(M, ERROR, #name " is not supported");                                          \
    return ERROR;                                                                       \
  }
REFUSE(fmi3SetInt32, const int *)
REFUSE(fmi3GetInt64, long long *)
REFUSE(fmi3SetInt64, const long long *)
REFUSE(fmi3SetBoolean, const bool *)
REFUSE(fmi3SetString, const char *const *)

EXPORT int fmi3DoStep(void *c, double t, double h, bool no_set, bool *event_handling_needed,
                      bool *terminate, bool *early_return, double *last_successful) {
  (void)no_set;
  *event_handling_needed = false;
  *terminate = false;
  *early_return = false;
  *last_successful = t;
  if (M->n == 0) M->h = h;
  double expected = M->t0 + (double)M->n * M->h;
  if (t != expected || h != M->h) {
    log3(M, ERROR, "communication point %.17g (h %.17g), expected %.17g (h %.17g)", t, h,
         expected, M->h);
    return ERROR;
  }
  M->t_seen = t;
  if (t + h > M->discard_at) {
    log3(M, DISCARD, "discarding the step from t = %g: it would pass discard_at = %g", t,
         M->discard_at);
    return DISCARD;
  }
  if (t + h > M->early_at) {
    M->y += (M->early_at - t) * M->gain * M->u;
    *early_return = true;
    *last_successful = M->early_at;
    return OK;
  }
  M->y += h * M->gain * M->u;
  M->n += 1;
  M->steps += 1;
  M->last_ok = M->t0 + (double)M->n * M->h;
  *last_successful = M->last_ok;
  if (M->last_ok >= M->terminate_at) {
    log3(M, OK, "reached terminate_at = %g: the simulation should end", M->terminate_at);
    *terminate = true;
  }
  return OK;
}
