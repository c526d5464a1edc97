/* The FMI logger both test hosts give their FMUs: every message at or above
 * HOST_LOG_LEVEL to stderr, "[instance] status N: text". The message is a printf format
 * (FMI 2.0 section 2.1.5), so it is formatted with the arguments that follow it. */
#ifndef HOST_LOGGER_H
#define HOST_LOGGER_H

#include <stdarg.h>
#include <stdio.h>

#include "fmi2Functions.h"

#ifndef HOST_LOG_LEVEL
#define HOST_LOG_LEVEL fmi2OK
#endif

static void logger(fmi2ComponentEnvironment env, fmi2String name, fmi2Status status, fmi2String category,
                   fmi2String message, ...) {
    (void)env, (void)category;
    if (status < HOST_LOG_LEVEL) return;
    va_list args;
    va_start(args, message);
    fprintf(stderr, "[%s] status %d: ", name, (int)status);
    vfprintf(stderr, message, args);
    fprintf(stderr, "\n");
    va_end(args);
}

#endif
