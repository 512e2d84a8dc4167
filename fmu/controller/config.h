/* A controller FMU: a sampled model (fmi_model.h) over a generated
 * controller law (qc.h: qc_state, qc_init, qc_step, the period QC_PERIOD,
 * the names of its ports and blocks; cosim/ccode writes it). The variables
 * are the law's inputs (value references 0 .. QC_N_INPUTS - 1), then its
 * outputs; the instantiation token of a build is in controller_identity.h,
 * which fmu/controller_build.py writes. A law whose qc.h defines QC_SOURCE
 * and QC_START_TIME (the scenario FMU's sources) is sampled ahead; one with QC_TICKS = N takes communication steps of
 * QC_PERIOD / N: model.c. */
#ifndef CONTROLLER_CONFIG_H
#define CONTROLLER_CONFIG_H

#include "controller_identity.h" /* INSTANTIATION_TOKEN */
#include "qc.h"

#define N_VARIABLES (QC_N_INPUTS + QC_N_OUTPUTS)

/* The independent variable: time, owned by the FMI layer (FMI 3.0). */
#define VR_TIME ((unsigned int)N_VARIABLES)

/* The first 8 bytes of a serialized FMU state of a controller. */
#define STATE_SERIAL_TAG "QCCTRL02"

/* Plain data: copying the struct copies the controller (FMU states). */
typedef struct {
    double r[N_VARIABLES]; /* the inputs as last set, then the last sample's outputs */
    qc_state law;          /* every block's state */
    long ticks;            /* ticks (QC_PERIOD / QC_TICKS) since a period's start, mod QC_TICKS */
#ifdef QC_SOURCE
    long samples;          /* samples since the one at QC_START_TIME */
#endif
} ModelData;

#endif
