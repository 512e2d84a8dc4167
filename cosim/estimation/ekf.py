"""The estimator: an extended Kalman filter on the IMU, the position fix, the
barometer and the yaw sensor, whose estimate the controllers fly on.

The state (15): position p and velocity v (world frame, m, m/s), the ZYX
Euler angles eta = (phi, theta, psi) (rad), the gyro bias b_g (rad/s) and
the accelerometer bias b_a (m/s^2). Prediction at each IMU sample from the
previous one, over the IMU period dt (an Euler step of the kinematics), with
w_m the mean of the two gyro samples (the body rate is a state: its mean over
the interval) and f_m the newest accelerometer sample (the plant's specific
force at a sample is that of the thrust held over the interval it ends):

    p+ = p + v dt,   v+ = v + (R(eta) (f_m - b_a) - g e3) dt,
    eta+ = eta + W(phi, theta)^-1 (w_m - b_g) dt,   b_g+ = b_g,   b_a+ = b_a

with R = Rz(psi) Ry(theta) Rx(phi) and W^-1 the Euler-angle rates from the
body rates (those of the plant, docs/fmu.md); P+ = F P F^T + Q, F the
Jacobian of that step, Q = dt diag(0, N_a^2 I, N_g^2 W^-1 W^-T, B_g^2 I,
B_a^2 I) from the sensors' noise densities N and bias random-walk densities
B. Corrections, each a scalar update in the Joseph form, when a sample is
new: the position (three updates), the barometric altitude (on z), the yaw
(the innovation wrapped to (-pi, pi]).

The position fix arrives ``latency`` after it was taken; the filter applies
it by stochastic cloning (Roumeliotis & Burdick, ICRA 2002). The fixes are
taken at known instants (the position sensor's ``start + k / rate``): at
each, after the prediction, the filter clones its position into augmented
states, x_c = p, with P's rows and columns of the clone those of p (P_cc =
P_pp, P_xc = P_xp). A prediction leaves the clone where it is (its row of F
is the identity's): it propagates only the cross-covariance, P_xc <- F P_xc,
while P_cc stays. When the fix arrives, its three scalar updates take H on
the clone (innovation z - x_c, S = P_cc + r), and the gain updates the whole
augmented state (the state now, and the other clones, through their
correlation with the clone); the clone is then no longer used. To the
linearisation this is the update of the fix at the instant it was taken,
carried forward: the filter is consistent at any latency. The clones sit in
``m`` slots (the fix k in slot k mod m), m = ceil(latency rate) + 1 (those
taken within the latency and the one arriving; at most ``MAX_CLONES``): a
slot whose fix was lost (a dropout) is simply taken over by a later clone
(a clone left unused changes nothing of the others). Without latency there
is no clone: the fix's update is on p itself.

The outputs are the twelve states of eq. (7) as the controllers take them
(the Euler-angle rates from the newest gyro sample less its bias) and
``nis_position``, the normalised innovation squared of a position fix (the
sum of its three scalar updates' v^2 / S, chi-square with 3 degrees of
freedom; 0 without a fix).

The law keeps every matrix in its state (no allocation). At fixed offsets
(the prediction's loops compile with them): x, P_xx (15 x 15, row major, its
rows ``ROW`` = 16 apart: a column of padding), a
scratch matrix (F P_xx's rows 0..8, or a correction's column of P), the gain,
the previous IMU sample, cos and sin of phi and theta (computed with the
outputs, the next prediction's), the measurements, the index of the last
fix taken; then, sized by the clones (3 m states), their values, P_xc (15 x
3 m), P_cc (3 m x 3 m) (F P_xc is computed in place, column by column: a
column of the product needs only that column). F's entries that are not 0
or 1 are locals, and the products leave F's zeros out: the sums are those
of the dense product in its order, term for term.
"""
from __future__ import annotations

import math

from controllers.block import LawBlock, NonFiniteInput, compilable

from ..signals import ESTIMATED
from .sensors import sample_index

__all__ = ["ExtendedKalmanFilter", "N_STATE", "MAX_CLONES", "clones_needed", "imu_model",
           "euler_rates", "covariance_of"]

#: the filter's state size
N_STATE = 15
N = N_STATE
#: the row stride of P_xx and of its scratch in the state: 16, a column of
#: padding (always 0), so that the prediction's loop over P's columns has an
#: even count and the C compiler runs it two columns at a time (the same
#: operations on each: the same bits)
ROW = 16
R = ROW
#: the most clones of the position the filter keeps (a latency of 7 fix periods)
MAX_CLONES = 8
NA = N + 3 * MAX_CLONES  # the largest augmented state
#: the offsets in the law's state of its fixed-size parts (constants: the
#: prediction's loops over P_xx and its scratch compile with fixed offsets)
_P = N                # P_xx, row major
_T = _P + R * N       # scratch: F P_xx's rows 0..8, or a correction's column of P and (I - K H)'s
_K = _T + max(9 * R, 2 * NA)  # the gain (at most NA)
_U = _K + NA          # the newest IMU sample: gyro, accelerometer
_HAVE = _U + 6        # 1.0 once an IMU sample is held
_TRIG = _HAVE + 1     # cos phi, sin phi, cos theta, sin theta of the estimate now
_Z = _TRIG + 4        # this step's measurements: position, baro, yaw
_TAKEN = _Z + 5       # the index of the last fix taken
_C = _TAKEN + 1       # the clones: their values, P_xc, P_cc


def clones_needed(latency: float, rate: float) -> int:
    """The clones of the position a fix ``latency`` (s) late at ``rate`` (Hz)
    needs: 0 without latency (the fix is applied to the state it was taken
    of), else ceil(latency rate) + 1 (those taken within the latency, and
    the one arriving)."""
    return 0 if latency == 0 else int(math.ceil(latency * rate - 1e-9)) + 1


def covariance_of(state) -> list[list[float]]:
    """P_xx (15 x 15, the state's order) in the law's ``state`` (a sequence:
    the block's, or one recorded from a run)."""
    return [[float(v) for v in state[_P + R * i:_P + R * i + N]] for i in range(N)]


@compilable
def euler_rates(cph, sph, cth, tth, wx, wy, wz):
    """The Euler-angle rates (rad/s) of the body rates ``w`` (rad/s) at the
    angles phi, theta given by cos phi, sin phi, cos theta and tan theta."""
    return (wx + sph * tth * wy + cph * tth * wz, cph * wy - sph * wz,
            (sph * wy + cph * wz) / cth)


@compilable
def imu_model(cph, sph, cth, sth, cps, sps, wx, wy, wz, fx, fy, fz, g):
    """The prediction's terms at the angles eta (given by their cosines and
    sines) for the body rates ``w`` and specific force ``f``: R (9, row
    major); dR/dphi f, dR/dtheta f (3 each), dR/dpsi f's x and y (its z is
    0); W^-1's entries (0, 1), (0, 2), (2, 1), (2, 2) (the others are 0, 1,
    cos phi and -sin phi); d(W^-1 w)/dphi (3), d(W^-1 w)/dtheta's first and
    third (its second is 0); the acceleration R f - g e3 (3); the
    Euler-angle rates W^-1 w (3). 32 values."""
    r00, r01, r02 = cth * cps, sph * sth * cps - cph * sps, cph * sth * cps + sph * sps
    r10, r11, r12 = cth * sps, sph * sth * sps + cph * cps, cph * sth * sps - sph * cps
    r20, r21, r22 = -sth, sph * cth, cph * cth
    tth, u = sth / cth, sph * wy + cph * wz
    w01, w02, w21, w22 = sph * tth, cph * tth, sph / cth, cph / cth
    return (r00, r01, r02, r10, r11, r12, r20, r21, r22,
            r02 * fy + (cph * sps - sph * sth * cps) * fz,
            r12 * fy - (sph * sth * sps + cph * cps) * fz,
            r22 * fy - r21 * fz,
            cps * (-sth * fx + sph * cth * fy + cph * cth * fz),
            sps * (-sth * fx + sph * cth * fy + cph * cth * fz),
            -cth * fx - sph * sth * fy - cph * sth * fz,
            -r10 * fx - r11 * fy - r12 * fz, r00 * fx + r01 * fy + r02 * fz,
            w01, w02, w21, w22,
            cph * tth * wy - sph * tth * wz, -sph * wy - cph * wz, (cph * wy - sph * wz) / cth,
            u / (cth * cth), u * sth / (cth * cth),
            r00 * fx + r01 * fy + r02 * fz, r10 * fx + r11 * fy + r12 * fz,
            r20 * fx + r21 * fy + r22 * fz - g,
            wx + w01 * wy + w02 * wz, cph * wy - sph * wz, w21 * wy + w22 * wz)


def ekf(c, s, t, gyro_x, gyro_y, gyro_z, accel_x, accel_y, accel_z, imu_new, pos_x, pos_y,
        pos_z, pos_new, baro_z, baro_new, yaw, yaw_new):
    """The law of :class:`ExtendedKalmanFilter` (the module docstring)."""
    dt, m, g, qa, qg, qbg, qba, rp, rb, ry, start, period, latency = c
    n3 = 3 * m  # the clones' states
    na = N + n3  # the augmented state: x, then the m clones of the position
    xo = _C + n3  # P_xc (N x n3), P_cc (n3 x n3), row major
    co = xo + N * n3
    if not math.isfinite(gyro_x + gyro_y + gyro_z + accel_x + accel_y + accel_z + imu_new + pos_x
                         + pos_y + pos_z + pos_new + baro_z + baro_new + yaw + yaw_new):
        raise NonFiniteInput("ExtendedKalmanFilter", gyro_x, gyro_y, gyro_z, accel_x, accel_y,
                             accel_z, imu_new, pos_x, pos_y, pos_z, pos_new, baro_z, baro_new,
                             yaw, yaw_new)
    if imu_new != 0.0 and s[_HAVE] != 0.0:  # predict: F's blocks unrolled into locals
        cph, sph, cth, sth = s[_TRIG], s[_TRIG + 1], s[_TRIG + 2], s[_TRIG + 3]
        (r00, r01, r02, r10, r11, r12, r20, r21, r22, d00, d10, d20, d01, d11, d21, d02, d12,
         w01, w02, w21, w22, m0, m1, m2, n0, n2, a0, a1, a2, e0, e1, e2) = imu_model(
            cph, sph, cth, sth, math.cos(s[8]), math.sin(s[8]),
            0.5 * (s[_U] + gyro_x) - s[9], 0.5 * (s[_U + 1] + gyro_y) - s[10],
            0.5 * (s[_U + 2] + gyro_z) - s[11], accel_x - s[12], accel_y - s[13],
            accel_z - s[14], g)
        # F is the identity but: p from v (dt); v from eta (d dt) and from b_a
        # (b = -R dt); eta from eta (f; psi's column is the identity's, theta's
        # diagonal 1) and from b_g (c = -W^-1 dt). Its terms that are 0 are left out.
        d00, d10, d20, d01, d11, d21, d02, d12 = (d00 * dt, d10 * dt, d20 * dt, d01 * dt,
                                                  d11 * dt, d21 * dt, d02 * dt, d12 * dt)
        b00, b01, b02, b10, b11, b12, b20, b21, b22 = (
            -r00 * dt, -r01 * dt, -r02 * dt, -r10 * dt, -r11 * dt, -r12 * dt, -r20 * dt,
            -r21 * dt, -r22 * dt)
        f66, f76, f86, f67, f87 = 1.0 + m0 * dt, m1 * dt, m2 * dt, n0 * dt, n2 * dt
        c01, c02, c11, c12, c21, c22 = (-w01 * dt, -w02 * dt, -cph * dt, sph * dt, -w21 * dt,
                                        -w22 * dt)
        s[0], s[1], s[2] = s[0] + s[3] * dt, s[1] + s[4] * dt, s[2] + s[5] * dt
        s[3], s[4], s[5] = s[3] + a0 * dt, s[4] + a1 * dt, s[5] + a2 * dt
        s[6], s[7], s[8] = s[6] + e0 * dt, s[7] + e1 * dt, s[8] + e2 * dt
        for j in range(R):  # T = F P on rows 0..8 (F's rows 9.. are the identity's)
            o = _P + j
            q0, q1, q2, q3, q4, q5, q6, q7 = (s[o], s[o + R], s[o + 2 * R], s[o + 3 * R],
                                              s[o + 4 * R], s[o + 5 * R], s[o + 6 * R],
                                              s[o + 7 * R])
            q8, q9, q10, q11, q12, q13, q14 = (s[o + 8 * R], s[o + 9 * R], s[o + 10 * R],
                                               s[o + 11 * R], s[o + 12 * R], s[o + 13 * R],
                                               s[o + 14 * R])
            o = _T + j
            s[o], s[o + R], s[o + 2 * R] = q0 + dt * q3, q1 + dt * q4, q2 + dt * q5
            s[o + 3 * R] = q3 + d00 * q6 + d01 * q7 + d02 * q8 + b00 * q12 + b01 * q13 + b02 * q14
            s[o + 4 * R] = q4 + d10 * q6 + d11 * q7 + d12 * q8 + b10 * q12 + b11 * q13 + b12 * q14
            s[o + 5 * R] = q5 + d20 * q6 + d21 * q7 + b20 * q12 + b21 * q13 + b22 * q14
            s[o + 6 * R] = f66 * q6 + f67 * q7 - dt * q9 + c01 * q10 + c02 * q11
            s[o + 7 * R] = f76 * q6 + q7 + c11 * q10 + c12 * q11
            s[o + 8 * R] = f86 * q6 + f87 * q7 + q8 + c21 * q10 + c22 * q11
        for j in range(n3):  # P_xc = F P_xc in place, the same rows of F (unrolled)
            o = xo + j
            q0, q1, q2, q3, q4, q5, q6, q7 = (s[o], s[o + n3], s[o + 2 * n3], s[o + 3 * n3],
                                              s[o + 4 * n3], s[o + 5 * n3], s[o + 6 * n3],
                                              s[o + 7 * n3])
            q8, q9, q10, q11, q12, q13, q14 = (s[o + 8 * n3], s[o + 9 * n3], s[o + 10 * n3],
                                               s[o + 11 * n3], s[o + 12 * n3], s[o + 13 * n3],
                                               s[o + 14 * n3])
            s[o], s[o + n3], s[o + 2 * n3] = q0 + dt * q3, q1 + dt * q4, q2 + dt * q5
            s[o + 3 * n3] = q3 + d00 * q6 + d01 * q7 + d02 * q8 + b00 * q12 + b01 * q13 + b02 * q14
            s[o + 4 * n3] = q4 + d10 * q6 + d11 * q7 + d12 * q8 + b10 * q12 + b11 * q13 + b12 * q14
            s[o + 5 * n3] = q5 + d20 * q6 + d21 * q7 + b20 * q12 + b21 * q13 + b22 * q14
            s[o + 6 * n3] = f66 * q6 + f67 * q7 - dt * q9 + c01 * q10 + c02 * q11
            s[o + 7 * n3] = f76 * q6 + q7 + c11 * q10 + c12 * q11
            s[o + 8 * n3] = f86 * q6 + f87 * q7 + q8 + c21 * q10 + c22 * q11
        # P = T F^T, symmetric: its upper triangle on rows 0..8 (the same
        # terms, T's row for P's column), mirrored; its columns 9.. are T's
        for i in range(9):
            o, p, col = _T + R * i, _P + R * i, _P + i
            t0, t1, t2, t3, t4, t5, t6, t7 = (s[o], s[o + 1], s[o + 2], s[o + 3], s[o + 4],
                                              s[o + 5], s[o + 6], s[o + 7])
            t8, t9, t10, t11, t12, t13, t14 = (s[o + 8], s[o + 9], s[o + 10], s[o + 11],
                                               s[o + 12], s[o + 13], s[o + 14])
            if i == 0:
                s[p] = t0 + t3 * dt
            if i <= 1:
                s[p + 1] = s[col + R] = t1 + t4 * dt
            if i <= 2:
                s[p + 2] = s[col + 2 * R] = t2 + t5 * dt
            if i <= 3:
                s[p + 3] = s[col + 3 * R] = (t3 + t6 * d00 + t7 * d01 + t8 * d02 + t12 * b00
                                           + t13 * b01 + t14 * b02)
            if i <= 4:
                s[p + 4] = s[col + 4 * R] = (t4 + t6 * d10 + t7 * d11 + t8 * d12 + t12 * b10
                                           + t13 * b11 + t14 * b12)
            if i <= 5:
                s[p + 5] = s[col + 5 * R] = (t5 + t6 * d20 + t7 * d21 + t12 * b20 + t13 * b21
                                           + t14 * b22)
            if i <= 6:
                s[p + 6] = s[col + 6 * R] = t6 * f66 + t7 * f67 - t9 * dt + t10 * c01 + t11 * c02
            if i <= 7:
                s[p + 7] = s[col + 7 * R] = t6 * f76 + t7 + t10 * c11 + t11 * c12
            s[p + 8] = s[col + 8 * R] = t6 * f86 + t7 * f87 + t8 + t10 * c21 + t11 * c22
            for j in range(9, N):
                s[p + j] = s[col + R * j] = s[o + j]
        qgdt = qg * dt  # + Q; W^-1 W^-T's entries, its rows' products in order
        u00, u01, u02 = 1.0 + w01 * w01 + w02 * w02, w01 * cph + w02 * -sph, w01 * w21 + w02 * w22
        u11, u12, u22 = cph * cph + -sph * -sph, cph * w21 + -sph * w22, w21 * w21 + w22 * w22
        for i in range(3):
            s[_P + R * (3 + i) + 3 + i] += qa * dt
            s[_P + R * (9 + i) + 9 + i] += qbg * dt
            s[_P + R * (12 + i) + 12 + i] += qba * dt
        o = _P + 6 * R + 6
        s[o] += qgdt * u00
        s[o + 1] += qgdt * u01
        s[o + R] += qgdt * u01
        s[o + 2] += qgdt * u02
        s[o + 2 * R] += qgdt * u02
        s[o + R + 1] += qgdt * u11
        s[o + R + 2] += qgdt * u12
        s[o + 2 * R + 1] += qgdt * u12
        s[o + 2 * R + 2] += qgdt * u22
    if imu_new != 0.0:
        s[_U], s[_U + 1], s[_U + 2] = gyro_x, gyro_y, gyro_z
        s[_U + 3], s[_U + 4], s[_U + 5], s[_HAVE] = accel_x, accel_y, accel_z, 1.0
    s[_Z], s[_Z + 1], s[_Z + 2], s[_Z + 3], s[_Z + 4] = pos_x, pos_y, pos_z, baro_z, yaw
    if m > 0 and t >= start - 1e-9 and sample_index(t, start, period) != s[_TAKEN]:
        k = sample_index(t, start, period)  # a fix is taken now: clone p into slot k % m
        s[_TAKEN] = k
        a = 3 * (k % m)
        s[_C + a], s[_C + a + 1], s[_C + a + 2] = s[0], s[1], s[2]
        for e in range(3):  # P_xc's columns of the clone: P_xx's of p
            for i in range(N):
                s[xo + n3 * i + a + e] = s[_P + R * i + e]
        for e in range(3):  # P_cc's rows of the clone, P_xc's rows of p, and mirrored
            for j in range(n3):
                s[co + n3 * (a + e) + j] = s[xo + n3 * e + j]
                s[co + n3 * j + a + e] = s[xo + n3 * e + j]
    fix = 0  # the fix arriving now, taken latency ago: its clone (p itself without latency)
    if m > 0 and pos_new != 0.0:
        fix = 3 * (sample_index(t - latency, start, period) % m)
    nis = 0.0
    for q in range(5):
        if (pos_new if q < 3 else (baro_new if q == 3 else yaw_new)) == 0.0:
            continue
        h = (q if m == 0 else N + fix + q) if q < 3 else (2 if q == 3 else 8)  # in x, clones
        v = s[_Z + q] - s[h if h < N else _C + h - N]
        v = math.atan2(math.sin(v), math.cos(v)) if q == 4 else v  # the yaw wrapped
        r = rp if q < 3 else (rb if q == 3 else ry)
        for i in range(na):  # P's column h (= its row h), from its blocks
            if i < N:
                s[_T + i] = s[_P + R * i + h] if h < N else s[xo + n3 * i + h - N]
            else:
                s[_T + i] = s[xo + n3 * h + i - N] if h < N else s[co + n3 * (i - N) + h - N]
        S = s[_T + h] + r
        for i in range(N):  # the gain updates the whole augmented state
            s[_K + i] = s[_T + i] / S
            s[i] += s[_K + i] * v
        for i in range(N, na):
            s[_K + i] = s[_T + i] / S
            s[_C + i - N] += s[_K + i] * v
        for i in range(na):  # (I - K H) P's column h
            s[_T + NA + i] = s[_T + i] - s[_K + i] * s[_T + h]
        # Joseph form (I - K H) P (I - K H)^T + K r K^T, block by block, symmetric
        for i in range(N):
            for j in range(i, N):
                acc = (s[_P + R * i + j] - s[_K + i] * s[_T + j] - s[_T + NA + i] * s[_K + j]
                       + r * s[_K + i] * s[_K + j])
                s[_P + R * i + j] = acc
                s[_P + R * j + i] = acc
            for j in range(N, na):
                o = xo + n3 * i + j - N
                s[o] = (s[o] - s[_K + i] * s[_T + j] - s[_T + NA + i] * s[_K + j]
                        + r * s[_K + i] * s[_K + j])
        for i in range(N, na):
            for j in range(i, na):
                o = co + n3 * (i - N) + j - N
                acc = (s[o] - s[_K + i] * s[_T + j] - s[_T + NA + i] * s[_K + j]
                       + r * s[_K + i] * s[_K + j])
                s[o] = acc
                s[co + n3 * (j - N) + i - N] = acc
        nis += v * v / S if q < 3 else 0.0
    cph, sph, cth, sth = math.cos(s[6]), math.sin(s[6]), math.cos(s[7]), math.sin(s[7])
    s[_TRIG], s[_TRIG + 1], s[_TRIG + 2], s[_TRIG + 3] = cph, sph, cth, sth  # the next predict's
    phi_dot, theta_dot, psi_dot = euler_rates(cph, sph, cth, math.tan(s[7]), s[_U] - s[9],
                                              s[_U + 1] - s[10], s[_U + 2] - s[11])
    return (s[0], s[1], s[2], s[6], s[7], s[8], s[3], s[4], s[5], phi_dot, theta_dot, psi_dot,
            nis)


class ExtendedKalmanFilter(LawBlock):
    """The EKF of the module docstring as a block.

    Parameters
    ----------
    dt : the block's step (s); the position latency is a whole number of them
    imu_rate : Hz (the prediction's dt is 1 / imu_rate)
    latency : the position fix's latency (s)
    g : gravity (m/s^2)
    gyro_noise_density, accel_noise_density : rad/s/sqrt(Hz), m/s^2/sqrt(Hz)
    gyro_bias_walk, accel_bias_walk : the biases' random-walk densities
        (rad/s/sqrt(s), m/s^2/sqrt(s))
    position_std, baro_std, yaw_std : the measurements' standard deviations
        (m, m, rad)
    position_rate : the position sensor's rate (Hz): its fixes are taken at
        ``position_start`` + k / ``position_rate`` (s), the instants the
        filter clones its position at
    initial : the twelve states of eq. (7) at the start (the estimate's
        start: position, angles, velocity; the biases start at 0)
    std_position_0, std_velocity_0, std_angle_0, std_gyro_bias_0,
    std_accel_bias_0 : the initial covariance's standard deviations (>= 0)
    """

    inputs = ("gyro_x", "gyro_y", "gyro_z", "accel_x", "accel_y", "accel_z", "imu_new",
              "pos_x", "pos_y", "pos_z", "pos_new", "baro_z", "baro_new", "yaw", "yaw_new")
    outputs = ESTIMATED + ("nis_position",)
    law = staticmethod(ekf)

    def __init__(self, dt: float, imu_rate: float, latency: float, g: float,
                 gyro_noise_density: float, accel_noise_density: float, gyro_bias_walk: float,
                 accel_bias_walk: float, position_std: float, baro_std: float, yaw_std: float,
                 position_rate: float = 20.0, position_start: float = 0.0,
                 initial: tuple = (0.0,) * 12, std_position_0: float = 0.05,
                 std_velocity_0: float = 0.05, std_angle_0: float = 0.02,
                 std_gyro_bias_0: float = 1.7e-3, std_accel_bias_0: float = 0.05):
        named = dict(dt=dt, imu_rate=imu_rate, g=g, position_rate=position_rate)
        noise = dict(std_position_0=std_position_0, std_velocity_0=std_velocity_0,
                     std_angle_0=std_angle_0, std_gyro_bias_0=std_gyro_bias_0,
                     std_accel_bias_0=std_accel_bias_0, latency=latency,
                     gyro_noise_density=gyro_noise_density,
                     accel_noise_density=accel_noise_density, gyro_bias_walk=gyro_bias_walk,
                     accel_bias_walk=accel_bias_walk, position_std=position_std,
                     baro_std=baro_std, yaw_std=yaw_std)
        for name, v in {**named, **noise}.items():
            if not (isinstance(v, (int, float)) and math.isfinite(v)
                    and (v >= 0 if name in noise else v > 0)):
                raise ValueError(f"{name} must be {'>=' if name in noise else '>'} 0, got {v!r}")
        for name in ("position_std", "baro_std", "yaw_std"):
            if noise[name] == 0:
                raise ValueError(f"{name} must be > 0 (a measurement with no noise), got 0")
        delay = round(latency / dt)
        if abs(delay * dt - latency) > 1e-9 * max(1.0, latency):
            raise ValueError(f"latency must be a multiple of the step {dt:g} s, got {latency!r}")
        if len(initial) != 12 or not all(math.isfinite(v) for v in initial):
            raise ValueError(f"initial must be the twelve finite states, got {initial!r}")
        if not (isinstance(position_start, (int, float)) and math.isfinite(position_start)):
            raise ValueError(f"position_start must be finite, got {position_start!r}")
        self.clones = clones_needed(latency, position_rate)
        if self.clones > MAX_CLONES:
            raise ValueError(f"latency {latency!r} s at position_rate {position_rate!r} Hz needs "
                             f"{self.clones} clones of the position; at most {MAX_CLONES}")
        self.delay_steps = int(delay)
        self.q = (accel_noise_density ** 2, gyro_noise_density ** 2, gyro_bias_walk ** 2,
                  accel_bias_walk ** 2)
        self.r = (position_std ** 2, baro_std ** 2, yaw_std ** 2)
        x0 = [float(v) for v in initial[0:3] + initial[6:9] + initial[3:6]] + [0.0] * 6
        std0 = ([std_position_0] * 3 + [std_velocity_0] * 3 + [std_angle_0] * 3
                + [std_gyro_bias_0] * 3 + [std_accel_bias_0] * 3)
        self.x0, self.P0 = tuple(x0), tuple(v * v for v in std0)
        n3 = 3 * self.clones
        state = x0 + [0.0] * (_C - N + n3 * (1 + N + n3))
        for i in range(N):
            state[_P + R * i + i] = std0[i] ** 2
        state[_TRIG:_TRIG + 4] = (math.cos(x0[6]), math.sin(x0[6]), math.cos(x0[7]),
                                  math.sin(x0[7]))
        state[_TAKEN] = -1.0  # no fix taken yet
        self.bind((1.0 / imu_rate, self.clones, float(g), *self.q, *self.r,
                   float(position_start), 1.0 / position_rate, float(latency)), state)

    def covariance(self) -> list[list[float]]:
        """The filter's covariance now (15 x 15, the state's order)."""
        return covariance_of(self.state)

    def estimate(self) -> list[float]:
        """The filter's state now: p, v, eta, b_g, b_a (15)."""
        return list(self.state[:N])
