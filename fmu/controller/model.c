/* A controller FMU's model: the generated law (qc.h) sampled
 * every QC_PERIOD seconds. The inputs are held between samples; the
 * outputs are those of the last sample, 0 before the first. Nothing here
 * knows about FMI.
 *
 * A source law (qc.h defines QC_SOURCE and QC_START_TIME: the scenario FMU)
 * has outputs that are its values at the communication point they are read
 * at: it is sampled at QC_START_TIME during initialization (again whenever
 * an input is set then), and the n-th sample of the run, in a doStep, is
 * taken at QC_START_TIME + n QC_PERIOD, the end of its period (the master's
 * time t0 + k h, counted, not summed).
 *
 * A law whose qc.h defines QC_TICKS = N > 1 accepts communication steps of
 * QC_PERIOD / N (a tick): the layer calls model_sample once a tick, and the
 * law is sampled only at every N-th, so it still samples every QC_PERIOD.
 * A controller samples in the first tick of each period (its inputs at the
 * period's start), a source law in the last one (its outputs, from the end
 * of that tick on, are its values at the next period's start). */
#include <math.h>
#include <stdio.h>

#include "fmi_model.h"

#ifndef QC_TICKS
#define QC_TICKS 1
#endif
#if QC_TICKS < 1
#error "QC_TICKS must be a whole number >= 1"
#endif

/* vr is an input (a source law may have none) */
static int is_input(unsigned int vr)
{
#if QC_N_INPUTS > 0
    return vr < QC_N_INPUTS;
#else
    (void)vr;
    return 0;
#endif
}

VariableKind model_kind(unsigned int vr)
{
    if (is_input(vr)) return KIND_INPUT;
    if (vr < N_VARIABLES) return KIND_OUTPUT;
    return KIND_UNKNOWN;
}

const char *model_name(unsigned int vr)
{
    if (is_input(vr)) return qc_input_names[vr];
    if (vr < N_VARIABLES) return qc_output_names[vr - QC_N_INPUTS];
    return "?";
}

void model_set_start_values(ModelData *d)
{
    for (int i = 0; i < N_VARIABLES; i++) d->r[i] = 0.0;
    qc_init(&d->law);
    d->ticks = 0;
#ifdef QC_SOURCE
    d->samples = 0;
#endif
}

static int sample(ModelData *d, double t, char why[], size_t size);

/* The law's constants are compiled in: nothing is calculated from
 * parameters. A source law takes its sample at the start time (a failure
 * leaves the outputs at 0; the layer refuses non-finite inputs, so a source
 * law, which fails only on those, does not fail here). */
void model_initialize(ModelData *d)
{
#ifdef QC_SOURCE
    char why[256];
    qc_init(&d->law);
    d->ticks = 0;
    d->samples = 0;
    (void)sample(d, QC_START_TIME, why, sizeof why);
#else
    (void)d;
#endif
}

/* Every finite value is a valid input (the layer refuses the others). */
const char *model_check_real(unsigned int vr, double value)
{
    (void)vr;
    (void)value;
    return NULL;
}

double model_get_real(const ModelData *d, unsigned int vr) { return d->r[vr]; }

void model_get_reals(const ModelData *d, const unsigned int vr[], size_t n, double value[])
{
    for (size_t i = 0; i < n; i++)
        if (model_kind(vr[i]) != KIND_UNKNOWN) value[i] = d->r[vr[i]];
}

void model_set_real(ModelData *d, unsigned int vr, double value) { d->r[vr] = value; }

double model_sample_period(const ModelData *d)
{
    (void)d;
    return QC_PERIOD / QC_TICKS;
}

/* One tick: the law's sample when this tick is the first (a controller) or
 * the last (a source law) of its period. */
int model_sample(ModelData *d, double t, char why[], size_t size)
{
    d->ticks = (d->ticks + 1) % QC_TICKS;
#ifdef QC_SOURCE
    if (d->ticks != 0) return 0;
    d->samples += 1;
    t = QC_START_TIME + (double)d->samples * QC_PERIOD;
#else
    if (d->ticks != 1 % QC_TICKS) return 0;
#endif
    return sample(d, t, why, size);
}

static int sample(ModelData *d, double t, char why[], size_t size)
{
    double out[QC_N_OUTPUTS];
    const int k = qc_step(&d->law, t, d->r, out);
    if (k != 0) {
        /* the layer refuses non-finite inputs: a value computed from them was not finite */
        snprintf(why, size, "block %s met a non-finite value computed from the finite inputs",
                 k > 0 && k <= QC_N_BLOCKS ? qc_block_names[k - 1] : "?");
        return 1;
    }
    for (int i = 0; i < QC_N_OUTPUTS; i++) {
        if (!isfinite(out[i])) {
            snprintf(why, size, "output %s = %g is not finite", qc_output_names[i], out[i]);
            return 1;
        }
    }
    for (int i = 0; i < QC_N_OUTPUTS; i++) d->r[QC_N_INPUTS + i] = out[i];
    return 0;
}
