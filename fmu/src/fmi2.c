/* Generic FMI 2.0 layer: state machine, argument checks, logging,
 * fixed-step RK4 co-simulation, model exchange, FMU states and their
 * serialization, directional derivatives. It knows a model only through
 * fmi_model.h. Every entry point checks its arguments before it changes
 * anything: a rejected call leaves the instance as it was.
 *
 * Conventions: an entry point starts with enter() (instance, phase and
 * interface). The check_* helpers return fmi2OK or an fmi2Error they have
 * already reported; enter() and checked_state() return NULL instead; a
 * rejection in place reads `return error(in, "%s: ...", fn, ...)`. */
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
#define SETUP (Instantiated | InitializationMode) /* fixed parameters may be set */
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
    char *name; /* stored right after the struct, in the same allocation */
    fmi2CallbackFunctions cb;
    int logging_on;
} Instance;

static const char *const CATEGORIES[] = {"logStatusError", "logStatusWarning", "logAll"};
#define N_CATEGORIES (sizeof CATEGORIES / sizeof CATEGORIES[0])

/* ---- logging and checks -------------------------------------------------- */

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

/* Reports an error of the instance (always, whatever the debug logging) and
 * returns fmi2Error. Messages start with the name of the entry point. */
static fmi2Status error(const Instance *in, const char *fmt, ...)
{
    va_list ap;
    va_start(ap, fmt);
    vlog(&in->cb, in->name, fmi2Error, fmt, ap);
    va_end(ap);
    return fmi2Error;
}

static fmi2Status null_arg(const Instance *in, const char *fn, const char *arg)
{
    return error(in, "%s: argument %s is NULL", fn, arg);
}

static fmi2Status unknown_vr(const Instance *in, fmi2ValueReference vr, const char *fn)
{
    return error(in, "%s: unknown value reference %u", fn, vr);
}

static fmi2Status check_finite(const Instance *in, double value, const char *what, const char *fn)
{
    return isfinite(value) ? fmi2OK : error(in, "%s: %s = %g is not finite", fn, what, value);
}

/* The arrays of a Get/Set call: they may be NULL only when nvr is 0. */
static fmi2Status check_vr_args(const Instance *in, const fmi2ValueReference vr[], size_t nvr,
                                const void *value, const char *fn)
{
    if (nvr > 0 && vr == NULL) return null_arg(in, fn, "vr");
    if (nvr > 0 && value == NULL) return null_arg(in, fn, "value");
    return fmi2OK;
}

/* A state vector argument of the model-exchange functions. */
static fmi2Status check_nx(const Instance *in, size_t nx, const void *x, const char *arg,
                           const char *fn)
{
    if (nx != MODEL_NX)
        return error(in, "%s: nx = %zu, the model has %d continuous states", fn, nx, MODEL_NX);
    return x != NULL ? fmi2OK : null_arg(in, fn, arg);
}

static const char *text(const char *s) { return s != NULL ? s : "(null)"; }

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
        error(in, "%s: only available for %s", fn,
              type == fmi2CoSimulation ? "co-simulation" : "model exchange");
        return NULL;
    }
    if (!(in->s.phase & allowed)) {
        error(in, "%s: not allowed in %s", fn, phase_name(in->s.phase));
        return NULL;
    }
    return in;
}

/* An entry point that only moves the instance from a phase in `from` to `to`. */
static fmi2Status change_phase(fmi2Component c, int from, int type, Phase to, const char *fn)
{
    Instance *in = enter(c, from, type, fn);
    if (in == NULL) return fmi2Error;
    in->s.phase = to;
    return fmi2OK;
}

/* ---- creation, destruction, logging -------------------------------------- */

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }

static int is_file_uri(const char *s)
{
    const char *file = "file:";
    for (int i = 0; file[i] != '\0'; i++) {
        char ch = s[i];
        if (ch >= 'A' && ch <= 'Z') ch = (char)(ch - 'A' + 'a');
        if (ch != file[i]) return 0;
    }
    return 1;
}

static void reset(Instance *in)
{
    model_set_start_values(&in->s.data);
    in->s.time = 0.0;
    in->s.phase = Instantiated;
}

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation,
                              const fmi2CallbackFunctions *functions, fmi2Boolean visible,
                              fmi2Boolean loggingOn)
{
    const char *fn = "fmi2Instantiate";
    const char *name = text(instanceName);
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
                text(fmuGUID), INSTANTIATION_TOKEN);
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
    const size_t name_size = strlen(instanceName) + 1;
    Instance *in = (Instance *)functions->allocateMemory(1, sizeof *in + name_size);
    if (in == NULL) {
        log_raw(functions, name, fmi2Fatal, "%s: out of memory", fn);
        return NULL;
    }
    memset(in, 0, sizeof *in);
    in->name = (char *)(in + 1);
    memcpy(in->name, instanceName, name_size);
    in->type = fmuType;
    in->cb = *functions;
    in->logging_on = loggingOn ? 1 : 0;
    reset(in);
    if (in->logging_on)
        log_raw(functions, in->name, fmi2OK, "%s: %s instance created", fn,
                fmuType == fmi2CoSimulation ? "co-simulation" : "model-exchange");
    return in;
}

void fmi2FreeInstance(fmi2Component c)
{
    Instance *in = (Instance *)c;
    if (in != NULL) in->cb.freeMemory(in); /* the name goes with it */
}

static int is_category(const char *s)
{
    for (size_t k = 0; k < N_CATEGORIES && s != NULL; k++)
        if (strcmp(s, CATEGORIES[k]) == 0) return 1;
    return 0;
}

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean loggingOn, size_t nCategories,
                               const fmi2String categories[])
{
    const char *fn = "fmi2SetDebugLogging";
    Instance *in = enter(c, ANY_PHASE, ANY_TYPE, fn);
    if (in == NULL) return fmi2Error;
    if (nCategories > 0 && categories == NULL) return null_arg(in, fn, "categories");
    for (size_t i = 0; i < nCategories; i++)
        if (!is_category(categories[i]))
            return error(in, "%s: unknown log category \"%s\"", fn, text(categories[i]));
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
    if (in == NULL || check_finite(in, startTime, "startTime", fn) != fmi2OK) return fmi2Error;
    if (stopTimeDefined && !(stopTime >= startTime))
        return error(in, "%s: stopTime = %g is before startTime = %g", fn, stopTime, startTime);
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
    return change_phase(c, RUNNING, ANY_TYPE, Terminated, "fmi2Terminate");
}

fmi2Status fmi2Reset(fmi2Component c)
{
    Instance *in = enter(c, ANY_PHASE, ANY_TYPE, "fmi2Reset");
    if (in == NULL) return fmi2Error;
    reset(in);
    return fmi2OK;
}

/* ---- variables ----------------------------------------------------------- */

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                       fmi2Real value[])
{
    const char *fn = "fmi2GetReal";
    Instance *in = enter(c, READABLE, ANY_TYPE, fn);
    if (in == NULL || check_vr_args(in, vr, nvr, value, fn) != fmi2OK) return fmi2Error;
    for (size_t i = 0; i < nvr; i++)
        if (model_kind(vr[i]) == KIND_UNKNOWN) return unknown_vr(in, vr[i], fn);
    for (size_t i = 0; i < nvr; i++) value[i] = model_get_real(&in->s.data, vr[i]);
    return fmi2OK;
}

/* Whether `vr` may be set to `value` now. */
static fmi2Status check_set_real(const Instance *in, fmi2ValueReference vr, double value,
                                 const char *fn)
{
    const VariableKind kind = model_kind(vr);
    const char *name = model_name(vr);
    const char *reason;
    if (kind == KIND_UNKNOWN) return unknown_vr(in, vr, fn);
    if (kind == KIND_OUTPUT || kind == KIND_LOCAL)
        return error(in, "%s: %s (value reference %u) is not settable: it is %s", fn, name, vr,
                     kind == KIND_OUTPUT ? "an output" : "a computed variable");
    if (kind == KIND_PARAMETER && !(in->s.phase & SETUP))
        return error(in, "%s: cannot set fixed parameter %s = %g in %s", fn, name, value,
                     phase_name(in->s.phase));
    if (check_finite(in, value, name, fn) != fmi2OK) return fmi2Error;
    if ((reason = model_check_real(vr, value)) != NULL)
        return error(in, "%s: %s = %g %s", fn, name, value, reason);
    return fmi2OK;
}

fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                       const fmi2Real value[])
{
    const char *fn = "fmi2SetReal";
    Instance *in = enter(c, SETUP | RUNNING, ANY_TYPE, fn);
    if (in == NULL || check_vr_args(in, vr, nvr, value, fn) != fmi2OK) return fmi2Error;
    if (nvr == 0) return fmi2OK;
    for (size_t i = 0; i < nvr; i++) /* check everything, then change */
        if (check_set_real(in, vr[i], value[i], fn) != fmi2OK) return fmi2Error;
    for (size_t i = 0; i < nvr; i++) model_set_real(&in->s.data, vr[i], value[i]);
    if (in->s.phase & SETUP) model_initialize(&in->s.data);
    return fmi2OK;
}

/* This model has no Integer, Boolean or String variables. */
static fmi2Status no_variables(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                               const void *value, const char *fn)
{
    Instance *in = enter(c, ANY_PHASE, ANY_TYPE, fn);
    if (in == NULL || check_vr_args(in, vr, nvr, value, fn) != fmi2OK) return fmi2Error;
    return nvr == 0 ? fmi2OK : unknown_vr(in, vr[0], fn);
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

/* Serialized layout, native byte order: magic, type and phase (unsigned
 * int each), the N_VARIABLES reals, time. */
#define SERIAL_MAGIC "QCOPTER1"
enum {
    SERIAL_HEADER = 8,
    SERIAL_DATA = SERIAL_HEADER + 2 * sizeof(unsigned int),
    SERIAL_TIME = SERIAL_DATA + sizeof(double) * N_VARIABLES,
    SERIAL_SIZE = SERIAL_TIME + sizeof(double)
};

static FmuState *checked_state(const Instance *in, fmi2FMUstate state, const char *fn)
{
    FmuState *st = (FmuState *)state;
    if (st == NULL) {
        error(in, "%s: FMU state is NULL", fn);
        return NULL;
    }
    if (st->magic != STATE_MAGIC || st->type != (int)in->type) {
        error(in, "%s: not an FMU state of this model and interface", fn);
        return NULL;
    }
    return st;
}

/* Stores `s` in *FMUstate: in the state already there (checked), else in a
 * new one. */
static fmi2Status store_state(const Instance *in, fmi2FMUstate *FMUstate, const Snapshot *s,
                              const char *fn)
{
    FmuState *st = (FmuState *)*FMUstate;
    if (st == NULL) {
        st = (FmuState *)in->cb.allocateMemory(1, sizeof *st);
        if (st == NULL) return error(in, "%s: out of memory", fn);
        st->magic = STATE_MAGIC;
        st->type = (int)in->type;
    } else if (checked_state(in, st, fn) == NULL) {
        return fmi2Error;
    }
    st->s = *s;
    *FMUstate = st;
    return fmi2OK;
}

fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *FMUstate)
{
    const char *fn = "fmi2GetFMUstate";
    Instance *in = enter(c, ANY_PHASE, ANY_TYPE, fn);
    if (in == NULL) return fmi2Error;
    if (FMUstate == NULL) return null_arg(in, fn, "FMUstate");
    return store_state(in, FMUstate, &in->s, fn);
}

fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate FMUstate)
{
    const char *fn = "fmi2SetFMUstate";
    Instance *in = enter(c, ANY_PHASE, ANY_TYPE, fn);
    if (in == NULL) return fmi2Error;
    const FmuState *st = checked_state(in, FMUstate, fn);
    if (st == NULL) return fmi2Error;
    in->s = st->s;
    return fmi2OK;
}

fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *FMUstate)
{
    const char *fn = "fmi2FreeFMUstate";
    Instance *in = enter(c, ANY_PHASE, ANY_TYPE, fn);
    if (in == NULL) return fmi2Error;
    if (FMUstate == NULL) return null_arg(in, fn, "FMUstate");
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
    if (size == NULL) return null_arg(in, fn, "size");
    if (checked_state(in, FMUstate, fn) == NULL) return fmi2Error;
    *size = SERIAL_SIZE;
    return fmi2OK;
}

fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate FMUstate, fmi2Byte serializedState[],
                                 size_t size)
{
    const char *fn = "fmi2SerializeFMUstate";
    Instance *in = enter(c, ANY_PHASE, ANY_TYPE, fn);
    if (in == NULL) return fmi2Error;
    if (serializedState == NULL) return null_arg(in, fn, "serializedState");
    const FmuState *st = checked_state(in, FMUstate, fn);
    if (st == NULL) return fmi2Error;
    if (size < SERIAL_SIZE)
        return error(in, "%s: size = %zu is smaller than the %d bytes needed", fn, size,
                     SERIAL_SIZE);
    const unsigned int header[2] = {(unsigned int)st->type, (unsigned int)st->s.phase};
    memcpy(serializedState, SERIAL_MAGIC, SERIAL_HEADER);
    memcpy(serializedState + SERIAL_HEADER, header, sizeof header);
    memcpy(serializedState + SERIAL_DATA, st->s.data.r, sizeof st->s.data.r);
    memcpy(serializedState + SERIAL_TIME, &st->s.time, sizeof st->s.time);
    return fmi2OK;
}

/* The snapshot in serialized bytes, if they are a valid state of this
 * instance's interface. */
static fmi2Status decode_state(const Instance *in, const fmi2Byte bytes[], size_t size,
                               Snapshot *s, const char *fn)
{
    unsigned int header[2];
    if (size != SERIAL_SIZE || memcmp(bytes, SERIAL_MAGIC, SERIAL_HEADER) != 0)
        return error(in, "%s: not a serialized state of this model (size %zu)", fn, size);
    memcpy(header, bytes + SERIAL_HEADER, sizeof header);
    memcpy(s->data.r, bytes + SERIAL_DATA, sizeof s->data.r);
    memcpy(&s->time, bytes + SERIAL_TIME, sizeof s->time);
    s->phase = (int)header[1];
    if (header[0] != (unsigned int)in->type)
        return error(in, "%s: serialized state is of the other interface type", fn);
    if ((header[1] & (header[1] - 1)) != 0 || !(header[1] & (unsigned int)ANY_PHASE))
        return error(in, "%s: serialized state has an invalid phase %u", fn, header[1]);
    if (!isfinite(s->time))
        return error(in, "%s: serialized time = %g is not finite", fn, s->time);
    for (unsigned int vr = 0; vr < N_VARIABLES; vr++) {
        const double v = s->data.r[vr];
        if (!isfinite(v) || model_check_real(vr, v) != NULL)
            return error(in, "%s: serialized %s = %g is invalid", fn, model_name(vr), v);
    }
    return fmi2OK;
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte serializedState[], size_t size,
                                   fmi2FMUstate *FMUstate)
{
    const char *fn = "fmi2DeSerializeFMUstate";
    Instance *in = enter(c, ANY_PHASE, ANY_TYPE, fn);
    Snapshot s;
    if (in == NULL) return fmi2Error;
    if (serializedState == NULL) return null_arg(in, fn, "serializedState");
    if (FMUstate == NULL) return null_arg(in, fn, "FMUstate");
    if (decode_state(in, serializedState, size, &s, fn) != fmi2OK) return fmi2Error;
    return store_state(in, FMUstate, &s, fn);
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
    if (nUnknown > 0 && vUnknown_ref == NULL) return null_arg(in, fn, "vUnknown_ref");
    if (nUnknown > 0 && dvUnknown == NULL) return null_arg(in, fn, "dvUnknown");
    if (nKnown > 0 && vKnown_ref == NULL) return null_arg(in, fn, "vKnown_ref");
    if (nKnown > 0 && dvKnown == NULL) return null_arg(in, fn, "dvKnown");
    for (size_t i = 0; i < nUnknown; i++)
        if (model_jacobian_row(vUnknown_ref[i]) < 0)
            return error(in, "%s: value reference %u (%s) is not an output or derivative", fn,
                         vUnknown_ref[i], model_name(vUnknown_ref[i]));
    for (size_t j = 0; j < nKnown; j++) {
        if (model_jacobian_col(vKnown_ref[j]) < 0)
            return error(in, "%s: value reference %u (%s) is not a state or input", fn,
                         vKnown_ref[j], model_name(vKnown_ref[j]));
        if (!isfinite(dvKnown[j]))
            return error(in, "%s: dvKnown[%zu] = %g is not finite", fn, j, dvKnown[j]);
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
    if (!isfinite(h) || h <= 0.0)
        return error(in, "%s: communicationStepSize = %g must be finite and > 0", fn, h);
    if (!isfinite(t0) || fabs(t0 - in->s.time) > 1e-9 * fmax(1.0, fabs(in->s.time)))
        return error(in, "%s: currentCommunicationPoint = %.17g is not the time of the "
                     "instance, %.17g", fn, t0, in->s.time);
    const double h_internal = model_substep(&in->s.data);
    const double ratio = ceil(h / h_internal - 1e-9);
    if (!(ratio <= MAX_SUBSTEPS))
        return error(in, "%s: communicationStepSize = %g needs more than %g substeps of "
                     "h_internal = %g", fn, h, MAX_SUBSTEPS, h_internal);
    const long n = ratio < 1.0 ? 1 : (long)ratio;
    const double dt = h / (double)n;
    double x[MODEL_NX];
    model_get_states(&in->s.data, x);
    for (long k = 0; k < n; k++) {
        rk4(&in->s.data, x, dt);
        if (!all_finite(x, MODEL_NX))
            return error(in, "%s: the state became non-finite at t = %.17g; the step "
                         "from t = %.17g was rejected", fn, t0 + (double)(k + 1) * dt, t0);
    }
    model_set_states(&in->s.data, x);
    in->s.time = t0 + h;
    return fmi2OK;
}

fmi2Status fmi2CancelStep(fmi2Component c)
{
    Instance *in = enter(c, StepComplete, fmi2CoSimulation, "fmi2CancelStep");
    if (in == NULL) return fmi2Error;
    return error(in, "fmi2CancelStep: steps are synchronous, nothing to cancel");
}

/* Input and output derivatives: accepted only for no variables. */
static fmi2Status no_derivatives(fmi2Component c, size_t nvr, const char *why, const char *fn)
{
    Instance *in = enter(c, ANY_PHASE, fmi2CoSimulation, fn);
    if (in == NULL) return fmi2Error;
    return nvr == 0 ? fmi2OK : error(in, "%s: %s", fn, why);
}

fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                       const fmi2Integer order[], const fmi2Real value[])
{
    (void)vr;
    (void)order;
    (void)value;
    return no_derivatives(c, nvr, "inputs are held over a step (canInterpolateInputs is false)",
                          "fmi2SetRealInputDerivatives");
}

fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[],
                                        size_t nvr, const fmi2Integer order[], fmi2Real value[])
{
    (void)vr;
    (void)order;
    (void)value;
    return no_derivatives(c, nvr, "not provided (maxOutputDerivativeOrder is 0)",
                          "fmi2GetRealOutputDerivatives");
}

/* Steps are synchronous: only the doStep status and the last successful
 * time are provided. The instance if the status kind is `provided` and may
 * be written to `value`, else NULL (reported). */
static Instance *enter_status(fmi2Component c, const void *value, int provided, const char *fn)
{
    Instance *in = enter(c, ANY_PHASE, fmi2CoSimulation, fn);
    if (in == NULL) return NULL;
    if (value == NULL) {
        null_arg(in, fn, "value");
        return NULL;
    }
    if (!provided) {
        error(in, "%s: this status kind is not provided", fn);
        return NULL;
    }
    return in;
}

fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *value)
{
    if (enter_status(c, value, s == fmi2DoStepStatus, "fmi2GetStatus") == NULL) return fmi2Error;
    *value = fmi2OK; /* the last step has completed */
    return fmi2OK;
}

fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *value)
{
    const Instance *in = enter_status(c, value, s == fmi2LastSuccessfulTime, "fmi2GetRealStatus");
    if (in == NULL) return fmi2Error;
    *value = in->s.time;
    return fmi2OK;
}

/* No status kind of these types is provided: the calls report and fail. */
fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer *value)
{
    (void)s;
    enter_status(c, value, 0, "fmi2GetIntegerStatus");
    return fmi2Error;
}

fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *value)
{
    (void)s;
    enter_status(c, value, 0, "fmi2GetBooleanStatus");
    return fmi2Error;
}

fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *value)
{
    (void)s;
    enter_status(c, value, 0, "fmi2GetStringStatus");
    return fmi2Error;
}

/* ---- model exchange ------------------------------------------------------ */

fmi2Status fmi2EnterEventMode(fmi2Component c)
{
    return change_phase(c, EventMode | ContinuousTimeMode, fmi2ModelExchange, EventMode,
                        "fmi2EnterEventMode");
}

fmi2Status fmi2NewDiscreteStates(fmi2Component c, fmi2EventInfo *eventInfo)
{
    const char *fn = "fmi2NewDiscreteStates";
    Instance *in = enter(c, EventMode, fmi2ModelExchange, fn);
    if (in == NULL) return fmi2Error;
    if (eventInfo == NULL) return null_arg(in, fn, "eventInfo");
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
    return change_phase(c, EventMode, fmi2ModelExchange, ContinuousTimeMode,
                        "fmi2EnterContinuousTimeMode");
}

fmi2Status fmi2CompletedIntegratorStep(fmi2Component c, fmi2Boolean noSetFMUStatePriorToCurrentPoint,
                                       fmi2Boolean *enterEventMode, fmi2Boolean *terminateSimulation)
{
    const char *fn = "fmi2CompletedIntegratorStep";
    Instance *in = enter(c, ContinuousTimeMode, fmi2ModelExchange, fn);
    (void)noSetFMUStatePriorToCurrentPoint;
    if (in == NULL) return fmi2Error;
    if (enterEventMode == NULL) return null_arg(in, fn, "enterEventMode");
    if (terminateSimulation == NULL) return null_arg(in, fn, "terminateSimulation");
    *enterEventMode = fmi2False;
    *terminateSimulation = fmi2False;
    return fmi2OK;
}

fmi2Status fmi2SetTime(fmi2Component c, fmi2Real time)
{
    const char *fn = "fmi2SetTime";
    Instance *in = enter(c, SETUP | EventMode | ContinuousTimeMode, fmi2ModelExchange, fn);
    if (in == NULL || check_finite(in, time, "time", fn) != fmi2OK) return fmi2Error;
    in->s.time = time;
    return fmi2OK;
}

fmi2Status fmi2SetContinuousStates(fmi2Component c, const fmi2Real x[], size_t nx)
{
    const char *fn = "fmi2SetContinuousStates";
    Instance *in = enter(c, EventMode | ContinuousTimeMode, fmi2ModelExchange, fn);
    if (in == NULL || check_nx(in, nx, x, "x", fn) != fmi2OK) return fmi2Error;
    for (size_t i = 0; i < nx; i++)
        if (!isfinite(x[i]))
            return error(in, "%s: %s = %g is not finite (t = %.17g)", fn,
                         model_name((unsigned int)i), x[i], in->s.time);
    model_set_states(&in->s.data, x);
    return fmi2OK;
}

fmi2Status fmi2GetDerivatives(fmi2Component c, fmi2Real derivatives[], size_t nx)
{
    const char *fn = "fmi2GetDerivatives";
    Instance *in = enter(c, READABLE, fmi2ModelExchange, fn);
    double x[MODEL_NX], dx[MODEL_NX];
    if (in == NULL || check_nx(in, nx, derivatives, "derivatives", fn) != fmi2OK)
        return fmi2Error;
    model_get_states(&in->s.data, x);
    model_derivatives(&in->s.data, x, dx);
    if (!all_finite(dx, MODEL_NX))
        return error(in, "%s: the derivatives are not finite at t = %.17g", fn, in->s.time);
    memcpy(derivatives, dx, sizeof dx);
    return fmi2OK;
}

fmi2Status fmi2GetEventIndicators(fmi2Component c, fmi2Real eventIndicators[], size_t ni)
{
    const char *fn = "fmi2GetEventIndicators";
    Instance *in = enter(c, READABLE, fmi2ModelExchange, fn);
    (void)eventIndicators;
    if (in == NULL) return fmi2Error;
    if (ni != 0) return error(in, "%s: ni = %zu, the model has no event indicators", fn, ni);
    return fmi2OK;
}

fmi2Status fmi2GetContinuousStates(fmi2Component c, fmi2Real x[], size_t nx)
{
    const char *fn = "fmi2GetContinuousStates";
    Instance *in = enter(c, READABLE, fmi2ModelExchange, fn);
    if (in == NULL || check_nx(in, nx, x, "x", fn) != fmi2OK) return fmi2Error;
    model_get_states(&in->s.data, x);
    return fmi2OK;
}

fmi2Status fmi2GetNominalsOfContinuousStates(fmi2Component c, fmi2Real x_nominal[], size_t nx)
{
    const char *fn = "fmi2GetNominalsOfContinuousStates";
    Instance *in = enter(c, ANY_PHASE, fmi2ModelExchange, fn);
    if (in == NULL || check_nx(in, nx, x_nominal, "x_nominal", fn) != fmi2OK) return fmi2Error;
    for (size_t i = 0; i < nx; i++) x_nominal[i] = model_state_nominal(i);
    return fmi2OK;
}
