/* Generic FMI 2.0 layer: state machine, argument checks, logging,
 * fixed-step RK4 co-simulation, model exchange, FMU states and their
 * serialization, directional derivatives. It knows a model only through
 * fmi_model.h. Every entry point checks its arguments before it changes
 * anything: a rejected call leaves the instance as it was. */
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <string.h>

#include "fmi2Functions.h"
#include "fmi_model.h"

typedef enum {
    Instantiated = 1 << 0,
    InitializationMode = 1 << 1,
    StepComplete = 1 << 2,       /* co-simulation */
    EventMode = 1 << 3,          /* model exchange */
    ContinuousTimeMode = 1 << 4, /* model exchange */
    Terminated = 1 << 5
} Phase;

#define ANY_PHASE (Instantiated | InitializationMode | StepComplete | EventMode | \
                   ContinuousTimeMode | Terminated)
#define RUNNING (StepComplete | EventMode | ContinuousTimeMode)
#define READABLE (InitializationMode | RUNNING | Terminated)
#define ANY_TYPE (-1)

/* What an FMU state captures: everything that evolves. */
typedef struct {
    ModelData data;
    double time;
    int phase;
} Snapshot;

#define STATE_MAGIC 0x51434f50u /* "QCOP" */
#define MAX_SUBSTEPS 100000000.0

typedef struct {
    unsigned int magic;
    int type;
    Snapshot s;
} FmuState;

typedef struct {
    Snapshot s;
    fmi2Type type;
    char *name;
    fmi2CallbackFunctions cb;
    int logging_on;
} Instance;

static const char *const CATEGORIES[] = {"logStatusError", "logStatusWarning", "logAll"};
#define N_CATEGORIES (sizeof CATEGORIES / sizeof CATEGORIES[0])

/* ---- logging ------------------------------------------------------------ */

static void vlog(const fmi2CallbackFunctions *cb, const char *name, fmi2Status status,
                 const char *fmt, va_list ap)
{
    char msg[512], escaped[1024];
    size_t j = 0;
    vsnprintf(msg, sizeof msg, fmt, ap);
    /* The logger takes a printf format: escape '%' in the finished text. */
    for (size_t i = 0; msg[i] != '\0' && j + 2 < sizeof escaped; i++) {
        if (msg[i] == '%') escaped[j++] = '%';
        escaped[j++] = msg[i];
    }
    escaped[j] = '\0';
    const char *category = status == fmi2OK ? "logAll"
                         : status == fmi2Warning ? "logStatusWarning" : "logStatusError";
    cb->logger(cb->componentEnvironment, name, status, category, escaped);
}

static void log_raw(const fmi2CallbackFunctions *cb, const char *name, fmi2Status status,
                    const char *fmt, ...)
{
    va_list ap;
    va_start(ap, fmt);
    vlog(cb, name, status, fmt, ap);
    va_end(ap);
}

/* Errors and warnings are always reported; fmi2OK messages only with
 * debug logging on. */
static void log_msg(const Instance *in, fmi2Status status, const char *fmt, ...)
{
    va_list ap;
    if (in->cb.logger == NULL || (status == fmi2OK && !in->logging_on)) return;
    va_start(ap, fmt);
    vlog(&in->cb, in->name, status, fmt, ap);
    va_end(ap);
}

static const char *phase_name(int phase)
{
    switch (phase) {
    case Instantiated: return "instantiated";
    case InitializationMode: return "initialization mode";
    case StepComplete: return "step complete";
    case EventMode: return "event mode";
    case ContinuousTimeMode: return "continuous-time mode";
    case Terminated: return "terminated";
    default: return "unknown";
    }
}

/* The instance if `c` may call `fn` now, else NULL (reported). */
static Instance *enter(fmi2Component c, int allowed, int type, const char *fn)
{
    Instance *in = (Instance *)c;
    if (in == NULL) return NULL;
    if (type != ANY_TYPE && (int)in->type != type) {
        log_msg(in, fmi2Error, "%s: only available for %s", fn,
                type == fmi2CoSimulation ? "co-simulation" : "model exchange");
        return NULL;
    }
    if (!(in->s.phase & allowed)) {
        log_msg(in, fmi2Error, "%s: not allowed in %s", fn, phase_name(in->s.phase));
        return NULL;
    }
    return in;
}

#define NULL_ARG(in, fn, arg) \
    (log_msg((in), fmi2Error, "%s: argument %s is NULL", (fn), (arg)), fmi2Error)

/* ---- creation, destruction, logging -------------------------------------- */

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }

static int is_file_uri(const char *s)
{
    const char *file = "file:";
    for (int i = 0; i < 5; i++) {
        char ch = s[i];
        if (ch >= 'A' && ch <= 'Z') ch = (char)(ch - 'A' + 'a');
        if (ch != file[i]) return 0;
    }
    return 1;
}

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation,
                              const fmi2CallbackFunctions *functions, fmi2Boolean visible,
                              fmi2Boolean loggingOn)
{
    const char *fn = "fmi2Instantiate";
    const char *name = instanceName != NULL ? instanceName : "(null)";
    (void)visible;
    if (functions == NULL || functions->logger == NULL) return NULL; /* no way to report */
    if (functions->allocateMemory == NULL || functions->freeMemory == NULL) {
        log_raw(functions, name, fmi2Error, "%s: allocateMemory and freeMemory are required", fn);
        return NULL;
    }
    if (instanceName == NULL || instanceName[0] == '\0') {
        log_raw(functions, name, fmi2Error, "%s: instanceName must be a non-empty string", fn);
        return NULL;
    }
    if (fmuType != fmi2ModelExchange && fmuType != fmi2CoSimulation) {
        log_raw(functions, name, fmi2Error, "%s: fmuType = %d is not a valid fmi2Type", fn,
                (int)fmuType);
        return NULL;
    }
    if (fmuGUID == NULL || strcmp(fmuGUID, INSTANTIATION_TOKEN) != 0) {
        log_raw(functions, name, fmi2Error, "%s: fmuGUID = \"%s\" does not match %s", fn,
                fmuGUID != NULL ? fmuGUID : "(null)", INSTANTIATION_TOKEN);
        return NULL;
    }
    /* The model needs no resources; an absent location is fine, a location
     * that is not a file URI is a wrong one. */
    if (fmuResourceLocation != NULL && fmuResourceLocation[0] != '\0' &&
        !is_file_uri(fmuResourceLocation)) {
        log_raw(functions, name, fmi2Error,
                "%s: fmuResourceLocation = \"%s\" is not a file: URI", fn, fmuResourceLocation);
        return NULL;
    }
    Instance *in = (Instance *)functions->allocateMemory(1, sizeof *in);
    char *copy = (char *)functions->allocateMemory(strlen(instanceName) + 1, 1);
    if (in == NULL || copy == NULL) {
        if (in != NULL) functions->freeMemory(in);
        if (copy != NULL) functions->freeMemory(copy);
        log_raw(functions, name, fmi2Fatal, "%s: out of memory", fn);
        return NULL;
    }
    memset(in, 0, sizeof *in);
    strcpy(copy, instanceName);
    in->name = copy;
    in->type = fmuType;
    in->cb = *functions;
    in->logging_on = loggingOn ? 1 : 0;
    model_set_start_values(&in->s.data);
    in->s.time = 0.0;
    in->s.phase = Instantiated;
    log_msg(in, fmi2OK, "%s: %s instance created", fn,
            fmuType == fmi2CoSimulation ? "co-simulation" : "model-exchange");
    return in;
}

void fmi2FreeInstance(fmi2Component c)
{
    Instance *in = (Instance *)c;
    if (in == NULL) return;
    fmi2CallbackFreeMemory release = in->cb.freeMemory;
    release(in->name);
    release(in);
}

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean loggingOn, size_t nCategories,
                               const fmi2String categories[])
{
    const char *fn = "fmi2SetDebugLogging";
    Instance *in = enter(c, ANY_PHASE, ANY_TYPE, fn);
    if (in == NULL) return fmi2Error;
    if (nCategories > 0 && categories == NULL) return NULL_ARG(in, fn, "categories");
    for (size_t i = 0; i < nCategories; i++) {
        int known = 0;
        for (size_t k = 0; k < N_CATEGORIES && categories[i] != NULL; k++)
            if (strcmp(categories[i], CATEGORIES[k]) == 0) known = 1;
        if (!known) {
            log_msg(in, fmi2Error, "%s: unknown log category \"%s\"", fn,
                    categories[i] != NULL ? categories[i] : "(null)");
            return fmi2Error;
        }
    }
    in->logging_on = loggingOn ? 1 : 0;
    return fmi2OK;
}

/* ---- initialization ------------------------------------------------------ */

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean toleranceDefined, fmi2Real tolerance,
                               fmi2Real startTime, fmi2Boolean stopTimeDefined,
                               fmi2Real stopTime)
{
    const char *fn = "fmi2SetupExperiment";
    Instance *in = enter(c, Instantiated, ANY_TYPE, fn);
    (void)toleranceDefined;
    (void)tolerance;
    if (in == NULL) return fmi2Error;
    if (!isfinite(startTime)) {
        log_msg(in, fmi2Error, "%s: startTime = %g is not finite", fn, startTime);
        return fmi2Error;
    }
    if (stopTimeDefined && !(stopTime >= startTime)) {
        log_msg(in, fmi2Error, "%s: stopTime = %g is before startTime = %g", fn, stopTime,
                startTime);
        return fmi2Error;
    }
    in->s.time = startTime;
    return fmi2OK;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c)
{
    Instance *in = enter(c, Instantiated, ANY_TYPE, "fmi2EnterInitializationMode");
    if (in == NULL) return fmi2Error;
    model_initialize(&in->s.data);
    in->s.phase = InitializationMode;
    return fmi2OK;
}

fmi2Status fmi2ExitInitializationMode(fmi2Component c)
{
    Instance *in = enter(c, InitializationMode, ANY_TYPE, "fmi2ExitInitializationMode");
    if (in == NULL) return fmi2Error;
    in->s.phase = in->type == fmi2CoSimulation ? StepComplete : EventMode;
    return fmi2OK;
}

fmi2Status fmi2Terminate(fmi2Component c)
{
    Instance *in = enter(c, RUNNING, ANY_TYPE, "fmi2Terminate");
    if (in == NULL) return fmi2Error;
    in->s.phase = Terminated;
    return fmi2OK;
}

fmi2Status fmi2Reset(fmi2Component c)
{
    Instance *in = enter(c, ANY_PHASE, ANY_TYPE, "fmi2Reset");
    if (in == NULL) return fmi2Error;
    model_set_start_values(&in->s.data);
    in->s.time = 0.0;
    in->s.phase = Instantiated;
    return fmi2OK;
}

/* ---- variables ----------------------------------------------------------- */

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                       fmi2Real value[])
{
    const char *fn = "fmi2GetReal";
    Instance *in = enter(c, READABLE, ANY_TYPE, fn);
    if (in == NULL) return fmi2Error;
    if (nvr == 0) return fmi2OK;
    if (vr == NULL) return NULL_ARG(in, fn, "vr");
    if (value == NULL) return NULL_ARG(in, fn, "value");
    for (size_t i = 0; i < nvr; i++) {
        if (model_kind(vr[i]) == KIND_UNKNOWN) {
            log_msg(in, fmi2Error, "%s: unknown value reference %u", fn, vr[i]);
            return fmi2Error;
        }
    }
    for (size_t i = 0; i < nvr; i++) value[i] = model_get_real(&in->s.data, vr[i]);
    return fmi2OK;
}

fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                       const fmi2Real value[])
{
    const char *fn = "fmi2SetReal";
    Instance *in = enter(c, Instantiated | InitializationMode | RUNNING, ANY_TYPE, fn);
    if (in == NULL) return fmi2Error;
    if (nvr == 0) return fmi2OK;
    if (vr == NULL) return NULL_ARG(in, fn, "vr");
    if (value == NULL) return NULL_ARG(in, fn, "value");
    const int before_init = in->s.phase & (Instantiated | InitializationMode);
    for (size_t i = 0; i < nvr; i++) { /* check everything, then change */
        const VariableKind kind = model_kind(vr[i]);
        const char *name = model_name(vr[i]);
        const char *reason;
        if (kind == KIND_UNKNOWN) {
            log_msg(in, fmi2Error, "%s: unknown value reference %u", fn, vr[i]);
            return fmi2Error;
        }
        if (kind == KIND_OUTPUT || kind == KIND_LOCAL) {
            log_msg(in, fmi2Error, "%s: %s (value reference %u) is not settable: it is %s", fn,
                    name, vr[i], kind == KIND_OUTPUT ? "an output" : "a computed variable");
            return fmi2Error;
        }
        if (kind == KIND_PARAMETER && !before_init) {
            log_msg(in, fmi2Error, "%s: cannot set fixed parameter %s = %g in %s", fn, name,
                    value[i], phase_name(in->s.phase));
            return fmi2Error;
        }
        if (!isfinite(value[i])) {
            log_msg(in, fmi2Error, "%s: %s = %g is not finite", fn, name, value[i]);
            return fmi2Error;
        }
        if ((reason = model_check_real(vr[i], value[i])) != NULL) {
            log_msg(in, fmi2Error, "%s: %s = %g %s", fn, name, value[i], reason);
            return fmi2Error;
        }
    }
    for (size_t i = 0; i < nvr; i++) model_set_real(&in->s.data, vr[i], value[i]);
    if (before_init) model_initialize(&in->s.data);
    return fmi2OK;
}

/* This model has no Integer, Boolean or String variables. */
static fmi2Status no_variables(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                               const void *values, const char *fn)
{
    Instance *in = enter(c, ANY_PHASE, ANY_TYPE, fn);
    if (in == NULL) return fmi2Error;
    if (nvr == 0) return fmi2OK;
    if (vr == NULL) return NULL_ARG(in, fn, "vr");
    if (values == NULL) return NULL_ARG(in, fn, "value");
    log_msg(in, fmi2Error, "%s: unknown value reference %u", fn, vr[0]);
    return fmi2Error;
}

fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          fmi2Integer value[])
{ return no_variables(c, vr, nvr, value, "fmi2GetInteger"); }
fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          fmi2Boolean value[])
{ return no_variables(c, vr, nvr, value, "fmi2GetBoolean"); }
fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                         fmi2String value[])
{ return no_variables(c, vr, nvr, value, "fmi2GetString"); }
fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          const fmi2Integer value[])
{ return no_variables(c, vr, nvr, value, "fmi2SetInteger"); }
fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          const fmi2Boolean value[])
{ return no_variables(c, vr, nvr, value, "fmi2SetBoolean"); }
fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                         const fmi2String value[])
{ return no_variables(c, vr, nvr, value, "fmi2SetString"); }

/* ---- FMU states ---------------------------------------------------------- */

#define SERIAL_MAGIC "QCOPTER1"
#define SERIAL_SIZE (8 + 2 * 4 + 8 * (N_VARIABLES + 1))

static FmuState *checked_state(Instance *in, fmi2FMUstate state, const char *fn)
{
    FmuState *st = (FmuState *)state;
    if (st == NULL) {
        log_msg(in, fmi2Error, "%s: FMU state is NULL", fn);
        return NULL;
    }
    if (st->magic != STATE_MAGIC || st->type != (int)in->type) {
        log_msg(in, fmi2Error, "%s: not an FMU state of this model and interface", fn);
        return NULL;
    }
    return st;
}

fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *FMUstate)
{
    const char *fn = "fmi2GetFMUstate";
    Instance *in = enter(c, ANY_PHASE, ANY_TYPE, fn);
    if (in == NULL) return fmi2Error;
    if (FMUstate == NULL) return NULL_ARG(in, fn, "FMUstate");
    FmuState *st = (FmuState *)*FMUstate;
    if (st != NULL) {
        if (checked_state(in, st, fn) == NULL) return fmi2Error;
    } else {
        st = (FmuState *)in->cb.allocateMemory(1, sizeof *st);
        if (st == NULL) {
            log_msg(in, fmi2Error, "%s: out of memory", fn);
            return fmi2Error;
        }
        memset(st, 0, sizeof *st);
        st->magic = STATE_MAGIC;
        st->type = (int)in->type;
    }
    st->s = in->s;
    *FMUstate = st;
    return fmi2OK;
}

fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate FMUstate)
{
    const char *fn = "fmi2SetFMUstate";
    Instance *in = enter(c, ANY_PHASE, ANY_TYPE, fn);
    if (in == NULL) return fmi2Error;
    FmuState *st = checked_state(in, FMUstate, fn);
    if (st == NULL) return fmi2Error;
    in->s = st->s;
    return fmi2OK;
}

fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *FMUstate)
{
    const char *fn = "fmi2FreeFMUstate";
    Instance *in = enter(c, ANY_PHASE, ANY_TYPE, fn);
    if (in == NULL) return fmi2Error;
    if (FMUstate == NULL) return NULL_ARG(in, fn, "FMUstate");
    if (*FMUstate == NULL) return fmi2OK;
    FmuState *st = checked_state(in, *FMUstate, fn);
    if (st == NULL) return fmi2Error;
    st->magic = 0;
    in->cb.freeMemory(st);
    *FMUstate = NULL;
    return fmi2OK;
}

fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate FMUstate, size_t *size)
{
    const char *fn = "fmi2SerializedFMUstateSize";
    Instance *in = enter(c, ANY_PHASE, ANY_TYPE, fn);
    if (in == NULL) return fmi2Error;
    if (size == NULL) return NULL_ARG(in, fn, "size");
    if (checked_state(in, FMUstate, fn) == NULL) return fmi2Error;
    *size = SERIAL_SIZE;
    return fmi2OK;
}

/* Layout: magic, type (uint32), phase (uint32), the N_VARIABLES reals,
 * time; native byte order. */
fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate FMUstate, fmi2Byte serializedState[],
                                 size_t size)
{
    const char *fn = "fmi2SerializeFMUstate";
    Instance *in = enter(c, ANY_PHASE, ANY_TYPE, fn);
    if (in == NULL) return fmi2Error;
    if (serializedState == NULL) return NULL_ARG(in, fn, "serializedState");
    const FmuState *st = checked_state(in, FMUstate, fn);
    if (st == NULL) return fmi2Error;
    if (size < SERIAL_SIZE) {
        log_msg(in, fmi2Error, "%s: size = %zu is smaller than the %d bytes needed", fn, size,
                SERIAL_SIZE);
        return fmi2Error;
    }
    const unsigned int header[2] = {(unsigned int)st->type, (unsigned int)st->s.phase};
    char *p = serializedState;
    memcpy(p, SERIAL_MAGIC, 8);
    memcpy(p + 8, header, sizeof header);
    memcpy(p + 16, st->s.data.r, 8 * N_VARIABLES);
    memcpy(p + 16 + 8 * N_VARIABLES, &st->s.time, 8);
    return fmi2OK;
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte serializedState[], size_t size,
                                   fmi2FMUstate *FMUstate)
{
    const char *fn = "fmi2DeSerializeFMUstate";
    Instance *in = enter(c, ANY_PHASE, ANY_TYPE, fn);
    if (in == NULL) return fmi2Error;
    if (serializedState == NULL) return NULL_ARG(in, fn, "serializedState");
    if (FMUstate == NULL) return NULL_ARG(in, fn, "FMUstate");
    if (size != SERIAL_SIZE || memcmp(serializedState, SERIAL_MAGIC, 8) != 0) {
        log_msg(in, fmi2Error, "%s: not a serialized state of this model (size %zu)", fn, size);
        return fmi2Error;
    }
    unsigned int header[2];
    Snapshot s;
    memcpy(header, serializedState + 8, sizeof header);
    memcpy(s.data.r, serializedState + 16, 8 * N_VARIABLES);
    memcpy(&s.time, serializedState + 16 + 8 * N_VARIABLES, 8);
    s.phase = (int)header[1];
    if (header[0] != (unsigned int)in->type) {
        log_msg(in, fmi2Error, "%s: serialized state is of the other interface type", fn);
        return fmi2Error;
    }
    if (header[1] == 0 || (header[1] & (header[1] - 1)) != 0 ||
        !(header[1] & (unsigned int)ANY_PHASE)) {
        log_msg(in, fmi2Error, "%s: serialized state has an invalid phase %u", fn, header[1]);
        return fmi2Error;
    }
    if (!isfinite(s.time)) {
        log_msg(in, fmi2Error, "%s: serialized time = %g is not finite", fn, s.time);
        return fmi2Error;
    }
    for (unsigned int vr = 0; vr < N_VARIABLES; vr++) {
        const char *reason = model_check_real(vr, s.data.r[vr]);
        if (!isfinite(s.data.r[vr]) || reason != NULL) {
            log_msg(in, fmi2Error, "%s: serialized %s = %g is invalid", fn, model_name(vr),
                    s.data.r[vr]);
            return fmi2Error;
        }
    }
    FmuState *st = (FmuState *)*FMUstate;
    if (st != NULL) {
        if (checked_state(in, st, fn) == NULL) return fmi2Error;
    } else {
        st = (FmuState *)in->cb.allocateMemory(1, sizeof *st);
        if (st == NULL) {
            log_msg(in, fmi2Error, "%s: out of memory", fn);
            return fmi2Error;
        }
        memset(st, 0, sizeof *st);
        st->magic = STATE_MAGIC;
        st->type = (int)in->type;
    }
    st->s = s;
    *FMUstate = st;
    return fmi2OK;
}

/* ---- directional derivatives -------------------------------------------- */

fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference vUnknown_ref[],
                                        size_t nUnknown, const fmi2ValueReference vKnown_ref[],
                                        size_t nKnown, const fmi2Real dvKnown[],
                                        fmi2Real dvUnknown[])
{
    const char *fn = "fmi2GetDirectionalDerivative";
    Instance *in = enter(c, READABLE, ANY_TYPE, fn);
    double J[MODEL_JAC_ROWS * MODEL_JAC_COLS];
    if (in == NULL) return fmi2Error;
    if (nUnknown > 0 && vUnknown_ref == NULL) return NULL_ARG(in, fn, "vUnknown_ref");
    if (nUnknown > 0 && dvUnknown == NULL) return NULL_ARG(in, fn, "dvUnknown");
    if (nKnown > 0 && vKnown_ref == NULL) return NULL_ARG(in, fn, "vKnown_ref");
    if (nKnown > 0 && dvKnown == NULL) return NULL_ARG(in, fn, "dvKnown");
    for (size_t i = 0; i < nUnknown; i++) {
        if (model_jacobian_row(vUnknown_ref[i]) < 0) {
            log_msg(in, fmi2Error, "%s: value reference %u (%s) is not an output or derivative",
                    fn, vUnknown_ref[i], model_name(vUnknown_ref[i]));
            return fmi2Error;
        }
    }
    for (size_t j = 0; j < nKnown; j++) {
        if (model_jacobian_col(vKnown_ref[j]) < 0) {
            log_msg(in, fmi2Error, "%s: value reference %u (%s) is not a state or input", fn,
                    vKnown_ref[j], model_name(vKnown_ref[j]));
            return fmi2Error;
        }
        if (!isfinite(dvKnown[j])) {
            log_msg(in, fmi2Error, "%s: dvKnown[%zu] = %g is not finite", fn, j, dvKnown[j]);
            return fmi2Error;
        }
    }
    model_jacobian(&in->s.data, J);
    for (size_t i = 0; i < nUnknown; i++) {
        const int row = model_jacobian_row(vUnknown_ref[i]);
        double sum = 0.0;
        for (size_t j = 0; j < nKnown; j++)
            sum += J[row * MODEL_JAC_COLS + model_jacobian_col(vKnown_ref[j])] * dvKnown[j];
        dvUnknown[i] = sum;
    }
    return fmi2OK;
}

/* ---- co-simulation ------------------------------------------------------- */

static int all_finite(const double *v, size_t n)
{
    for (size_t i = 0; i < n; i++)
        if (!isfinite(v[i])) return 0;
    return 1;
}

/* One classical Runge-Kutta step of size dt, inputs held. */
static void rk4(const ModelData *d, double x[], double dt)
{
    double k1[MODEL_NX], k2[MODEL_NX], k3[MODEL_NX], k4[MODEL_NX], tmp[MODEL_NX];
    model_derivatives(d, x, k1);
    for (int i = 0; i < MODEL_NX; i++) tmp[i] = x[i] + 0.5 * dt * k1[i];
    model_derivatives(d, tmp, k2);
    for (int i = 0; i < MODEL_NX; i++) tmp[i] = x[i] + 0.5 * dt * k2[i];
    model_derivatives(d, tmp, k3);
    for (int i = 0; i < MODEL_NX; i++) tmp[i] = x[i] + dt * k3[i];
    model_derivatives(d, tmp, k4);
    for (int i = 0; i < MODEL_NX; i++)
        x[i] += dt / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
}

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real currentCommunicationPoint,
                      fmi2Real communicationStepSize, fmi2Boolean noSetFMUStatePriorToCurrentPoint)
{
    const char *fn = "fmi2DoStep";
    Instance *in = enter(c, StepComplete, fmi2CoSimulation, fn);
    const double t0 = currentCommunicationPoint, h = communicationStepSize;
    (void)noSetFMUStatePriorToCurrentPoint;
    if (in == NULL) return fmi2Error;
    if (!isfinite(h) || h <= 0.0) {
        log_msg(in, fmi2Error, "%s: communicationStepSize = %g must be finite and > 0", fn, h);
        return fmi2Error;
    }
    if (!isfinite(t0) || fabs(t0 - in->s.time) > 1e-9 * fmax(1.0, fabs(in->s.time))) {
        log_msg(in, fmi2Error, "%s: currentCommunicationPoint = %.17g is not the time of the "
                "instance, %.17g", fn, t0, in->s.time);
        return fmi2Error;
    }
    const double ratio = ceil(h / model_substep(&in->s.data) - 1e-9);
    if (!(ratio <= MAX_SUBSTEPS)) {
        log_msg(in, fmi2Error, "%s: communicationStepSize = %g needs more than %g substeps of "
                "h_internal = %g", fn, h, MAX_SUBSTEPS, model_substep(&in->s.data));
        return fmi2Error;
    }
    const long n = ratio < 1.0 ? 1 : (long)ratio;
    const double dt = h / (double)n;
    double x[MODEL_NX];
    model_get_states(&in->s.data, x);
    for (long k = 0; k < n; k++) {
        rk4(&in->s.data, x, dt);
        if (!all_finite(x, MODEL_NX)) {
            log_msg(in, fmi2Error, "%s: the state became non-finite at t = %.17g; the step "
                    "from t = %.17g was rejected", fn, t0 + (double)(k + 1) * dt, t0);
            return fmi2Error;
        }
    }
    model_set_states(&in->s.data, x);
    in->s.time = t0 + h;
    return fmi2OK;
}

fmi2Status fmi2CancelStep(fmi2Component c)
{
    Instance *in = enter(c, StepComplete, fmi2CoSimulation, "fmi2CancelStep");
    if (in == NULL) return fmi2Error;
    log_msg(in, fmi2Error, "fmi2CancelStep: steps are synchronous, nothing to cancel");
    return fmi2Error;
}

fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                       const fmi2Integer order[], const fmi2Real value[])
{
    Instance *in = enter(c, ANY_PHASE, fmi2CoSimulation, "fmi2SetRealInputDerivatives");
    (void)vr;
    (void)order;
    (void)value;
    if (in == NULL) return fmi2Error;
    if (nvr == 0) return fmi2OK;
    log_msg(in, fmi2Error, "fmi2SetRealInputDerivatives: inputs are held over a step "
            "(canInterpolateInputs is false)");
    return fmi2Error;
}

fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[],
                                        size_t nvr, const fmi2Integer order[], fmi2Real value[])
{
    Instance *in = enter(c, ANY_PHASE, fmi2CoSimulation, "fmi2GetRealOutputDerivatives");
    (void)vr;
    (void)order;
    (void)value;
    if (in == NULL) return fmi2Error;
    if (nvr == 0) return fmi2OK;
    log_msg(in, fmi2Error, "fmi2GetRealOutputDerivatives: not provided "
            "(maxOutputDerivativeOrder is 0)");
    return fmi2Error;
}

/* Steps are synchronous: only the doStep status and the last successful
 * time are meaningful. */
static fmi2Status no_status(Instance *in, const void *value, const char *fn)
{
    if (in == NULL) return fmi2Error;
    if (value == NULL) return NULL_ARG(in, fn, "value");
    log_msg(in, fmi2Error, "%s: this status kind is not provided", fn);
    return fmi2Error;
}

fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *value)
{
    Instance *in = enter(c, ANY_PHASE, fmi2CoSimulation, "fmi2GetStatus");
    if (in != NULL && value != NULL && s == fmi2DoStepStatus) {
        *value = fmi2OK; /* the last step has completed */
        return fmi2OK;
    }
    return no_status(in, value, "fmi2GetStatus");
}

fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *value)
{
    Instance *in = enter(c, ANY_PHASE, fmi2CoSimulation, "fmi2GetRealStatus");
    if (in != NULL && value != NULL && s == fmi2LastSuccessfulTime) {
        *value = in->s.time;
        return fmi2OK;
    }
    return no_status(in, value, "fmi2GetRealStatus");
}

fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer *value)
{
    (void)s;
    return no_status(enter(c, ANY_PHASE, fmi2CoSimulation, "fmi2GetIntegerStatus"), value,
                     "fmi2GetIntegerStatus");
}

fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *value)
{
    (void)s;
    return no_status(enter(c, ANY_PHASE, fmi2CoSimulation, "fmi2GetBooleanStatus"), value,
                     "fmi2GetBooleanStatus");
}

fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *value)
{
    (void)s;
    return no_status(enter(c, ANY_PHASE, fmi2CoSimulation, "fmi2GetStringStatus"), value,
                     "fmi2GetStringStatus");
}

/* ---- model exchange ------------------------------------------------------ */

fmi2Status fmi2EnterEventMode(fmi2Component c)
{
    Instance *in = enter(c, EventMode | ContinuousTimeMode, fmi2ModelExchange,
                         "fmi2EnterEventMode");
    if (in == NULL) return fmi2Error;
    in->s.phase = EventMode;
    return fmi2OK;
}

fmi2Status fmi2NewDiscreteStates(fmi2Component c, fmi2EventInfo *eventInfo)
{
    const char *fn = "fmi2NewDiscreteStates";
    Instance *in = enter(c, EventMode, fmi2ModelExchange, fn);
    if (in == NULL) return fmi2Error;
    if (eventInfo == NULL) return NULL_ARG(in, fn, "eventInfo");
    eventInfo->newDiscreteStatesNeeded = fmi2False;
    eventInfo->terminateSimulation = fmi2False;
    eventInfo->nominalsOfContinuousStatesChanged = fmi2False;
    eventInfo->valuesOfContinuousStatesChanged = fmi2False;
    eventInfo->nextEventTimeDefined = fmi2False;
    eventInfo->nextEventTime = 0.0;
    return fmi2OK;
}

fmi2Status fmi2EnterContinuousTimeMode(fmi2Component c)
{
    Instance *in = enter(c, EventMode, fmi2ModelExchange, "fmi2EnterContinuousTimeMode");
    if (in == NULL) return fmi2Error;
    in->s.phase = ContinuousTimeMode;
    return fmi2OK;
}

fmi2Status fmi2CompletedIntegratorStep(fmi2Component c, fmi2Boolean noSetFMUStatePriorToCurrentPoint,
                                       fmi2Boolean *enterEventMode, fmi2Boolean *terminateSimulation)
{
    const char *fn = "fmi2CompletedIntegratorStep";
    Instance *in = enter(c, ContinuousTimeMode, fmi2ModelExchange, fn);
    (void)noSetFMUStatePriorToCurrentPoint;
    if (in == NULL) return fmi2Error;
    if (enterEventMode == NULL) return NULL_ARG(in, fn, "enterEventMode");
    if (terminateSimulation == NULL) return NULL_ARG(in, fn, "terminateSimulation");
    *enterEventMode = fmi2False;
    *terminateSimulation = fmi2False;
    return fmi2OK;
}

fmi2Status fmi2SetTime(fmi2Component c, fmi2Real time)
{
    const char *fn = "fmi2SetTime";
    Instance *in = enter(c, Instantiated | InitializationMode | EventMode | ContinuousTimeMode,
                         fmi2ModelExchange, fn);
    if (in == NULL) return fmi2Error;
    if (!isfinite(time)) {
        log_msg(in, fmi2Error, "%s: time = %g is not finite", fn, time);
        return fmi2Error;
    }
    in->s.time = time;
    return fmi2OK;
}

static int check_nx(Instance *in, size_t nx, const char *fn)
{
    if (nx != MODEL_NX) {
        log_msg(in, fmi2Error, "%s: nx = %zu, the model has %d continuous states", fn, nx,
                MODEL_NX);
        return 0;
    }
    return 1;
}

fmi2Status fmi2SetContinuousStates(fmi2Component c, const fmi2Real x[], size_t nx)
{
    const char *fn = "fmi2SetContinuousStates";
    Instance *in = enter(c, EventMode | ContinuousTimeMode, fmi2ModelExchange, fn);
    if (in == NULL) return fmi2Error;
    if (!check_nx(in, nx, fn)) return fmi2Error;
    if (x == NULL) return NULL_ARG(in, fn, "x");
    for (size_t i = 0; i < nx; i++) {
        if (!isfinite(x[i])) {
            log_msg(in, fmi2Error, "%s: %s = %g is not finite (t = %.17g)", fn,
                    model_name((unsigned int)i), x[i], in->s.time);
            return fmi2Error;
        }
    }
    model_set_states(&in->s.data, x);
    return fmi2OK;
}

fmi2Status fmi2GetDerivatives(fmi2Component c, fmi2Real derivatives[], size_t nx)
{
    const char *fn = "fmi2GetDerivatives";
    Instance *in = enter(c, READABLE, fmi2ModelExchange, fn);
    double x[MODEL_NX], dx[MODEL_NX];
    if (in == NULL) return fmi2Error;
    if (!check_nx(in, nx, fn)) return fmi2Error;
    if (derivatives == NULL) return NULL_ARG(in, fn, "derivatives");
    model_get_states(&in->s.data, x);
    model_derivatives(&in->s.data, x, dx);
    if (!all_finite(dx, MODEL_NX)) {
        log_msg(in, fmi2Error, "%s: the derivatives are not finite at t = %.17g", fn,
                in->s.time);
        return fmi2Error;
    }
    memcpy(derivatives, dx, sizeof dx);
    return fmi2OK;
}

fmi2Status fmi2GetEventIndicators(fmi2Component c, fmi2Real eventIndicators[], size_t ni)
{
    const char *fn = "fmi2GetEventIndicators";
    Instance *in = enter(c, READABLE, fmi2ModelExchange, fn);
    (void)eventIndicators;
    if (in == NULL) return fmi2Error;
    if (ni != 0) {
        log_msg(in, fmi2Error, "%s: ni = %zu, the model has no event indicators", fn, ni);
        return fmi2Error;
    }
    return fmi2OK;
}

fmi2Status fmi2GetContinuousStates(fmi2Component c, fmi2Real x[], size_t nx)
{
    const char *fn = "fmi2GetContinuousStates";
    Instance *in = enter(c, READABLE, fmi2ModelExchange, fn);
    if (in == NULL) return fmi2Error;
    if (!check_nx(in, nx, fn)) return fmi2Error;
    if (x == NULL) return NULL_ARG(in, fn, "x");
    model_get_states(&in->s.data, x);
    return fmi2OK;
}

fmi2Status fmi2GetNominalsOfContinuousStates(fmi2Component c, fmi2Real x_nominal[], size_t nx)
{
    const char *fn = "fmi2GetNominalsOfContinuousStates";
    Instance *in = enter(c, ANY_PHASE, fmi2ModelExchange, fn);
    if (in == NULL) return fmi2Error;
    if (!check_nx(in, nx, fn)) return fmi2Error;
    if (x_nominal == NULL) return NULL_ARG(in, fn, "x_nominal");
    for (size_t i = 0; i < nx; i++) x_nominal[i] = model_state_nominal(i);
    return fmi2OK;
}
