/*
 * C side of the co-simulation master's FMI 2.0 callbacks.
 *
 * fmi2CallbackLogger is C-variadic; stable Rust cannot define such a function. This shim
 * formats the message (printf semantics, as the FMI 2.0 standard specifies for the
 * logger) and hands the finished, NUL-terminated string to the Rust function
 * `twolink_fmi_import_log_message`, passing the componentEnvironment through untouched so
 * that every instance collects its own messages (no global state).
 *
 * The FMI types are spelled out here (they are plain C types in fmi2TypesPlatform.h) so
 * that the shim does not depend on a header search path.
 */
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>

typedef void *fmi2ComponentEnvironment;
typedef const char *fmi2String;
typedef int fmi2Status; /* an enum in the header: int-sized on every supported ABI */

extern void twolink_fmi_import_log_message(fmi2ComponentEnvironment env,
                                      fmi2String instance_name, fmi2Status status,
                                      fmi2String category, fmi2String message);

void twolink_fmi_import_logger(fmi2ComponentEnvironment env, fmi2String instance_name,
                          fmi2Status status, fmi2String category, fmi2String message,
                          ...) {
  char stack_buffer[1024];
  char *buffer = stack_buffer;
  va_list args;
  int needed;

  if (message == NULL) {
    twolink_fmi_import_log_message(env, instance_name, status, category, "(null message)");
    return;
  }
  va_start(args, message);
  needed = vsnprintf(stack_buffer, sizeof stack_buffer, message, args);
  va_end(args);
  if (needed < 0) {
    /* An encoding error in the format: pass the raw format string on. */
    twolink_fmi_import_log_message(env, instance_name, status, category, message);
    return;
  }
  if ((size_t)needed >= sizeof stack_buffer) {
    buffer = (char *)malloc((size_t)needed + 1);
    if (buffer == NULL) {
      twolink_fmi_import_log_message(env, instance_name, status, category,
                                "(log message too long to allocate)");
      return;
    }
    va_start(args, message);
    vsnprintf(buffer, (size_t)needed + 1, message, args);
    va_end(args);
  }
  twolink_fmi_import_log_message(env, instance_name, status, category, buffer);
  if (buffer != stack_buffer) {
    free(buffer);
  }
}

/* fmi2CallbackAllocateMemory / fmi2CallbackFreeMemory: the C library's calloc and free. */
void *twolink_fmi_import_calloc(size_t n, size_t size) { return calloc(n, size); }
void twolink_fmi_import_free(void *p) { free(p); }
