/* The quadcopter plant: identity, value references and data of the model.
 * A continuous model (fmi_model.h): states, derivatives, Jacobian.
 *
 * Everything that names a variable lives here; modelDescription.xml (FMI 2.0)
 * uses the same value references (a test checks that the two agree), and the
 * FMI 3.0 model description is generated from that file
 * (fmu/model_description.py). */
#ifndef QUADCOPTER_CONFIG_H
#define QUADCOPTER_CONFIG_H

#define MODEL_IDENTIFIER Quadcopter
#define MODEL_IDENTIFIER_STRING "Quadcopter"
#define INSTANTIATION_TOKEN "{bd332090-e327-4b59-a33c-57178c699742}"

/* Value references. The twelve states come first, in the order of the
 * state vector (eq. 7): positions, angles, velocities, angular rates. */
typedef enum {
    vr_x, vr_y, vr_z, vr_phi, vr_theta, vr_psi,
    vr_vx, vr_vy, vr_vz, vr_phi_dot, vr_theta_dot, vr_psi_dot,
    /* derivatives of the states, same order (der(x) ... der(psi_dot)) */
    vr_der_x, vr_der_y, vr_der_z, vr_der_phi, vr_der_theta, vr_der_psi,
    vr_der_vx, vr_der_vy, vr_der_vz,
    vr_der_phi_dot, vr_der_theta_dot, vr_der_psi_dot,
    /* inputs: rotor speeds (rad/s), additive disturbances on U1..U4 */
    vr_Omega1, vr_Omega2, vr_Omega3, vr_Omega4,
    vr_dU1, vr_dU2, vr_dU3, vr_dU4,
    /* outputs: generalized inputs actually applied */
    vr_U1, vr_U2, vr_U3, vr_U4,
    /* fixed parameters */
    vr_m, vr_g, vr_Ix, vr_Iy, vr_Iz, vr_l, vr_Ct, vr_Cd,
    vr_drag_x, vr_drag_y, vr_drag_z, vr_Omega_max, vr_h_internal,
    /* start values of the states, same order as the states */
    vr_x_0, vr_y_0, vr_z_0, vr_phi_0, vr_theta_0, vr_psi_0,
    vr_vx_0, vr_vy_0, vr_vz_0, vr_phi_dot_0, vr_theta_dot_0, vr_psi_dot_0,
    /* payload (issue 13): a point mass at the centre of mass (input, kg) and
     * the inertia it adds per kg about each axis (parameters, m2) */
    vr_m_payload, vr_payload_Ix, vr_payload_Iy, vr_payload_Iz,
    /* rotor lag, Newton-Euler, wind (docs/fmu.md): the lag states (the
     * actual rotor speeds when tau_motor > 0) and their derivatives */
    vr_Omega1_lag, vr_Omega2_lag, vr_Omega3_lag, vr_Omega4_lag,
    vr_der_Omega1_lag, vr_der_Omega2_lag, vr_der_Omega3_lag, vr_der_Omega4_lag,
    /* outputs: actual rotor speeds, body rates */
    vr_Omega1_actual, vr_Omega2_actual, vr_Omega3_actual, vr_Omega4_actual,
    vr_p, vr_q, vr_r,
    /* inputs: wind velocity (world frame) */
    vr_wind_x, vr_wind_y, vr_wind_z,
    /* fixed parameters */
    vr_tau_motor, vr_newton_euler, vr_Jr, vr_Omega_0,
    /* outputs: the specific force in the body frame (an accelerometer's
     * quantity: the acceleration minus gravity, rotated into the body) */
    vr_f_x, vr_f_y, vr_f_z,
    N_VARIABLES
} ValueReference;

/* The independent variable: time, owned by the FMI layer. FMI 3.0 declares
 * it (its model description must have one), after the model's variables. */
#define VR_TIME ((unsigned int)N_VARIABLES)

/* The first 8 bytes of a serialized FMU state of this model. */
#define STATE_SERIAL_TAG "QCOPTER1"

#define HAS_CONTINUOUS_STATES
#define MODEL_NX 16               /* continuous states: eq. (7), then the 4 rotor lags */
#define MODEL_NU 12               /* real inputs: Omega1..4, dU1..4, m_payload, wind_x..z */
#define MODEL_JAC_ROWS 42         /* 12 state outputs, 12 derivatives, U1..U4, 4 lag
                                   * derivatives, Omega1..4_actual, p q r, f_x f_y f_z */
#define MODEL_JAC_COLS (MODEL_NX + MODEL_NU)

/* All variables are Reals; each one has its slot, indexed by value
 * reference. Slots of computed variables (derivatives, U1..U4) are unused:
 * those are evaluated when read. Plain data: copying the struct copies the
 * model (this is what FMU states do). */
typedef struct {
    double r[N_VARIABLES];
} ModelData;

/* The actual rotor speeds and the applied U1..U4 at the states of a
 * ModelData (model_hold in fmi_model.h). Without a rotor lag they depend on
 * the inputs and parameters alone: they then serve the derivatives at any
 * state while the inputs are held (during one doStep). */
typedef struct {
    double w[4]; /* rad/s */
    double U[4];
    double torque[3]; /* U2 / Ix, U3 / Iy, U4 / Iz (inertia with the payload): eq. (4) */
} Held;

#endif
