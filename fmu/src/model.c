/* Physics of the X-type quadcopter: mixer eq. (2); equations of motion
 * eq. (4) (y term corrected) or, as an option, Newton-Euler rigid-body
 * dynamics; an optional first-order rotor lag; linear drag on the
 * air-relative velocity; an optional payload; the analytic Jacobian.
 * Nothing here knows about FMI. */
#include <math.h>
#include "fmi_model.h"

/* Names, in value-reference order (must match modelDescription.xml). */
static const char *const NAMES[N_VARIABLES] = {
    "x", "y", "z", "phi", "theta", "psi",
    "vx", "vy", "vz", "phi_dot", "theta_dot", "psi_dot",
    "der(x)", "der(y)", "der(z)", "der(phi)", "der(theta)", "der(psi)",
    "der(vx)", "der(vy)", "der(vz)",
    "der(phi_dot)", "der(theta_dot)", "der(psi_dot)",
    "Omega1", "Omega2", "Omega3", "Omega4", "dU1", "dU2", "dU3", "dU4",
    "U1", "U2", "U3", "U4",
    "m", "g", "Ix", "Iy", "Iz", "l", "Ct", "Cd",
    "drag_x", "drag_y", "drag_z", "Omega_max", "h_internal",
    "x_0", "y_0", "z_0", "phi_0", "theta_0", "psi_0",
    "vx_0", "vy_0", "vz_0", "phi_dot_0", "theta_dot_0", "psi_dot_0",
    "m_payload", "payload_Ix", "payload_Iy", "payload_Iz",
    "Omega1_lag", "Omega2_lag", "Omega3_lag", "Omega4_lag",
    "der(Omega1_lag)", "der(Omega2_lag)", "der(Omega3_lag)", "der(Omega4_lag)",
    "Omega1_actual", "Omega2_actual", "Omega3_actual", "Omega4_actual", "p", "q", "r",
    "wind_x", "wind_y", "wind_z",
    "tau_motor", "newton_euler", "Jr", "Omega_0",
    "f_x", "f_y", "f_z",
};

/* The twelve states of eq. (7), then the four rotor lags. */
#define N_RIGID 12

/* Spin direction of each rotor about the body z axis (the sign of its drag
 * torque in U4 is the opposite): rotors 1 and 3 counterclockwise. */
static const double SPIN[4] = {1.0, -1.0, 1.0, -1.0};

VariableKind model_kind(unsigned int vr)
{
    if (vr <= vr_psi_dot) return KIND_OUTPUT;
    if (vr <= vr_der_psi_dot) return KIND_LOCAL;
    if (vr <= vr_dU4) return KIND_INPUT;
    if (vr <= vr_U4) return KIND_OUTPUT;
    if (vr <= vr_psi_dot_0) return KIND_PARAMETER;
    /* payload */
    if (vr == vr_m_payload) return KIND_INPUT;
    if (vr <= vr_payload_Iz) return KIND_PARAMETER;
    /* rotor lag, Newton-Euler, wind */
    if (vr <= vr_der_Omega4_lag) return KIND_LOCAL;
    if (vr <= vr_r) return KIND_OUTPUT;
    if (vr <= vr_wind_z) return KIND_INPUT;
    if (vr <= vr_Omega_0) return KIND_PARAMETER;
    if (vr <= vr_f_z) return KIND_OUTPUT;
    return KIND_UNKNOWN;
}

const char *model_name(unsigned int vr)
{
    return vr < N_VARIABLES ? NAMES[vr] : "?";
}

unsigned int model_state_vr(size_t i)
{
    return i < N_RIGID ? (unsigned int)i : vr_Omega1_lag + (unsigned int)(i - N_RIGID);
}

void model_set_start_values(ModelData *d)
{
    double *r = d->r;
    for (int i = 0; i < N_VARIABLES; i++) r[i] = 0.0;
    r[vr_m] = 1.5;          /* kg, Table 3 */
    r[vr_g] = 9.81;         /* m/s2, Table 3 */
    r[vr_Ix] = 0.0015;      /* kg m2, Table 3 */
    r[vr_Iy] = 0.0015;
    r[vr_Iz] = 0.005;
    r[vr_l] = 0.225;        /* m, not in the paper */
    r[vr_Ct] = 1.5e-5;      /* N s2, not in the paper */
    r[vr_Cd] = 2.0e-7;      /* N m s2, not in the paper */
    r[vr_Omega_max] = 912.8709291752768; /* sqrt(50 / (4 Ct)): U1 <= 50 N */
    r[vr_h_internal] = 5e-4; /* s: 2 RK4 substeps per 1 ms step, see docs/fmu.md */
    for (int i = 0; i < N_RIGID; i++) r[vr_x_0 + i] = 0.01; /* as in [3] */
    /* m_payload, payload_Ix, payload_Iy, payload_Iz: 0, no payload */
    /* tau_motor = 0 (no lag) and newton_euler = 0 (eq. 4): the paper's plant */
    r[vr_Jr] = 1.676e-5;    /* kg m2, one rotor about its axis (RotorS Iris), docs/fmu.md */
    r[vr_Omega_0] = 495.22722057657535; /* sqrt(m g / (4 Ct)): hover at the defaults */
    model_initialize(d);
}

void model_initialize(ModelData *d)
{
    for (int i = 0; i < N_RIGID; i++) d->r[vr_x + i] = d->r[vr_x_0 + i];
    for (int i = 0; i < 4; i++) d->r[vr_Omega1_lag + i] = d->r[vr_Omega_0];
}

const char *model_check_real(unsigned int vr, double value)
{
    switch (vr) {
    case vr_m: case vr_Ix: case vr_Iy: case vr_Iz: case vr_h_internal:
        return value > 0.0 ? NULL : "must be > 0";
    case vr_l: case vr_Ct: case vr_Cd: case vr_Omega_max:
    case vr_drag_x: case vr_drag_y: case vr_drag_z:
    case vr_m_payload: case vr_payload_Ix: case vr_payload_Iy: case vr_payload_Iz:
    case vr_tau_motor: case vr_Jr: case vr_Omega_0:
        return value >= 0.0 ? NULL : "must be >= 0";
    case vr_newton_euler:
        return value == 0.0 || value == 1.0 ? NULL
                                            : "must be 0 (eq. 4) or 1 (Newton-Euler)";
    default:
        return NULL;
    }
}

/* ---- rotors ---------------------------------------------------------------- */

static int lagged(const double *r) { return r[vr_tau_motor] > 0.0; }

/* A rotor speed limited to [0, Omega_max], and its derivative (0 or 1). */
static double limited(double omega, double omega_max, double *slope)
{
    *slope = omega > 0.0 && omega < omega_max ? 1.0 : 0.0;
    return omega <= 0.0 ? 0.0 : omega >= omega_max ? omega_max : omega;
}

/* Squared rotor speed after the limit [0, Omega_max], and its derivative. */
static double rotor_square(double omega, double omega_max, double *slope)
{
    if (omega <= 0.0) { *slope = 0.0; return 0.0; }
    if (omega >= omega_max) { *slope = 0.0; return omega_max * omega_max; }
    *slope = 2.0 * omega;
    return omega * omega;
}

/* The actual rotor speeds: the lag states (tau_motor > 0) or the commanded
 * speeds limited to [0, Omega_max]; slope[i] = d w_i / d Omega_i then. */
static void rotor_speeds(const double *r, const double x[], double w[4], double slope[4])
{
    double unused[4];
    if (slope == NULL) slope = unused;
    for (int i = 0; i < 4; i++) {
        w[i] = limited(r[vr_Omega1 + i], r[vr_Omega_max], &slope[i]);
        if (lagged(r)) w[i] = x[N_RIGID + i];
    }
}

/* First-order lag from the limited command to the actual speed. */
static void rotor_lag(const double *r, const double x[], double dw[4])
{
    double slope;
    for (int i = 0; i < 4; i++)
        dw[i] = lagged(r) ? (limited(r[vr_Omega1 + i], r[vr_Omega_max], &slope)
                             - x[N_RIGID + i]) / r[vr_tau_motor] : 0.0;
}

/* Mixer, eq. (2), on the rotor speeds w, plus the disturbances.
 * dUdW[k][i] = dU_k / dw_i. */
static void mixer(const double *r, const double w_in[4], double U[4], double dUdW[4][4])
{
    const double ct = r[vr_Ct], cd = r[vr_Cd];
    const double a = r[vr_l] / sqrt(2.0);
    static const double SIGN[4][4] = {
        { 1,  1,  1,  1},  /* U1: thrust */
        { 1,  1, -1, -1},  /* U2: roll */
        { 1, -1, -1,  1},  /* U3: pitch */
        {-1,  1, -1,  1},  /* U4: yaw */
    };
    const double gain[4] = {ct, a * ct, a * ct, cd};
    double w[4], slope[4];
    for (int i = 0; i < 4; i++)
        w[i] = rotor_square(w_in[i], r[vr_Omega_max], &slope[i]);
    for (int k = 0; k < 4; k++) {
        double sum = 0.0;
        for (int i = 0; i < 4; i++) {
            sum += SIGN[k][i] * w[i];
            if (dUdW) dUdW[k][i] = gain[k] * SIGN[k][i] * slope[i];
        }
        U[k] = gain[k] * sum + r[vr_dU1 + k];
    }
}

/* ---- rigid body -------------------------------------------------------------- */

/* Mass and moments of inertia with the payload: a point mass m_payload at
 * the centre of mass that adds payload_I* (m2, the squared radius of
 * gyration) times its mass about each axis. Without a payload these are
 * m, Ix, Iy, Iz exactly (x + 0.0 == x). */
static double body(const double *r, double I[3])
{
    const double mp = r[vr_m_payload];
    I[0] = r[vr_Ix] + r[vr_payload_Ix] * mp;
    I[1] = r[vr_Iy] + r[vr_payload_Iy] * mp;
    I[2] = r[vr_Iz] + r[vr_payload_Iz] * mp;
    return r[vr_m] + mp;
}

/* Body rates from the Euler-angle rates: omega = W(phi, theta) eta_dot (ZYX). */
static void body_rates(const double x[], double w[3])
{
    const double cph = cos(x[3]), sph = sin(x[3]), cth = cos(x[4]), sth = sin(x[4]);
    w[0] = x[9] - sth * x[11];
    w[1] = cph * x[10] + sph * cth * x[11];
    w[2] = -sph * x[10] + cph * cth * x[11];
}

/* What Newton-Euler's rotational equations need at one state, shared by the
 * derivatives and the Jacobian. */
typedef struct {
    double cph, sph, cth, sth;
    double w[3];  /* body rates p, q, r */
    double a[3];  /* omega_dot, Euler's equations */
    double v[3];  /* omega_dot - W_dot eta_dot */
} RigidBody;

/* Euler's equations with the rotors' angular momentum Jr spin e3 (spin =
 * sum of the signed rotor speeds, spin_rate its derivative) and I with the
 * payload:
 * I omega_dot = (U2, U3, U4) - omega x (I omega + Jr spin e3) - Jr spin_rate e3,
 * then eta_ddot = W^-1 (omega_dot - W_dot eta_dot) into acc. */
static void newton_euler(const double *r, const double x[], const double U[4], double spin,
                         double spin_rate, RigidBody *b, double acc[3])
{
    double I[3];
    body(r, I);
    const double Ix = I[0], Iy = I[1], Iz = I[2], Jr = r[vr_Jr];
    const double dph = x[9], dth = x[10], dps = x[11];
    b->cph = cos(x[3]); b->sph = sin(x[3]); b->cth = cos(x[4]); b->sth = sin(x[4]);
    const double cph = b->cph, sph = b->sph, cth = b->cth, sth = b->sth;
    body_rates(x, b->w);
    const double p = b->w[0], q = b->w[1], s = b->w[2];
    double *a = b->a;
    a[0] = (U[1] + (Iy - Iz) * q * s - Jr * spin * q) / Ix;
    a[1] = (U[2] + (Iz - Ix) * p * s + Jr * spin * p) / Iy;
    a[2] = (U[3] + (Ix - Iy) * p * q - Jr * spin_rate) / Iz;
    /* W_dot eta_dot */
    const double c1 = -cth * dth * dps;
    const double c2 = -sph * dph * dth + cph * cth * dph * dps - sph * sth * dth * dps;
    const double c3 = -cph * dph * dth - sph * cth * dph * dps - cph * sth * dth * dps;
    b->v[0] = a[0] - c1; b->v[1] = a[1] - c2; b->v[2] = a[2] - c3;
    acc[0] = b->v[0] + sph * sth / cth * b->v[1] + cph * sth / cth * b->v[2];
    acc[1] = cph * b->v[1] - sph * b->v[2];
    acc[2] = (sph * b->v[1] + cph * b->v[2]) / cth;
}

static double signed_sum(const double v[4])
{
    double s = 0.0;
    for (int i = 0; i < 4; i++) s += SPIN[i] * v[i];
    return s;
}

/* ---- specific force ------------------------------------------------------------ */

/* The rotation body -> world at the Euler angles of x (R = Rz(psi) Ry(theta)
 * Rx(phi), row major), and its partial derivatives by phi, theta and psi
 * (dR[k], NULL: not wanted). */
static void rotation(const double x[], double R[3][3], double dR[3][3][3])
{
    const double cph = cos(x[3]), sph = sin(x[3]);
    const double cth = cos(x[4]), sth = sin(x[4]);
    const double cps = cos(x[5]), sps = sin(x[5]);
    const double M[3][3] = {
        {cth * cps, sph * sth * cps - cph * sps, cph * sth * cps + sph * sps},
        {cth * sps, sph * sth * sps + cph * cps, cph * sth * sps - sph * cps},
        {-sth, sph * cth, cph * cth}};
    for (int i = 0; i < 3; i++)
        for (int j = 0; j < 3; j++) R[i][j] = M[i][j];
    if (dR == NULL) return;
    const double D[3][3][3] = {
        {{0.0, cph * sth * cps + sph * sps, -sph * sth * cps + cph * sps},
         {0.0, cph * sth * sps - sph * cps, -sph * sth * sps - cph * cps},
         {0.0, cph * cth, -sph * cth}},
        {{-sth * cps, sph * cth * cps, cph * cth * cps},
         {-sth * sps, sph * cth * sps, cph * cth * sps},
         {-cth, -sph * sth, -cph * sth}},
        {{-cth * sps, -sph * sth * sps - cph * cps, -cph * sth * sps + sph * cps},
         {cth * cps, sph * sth * cps - cph * sps, cph * sth * cps + sph * sps},
         {0.0, 0.0, 0.0}}};
    for (int k = 0; k < 3; k++)
        for (int i = 0; i < 3; i++)
            for (int j = 0; j < 3; j++) dR[k][i][j] = D[k][i][j];
}

/* The specific force in the body frame (m/s2), thrust and drag over the mass:
 * U1 / m along the body z axis minus R^T times the drag on the air-relative
 * velocity over the mass (drag[k], world frame, m/s2: wanted by the Jacobian). */
static void specific_force(const ModelData *d, const double x[], const double R[3][3],
                           double U1, double drag[3], double f[3])
{
    const double *r = d->r;
    double I[3];
    const double m = body(r, I);
    for (int k = 0; k < 3; k++) drag[k] = r[vr_drag_x + k] * (x[6 + k] - r[vr_wind_x + k]) / m;
    for (int i = 0; i < 3; i++) f[i] = -(R[0][i] * drag[0] + R[1][i] * drag[1] + R[2][i] * drag[2]);
    f[2] += U1 / m;
}

/* ---- variables --------------------------------------------------------------- */

/* A variable that is neither held (U, Omega_actual) nor sensed (p q r, f):
 * stored, or a derivative at the stored state. */
static double stored_or_derivative(const ModelData *d, unsigned int vr)
{
    const int der_rigid = vr >= vr_der_x && vr <= vr_der_psi_dot;
    const int der_lag = vr >= vr_der_Omega1_lag && vr <= vr_der_Omega4_lag;
    double x[MODEL_NX], dx[MODEL_NX];
    if (vr <= vr_psi_dot || (vr >= vr_Omega1_lag && vr <= vr_Omega4_lag)
        || model_kind(vr) == KIND_PARAMETER || model_kind(vr) == KIND_INPUT)
        return d->r[vr]; /* stored: the states, inputs and parameters */
    model_get_states(d, x);
    if (der_rigid || der_lag) {
        model_derivatives(d, x, dx);
        return der_rigid ? dx[vr - vr_der_x] : dx[N_RIGID + (vr - vr_der_Omega1_lag)];
    }
    return d->r[vr];
}

/* The body rates and the specific force at the stored state, with the held
 * inputs h: what model_get_real computes for each of p, q, r, f_x, f_y, f_z,
 * computed once for all of them. */
static void sensed(const ModelData *d, const Held *h, double w[3], double f[3])
{
    double x[MODEL_NX], R[3][3], drag[3];
    model_get_states(d, x);
    body_rates(x, w);
    rotation(x, R, NULL);
    specific_force(d, x, (const double (*)[3])R, h->U[0], drag, f);
}

void model_get_reals(const ModelData *d, const unsigned int vr[], size_t n, double value[])
{
    Held h;
    double w[3], f[3];
    int held = 0, have_sensed = 0; /* h, then w and f computed: once for all asked */
    for (size_t i = 0; i < n; i++) {
        const unsigned int v = vr[i];
        const int is_U = v >= vr_U1 && v <= vr_U4;
        const int is_rate = v >= vr_p && v <= vr_r, is_force = v >= vr_f_x && v <= vr_f_z;
        if (v >= N_VARIABLES) continue; /* not a variable of the model */
        if (v <= vr_psi_dot) {
            value[i] = d->r[v]; /* a state output */
        } else if (is_U || is_rate || is_force
                   || (v >= vr_Omega1_actual && v <= vr_Omega4_actual)) {
            if (!held) h = model_hold(d);
            held = 1;
            if ((is_rate || is_force) && !have_sensed) sensed(d, &h, w, f);
            have_sensed |= is_rate || is_force;
            value[i] = is_U ? h.U[v - vr_U1] : is_rate ? w[v - vr_p]
                     : is_force ? f[v - vr_f_x] : h.w[v - vr_Omega1_actual];
        } else {
            value[i] = stored_or_derivative(d, v);
        }
    }
}

double model_get_real(const ModelData *d, unsigned int vr)
{
    double value = 0.0;
    model_get_reals(d, &vr, 1, &value);
    return value;
}

void model_set_real(ModelData *d, unsigned int vr, double value)
{
    d->r[vr] = value;
}

void model_get_states(const ModelData *d, double x[])
{
    for (int i = 0; i < MODEL_NX; i++) x[i] = d->r[model_state_vr((size_t)i)];
}

void model_set_states(ModelData *d, const double x[])
{
    for (int i = 0; i < MODEL_NX; i++) d->r[model_state_vr((size_t)i)] = x[i];
}

double model_state_nominal(size_t i)
{
    return i < N_RIGID ? 1.0 : 100.0; /* rotor speeds: hundreds of rad/s */
}

double model_substep(const ModelData *d)
{
    const double h = d->r[vr_h_internal], tau = d->r[vr_tau_motor];
    return tau > 0.0 && 0.5 * tau < h ? 0.5 * tau : h; /* the lag integrated accurately */
}

size_t model_moving_states(const ModelData *d)
{
    return lagged(d->r) ? MODEL_NX : N_RIGID; /* without a lag, dx = 0 for the lag states */
}

Held model_hold(const ModelData *d)
{
    Held h;
    double x[MODEL_NX];
    model_get_states(d, x);
    double I[3];
    rotor_speeds(d->r, x, h.w, NULL);
    mixer(d->r, h.w, h.U, NULL);
    body(d->r, I);
    for (int k = 0; k < 3; k++) h.torque[k] = h.U[k + 1] / I[k];
    return h;
}

void model_derivatives(const ModelData *d, const double x[], double dx[])
{
    const Held h = model_hold(d);
    model_derivatives_held(d, &h, x, dx);
}

void model_derivatives_held(const ModelData *d, const Held *h, const double x[], double dx[])
{
    const double *r = d->r;
    double I[3];
    const double m = body(r, I), Ix = I[0], Iy = I[1], Iz = I[2];
    double w_lag[4], U_lag[4], torque_lag[3];
    /* they depend on x only through a lag */
    const double *w = h->w, *U = h->U, *torque = h->torque;
    if (lagged(r)) {
        rotor_speeds(r, x, w_lag, NULL);
        mixer(r, w_lag, U_lag, NULL);
        for (int k = 0; k < 3; k++) torque_lag[k] = U_lag[k + 1] / I[k];
        w = w_lag;
        U = U_lag;
        torque = torque_lag;
    }
    const double cph = cos(x[3]), sph = sin(x[3]);
    const double cth = cos(x[4]), sth = sin(x[4]);
    const double cps = cos(x[5]), sps = sin(x[5]);
    const double p = x[9], q = x[10], s = x[11]; /* Euler-angle rates */
    for (int i = 0; i < 6; i++) dx[i] = x[i + 6];
    /* translation, eq. (4), drag on the air-relative velocity */
    dx[6] = (cph * sth * cps + sph * sps) * U[0] / m - r[vr_drag_x] * (x[6] - r[vr_wind_x]) / m;
    dx[7] = (cph * sth * sps - sph * cps) * U[0] / m - r[vr_drag_y] * (x[7] - r[vr_wind_y]) / m;
    dx[8] = cph * cth * U[0] / m - r[vr_g] - r[vr_drag_z] * (x[8] - r[vr_wind_z]) / m;
    rotor_lag(r, x, &dx[N_RIGID]);
    if (r[vr_newton_euler] == 0.0) { /* rotation, eq. (4) */
        dx[9] = q * s * (Iy - Iz) / Ix + torque[0];
        dx[10] = p * s * (Iz - Ix) / Iy + torque[1];
        dx[11] = p * q * (Ix - Iy) / Iz + torque[2];
    } else {
        RigidBody b;
        newton_euler(r, x, U, signed_sum(w), signed_sum(&dx[N_RIGID]), &b, &dx[9]);
    }
}

/* ---- Jacobian ------------------------------------------------------------------ */

/* Rows: state outputs (0..11), their derivatives (12..23), U1..U4 (24..27),
 * the lag derivatives (28..31), Omega1..4_actual (32..35), p q r (36..38),
 * f_x f_y f_z (39..41).
 * Columns: the states (0..15), Omega1..4, dU1..4, m_payload, wind_x..z (16..27). */
enum { R_DER = 12, R_U = 24, R_DER_LAG = 28, R_ACTUAL = 32, R_RATES = 36, R_FORCE = 39 };
enum {
    C_LAG = N_RIGID, C_OMEGA = MODEL_NX, C_DU = MODEL_NX + 4, C_PAYLOAD = MODEL_NX + 8,
    C_WIND = MODEL_NX + 9
};
#define NC MODEL_JAC_COLS

int model_jacobian_row(unsigned int vr)
{
    if (vr <= vr_der_psi_dot) return (int)vr;
    if (vr >= vr_U1 && vr <= vr_U4) return R_U + (int)(vr - vr_U1);
    if (vr >= vr_der_Omega1_lag && vr <= vr_der_Omega4_lag)
        return R_DER_LAG + (int)(vr - vr_der_Omega1_lag);
    if (vr >= vr_Omega1_actual && vr <= vr_r) return R_ACTUAL + (int)(vr - vr_Omega1_actual);
    if (vr >= vr_f_x && vr <= vr_f_z) return R_FORCE + (int)(vr - vr_f_x);
    return -1;
}

int model_jacobian_col(unsigned int vr)
{
    if (vr <= vr_psi_dot) return (int)vr;
    if (vr >= vr_Omega1_lag && vr <= vr_Omega4_lag) return C_LAG + (int)(vr - vr_Omega1_lag);
    if (vr >= vr_Omega1 && vr <= vr_dU4) return C_OMEGA + (int)(vr - vr_Omega1);
    if (vr == vr_m_payload) return C_PAYLOAD;
    if (vr >= vr_wind_x && vr <= vr_wind_z) return C_WIND + (int)(vr - vr_wind_x);
    return -1;
}

/* y += a * v over all columns */
static void axpy(double y[NC], double a, const double v[NC])
{
    for (int c = 0; c < NC; c++) y[c] += a * v[c];
}

/* The gradients of the body rates (p, q, r) = W eta_dot over the columns. */
static void body_rate_gradients(const RigidBody *b, const double x[], double g[3][NC])
{
    const double cph = b->cph, sph = b->sph, cth = b->cth, sth = b->sth;
    const double dth = x[10], dps = x[11];
    for (int k = 0; k < 3; k++)
        for (int c = 0; c < NC; c++) g[k][c] = 0.0;
    g[0][4] = -cth * dps; g[0][9] = 1.0; g[0][11] = -sth;
    g[1][3] = -sph * dth + cph * cth * dps; g[1][4] = -sph * sth * dps;
    g[1][10] = cph; g[1][11] = sph * cth;
    g[2][3] = -cph * dth - sph * cth * dps; g[2][4] = -cph * sth * dps;
    g[2][10] = -sph; g[2][11] = cph * cth;
}

/* d a / d m_payload of angular accelerations a = I^-1 (tau + (I2 - I3) w2 w3, ...)
 * in which only I depends on the payload (dI/dm_payload = payload_I*): eq. (4)
 * with the Euler-angle rates w, Euler's equations with the body rates. */
static void payload_sensitivity(const double *r, const double w[3], const double a[3],
                                double da[3])
{
    double I[3];
    body(r, I);
    const double k[3] = {r[vr_payload_Ix], r[vr_payload_Iy], r[vr_payload_Iz]};
    for (int i = 0; i < 3; i++) {
        const int j = (i + 1) % 3, l = (i + 2) % 3;
        da[i] = ((k[j] - k[l]) * w[j] * w[l] - k[i] * a[i]) / I[i];
    }
}

/* Rows 21..23 under Newton-Euler: the chain rule through the body rates,
 * Euler's equations, W_dot eta_dot and W^-1 (model.c's newton_euler). */
static void newton_euler_rows(const double *r, const double x[], const double U[4],
                              const double dU[4][NC], const double w[4], const double dw[4][NC],
                              const double lag[4], const double dlag[4][NC], double rows[3][NC])
{
    double I[3], da[3];
    body(r, I);
    const double Ix = I[0], Iy = I[1], Iz = I[2], Jr = r[vr_Jr];
    const double dph = x[9], dth = x[10], dps = x[11];
    RigidBody b;
    double acc[3], g[3][NC], ga[3][NC] = {{0}}, gc[3][NC] = {{0}}, gs[NC] = {0}, gsr[NC] = {0};
    const double spin = signed_sum(w);
    newton_euler(r, x, U, spin, signed_sum(lag), &b, acc);
    const double cph = b.cph, sph = b.sph, cth = b.cth, sth = b.sth;
    const double p = b.w[0], q = b.w[1], s = b.w[2];
    body_rate_gradients(&b, x, g);
    for (int i = 0; i < 4; i++) {
        axpy(gs, SPIN[i], dw[i]);
        axpy(gsr, SPIN[i], dlag[i]);
    }
    /* Euler's equations */
    axpy(ga[0], 1.0 / Ix, dU[1]);
    axpy(ga[0], ((Iy - Iz) * s - Jr * spin) / Ix, g[1]);
    axpy(ga[0], (Iy - Iz) * q / Ix, g[2]);
    axpy(ga[0], -Jr * q / Ix, gs);
    axpy(ga[1], 1.0 / Iy, dU[2]);
    axpy(ga[1], ((Iz - Ix) * s + Jr * spin) / Iy, g[0]);
    axpy(ga[1], (Iz - Ix) * p / Iy, g[2]);
    axpy(ga[1], Jr * p / Iy, gs);
    axpy(ga[2], 1.0 / Iz, dU[3]);
    axpy(ga[2], (Ix - Iy) * q / Iz, g[0]);
    axpy(ga[2], (Ix - Iy) * p / Iz, g[1]);
    axpy(ga[2], -Jr / Iz, gsr);
    payload_sensitivity(r, b.w, b.a, da);
    for (int k = 0; k < 3; k++) ga[k][C_PAYLOAD] += da[k];
    /* W_dot eta_dot over phi (3), theta (4) and the Euler-angle rates (9..11) */
    gc[0][4] = sth * dth * dps; gc[0][10] = -cth * dps; gc[0][11] = -cth * dth;
    gc[1][3] = -cph * dph * dth - sph * cth * dph * dps - cph * sth * dth * dps;
    gc[1][4] = -cph * sth * dph * dps - sph * cth * dth * dps;
    gc[1][9] = -sph * dth + cph * cth * dps;
    gc[1][10] = -sph * dph - sph * sth * dps;
    gc[1][11] = cph * cth * dph - sph * sth * dth;
    gc[2][3] = sph * dph * dth - cph * cth * dph * dps + sph * sth * dth * dps;
    gc[2][4] = sph * sth * dph * dps - cph * cth * dth * dps;
    gc[2][9] = -cph * dth - sph * cth * dps;
    gc[2][10] = -cph * dph - cph * sth * dps;
    gc[2][11] = -sph * cth * dph - cph * sth * dth;
    /* eta_ddot = W^-1 v: W^-1 dv, plus dW^-1/dphi v and dW^-1/dtheta v */
    const double tth = sth / cth, c2 = cth * cth;
    const double M[3][3] = {{1.0, sph * tth, cph * tth}, {0.0, cph, -sph},
                            {0.0, sph / cth, cph / cth}};
    const double *v = b.v;
    for (int k = 0; k < 3; k++) {
        for (int c = 0; c < NC; c++) rows[k][c] = 0.0;
        for (int j = 0; j < 3; j++) {
            axpy(rows[k], M[k][j], ga[j]);
            axpy(rows[k], -M[k][j], gc[j]);
        }
    }
    rows[0][3] += cph * tth * v[1] - sph * tth * v[2];
    rows[0][4] += (sph * v[1] + cph * v[2]) / c2;
    rows[1][3] += -sph * v[1] - cph * v[2];
    rows[2][3] += (cph * v[1] - sph * v[2]) / cth;
    rows[2][4] += (sph * v[1] + cph * v[2]) * sth / c2;
}

void model_jacobian(const ModelData *d, double J[])
{
    const double *r = d->r;
    double I[3];
    const double m = body(r, I), Ix = I[0], Iy = I[1], Iz = I[2];
    double x[MODEL_NX], w[4], U[4], dUdW[4][4], lag[4], slope[4];
    double dw[4][NC] = {{0}}, dU[4][NC] = {{0}}, dlag[4][NC] = {{0}};
    model_get_states(d, x);
    rotor_speeds(r, x, w, slope);
    mixer(r, w, U, dUdW);
    rotor_lag(r, x, lag);
    for (int i = 0; i < 4; i++) {
        if (lagged(r)) {
            dw[i][C_LAG + i] = 1.0;
            dlag[i][C_OMEGA + i] = slope[i] / r[vr_tau_motor];
            dlag[i][C_LAG + i] = -1.0 / r[vr_tau_motor];
        } else {
            dw[i][C_OMEGA + i] = slope[i];
        }
    }
    for (int k = 0; k < 4; k++) { /* the mixer, and dU_k/ddU_k = 1 */
        for (int i = 0; i < 4; i++) axpy(dU[k], dUdW[k][i], dw[i]);
        dU[k][C_DU + k] = 1.0;
    }
    const double cph = cos(x[3]), sph = sin(x[3]);
    const double cth = cos(x[4]), sth = sin(x[4]);
    const double cps = cos(x[5]), sps = sin(x[5]);
    const double p = x[9], q = x[10], s = x[11];
#define JAC(row, col) J[(row) * NC + (col)]
#define ROW(row) (&J[(row) * NC])
    for (int i = 0; i < MODEL_JAC_ROWS * NC; i++) J[i] = 0.0;
    for (int i = 0; i < N_RIGID; i++) JAC(i, i) = 1.0; /* outputs = states */
    for (int i = 0; i < 6; i++) JAC(R_DER + i, 6 + i) = 1.0; /* kinematics */
    for (int k = 0; k < 4; k++) {
        axpy(ROW(R_U + k), 1.0, dU[k]);
        axpy(ROW(R_DER_LAG + k), 1.0, dlag[k]);
        axpy(ROW(R_ACTUAL + k), 1.0, dw[k]);
    }
    /* translational accelerations: rows 18..20 */
    const double bx = cph * sth * cps + sph * sps;
    const double by = cph * sth * sps - sph * cps;
    const double bz = cph * cth;
    JAC(18, 3) = (-sph * sth * cps + cph * sps) * U[0] / m;
    JAC(18, 4) = cph * cth * cps * U[0] / m;
    JAC(18, 5) = (-cph * sth * sps + sph * cps) * U[0] / m;
    JAC(19, 3) = (-sph * sth * sps - cph * cps) * U[0] / m;
    JAC(19, 4) = cph * cth * sps * U[0] / m;
    JAC(19, 5) = bx * U[0] / m;
    JAC(20, 3) = -sph * cth * U[0] / m;
    JAC(20, 4) = -cph * sth * U[0] / m;
    const double b[3] = {bx, by, bz};
    for (int k = 0; k < 3; k++) {
        const double drag = r[vr_drag_x + k], air = x[6 + k] - r[vr_wind_x + k];
        JAC(18 + k, 6 + k) = -drag / m; /* drag on v - wind */
        JAC(18 + k, C_WIND + k) = drag / m;
        JAC(18 + k, C_PAYLOAD) = -(b[k] * U[0] - drag * air) / (m * m); /* through m */
        axpy(ROW(18 + k), b[k] / m, dU[0]);
    }
    /* rotational accelerations: rows 21..23 */
    if (r[vr_newton_euler] == 0.0) { /* eq. (4) */
        JAC(21, 10) = s * (Iy - Iz) / Ix;
        JAC(21, 11) = q * (Iy - Iz) / Ix;
        JAC(22, 9) = s * (Iz - Ix) / Iy;
        JAC(22, 11) = p * (Iz - Ix) / Iy;
        JAC(23, 9) = q * (Ix - Iy) / Iz;
        JAC(23, 10) = p * (Ix - Iy) / Iz;
        axpy(ROW(21), 1.0 / Ix, dU[1]);
        axpy(ROW(22), 1.0 / Iy, dU[2]);
        axpy(ROW(23), 1.0 / Iz, dU[3]);
        const double rates[3] = {p, q, s};
        const double a[3] = {(q * s * (Iy - Iz) + U[1]) / Ix, (p * s * (Iz - Ix) + U[2]) / Iy,
                             (p * q * (Ix - Iy) + U[3]) / Iz};
        double da[3];
        payload_sensitivity(r, rates, a, da);
        for (int k = 0; k < 3; k++) JAC(21 + k, C_PAYLOAD) = da[k];
    } else {
        double rows[3][NC];
        newton_euler_rows(r, x, U, (const double (*)[NC])dU, w, (const double (*)[NC])dw, lag,
                          (const double (*)[NC])dlag, rows);
        for (int k = 0; k < 3; k++) axpy(ROW(21 + k), 1.0, rows[k]);
    }
    { /* body rates: rows 36..38 */
        RigidBody b = {cph, sph, cth, sth, {0}, {0}, {0}};
        double g[3][NC];
        body_rate_gradients(&b, x, g);
        for (int k = 0; k < 3; k++) axpy(ROW(R_RATES + k), 1.0, g[k]);
    }
    { /* specific force: rows 39..41 */
        double R[3][3], dR[3][3][3], drag[3], f[3];
        rotation(x, R, dR);
        specific_force(d, x, (const double (*)[3])R, U[0], drag, f);
        axpy(ROW(R_FORCE + 2), 1.0 / m, dU[0]);
        for (int i = 0; i < 3; i++) {
            JAC(R_FORCE + i, C_PAYLOAD) = -f[i] / m; /* every term over m */
            for (int k = 0; k < 3; k++) {
                const double slope = R[k][i] * r[vr_drag_x + k] / m;
                JAC(R_FORCE + i, 6 + k) = -slope;
                JAC(R_FORCE + i, C_WIND + k) = slope;
                for (int j = 0; j < 3; j++) JAC(R_FORCE + i, 3 + k) -= dR[k][j][i] * drag[j];
            }
        }
    }
#undef ROW
#undef JAC
}
