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
(the innovation wrapped to (-pi, pi]). The position fix arrives ``latency``
after it was taken: its innovation is taken against the estimate of that
time, kept in a ring of the last steps' estimated positions (which every
correction shifts as it shifts the current one), and applied to the current
state (the delayed-measurement update of a state buffer). The outputs are
the twelve states of eq. (7) as the controllers take them (the Euler-angle
rates from the newest gyro sample less its bias) and ``nis_position``, the
normalised innovation squared of a position fix (the sum of its three
scalar updates' v^2 / S, chi-square with 3 degrees of freedom; 0 without a
fix).

The law keeps every matrix in its state (no allocation): x, P, F, a
scratch matrix, the gain, the model's terms, the previous IMU sample, the
measurements and the ring.
"""
from __future__ import annotations

import math

from controllers.block import LawBlock, NonFiniteInput, compilable

from ..signals import ESTIMATED

__all__ = ["ExtendedKalmanFilter", "N_STATE", "imu_model", "euler_rates"]

#: the filter's state size, and the offsets of its parts in the law's state
N_STATE = 15
N = N_STATE
_P = N                # the covariance, row major
_F = _P + N * N       # the transition Jacobian
_T = _F + N * N       # scratch
_K = _T + N * N       # the gain
_W = _K + N           # the model's terms (imu_model's 39 values)
_U = _W + 39          # the newest IMU sample: gyro, accelerometer
_HAVE = _U + 6        # 1.0 once an IMU sample is held
_Z = _HAVE + 1        # this step's measurements: position, baro, yaw
_COUNT = _Z + 5       # steps so far (the ring's write position)
_RING = _COUNT + 1    # the last delay + 1 steps' estimated positions


@compilable
def euler_rates(phi, theta, wx, wy, wz):
    """The Euler-angle rates (rad/s) of the body rates ``w`` at ``phi``, ``theta``."""
    cph, sph = math.cos(phi), math.sin(phi)
    cth, tth = math.cos(theta), math.tan(theta)
    return (wx + sph * tth * wy + cph * tth * wz, cph * wy - sph * wz,
            (sph * wy + cph * wz) / cth)


@compilable
def imu_model(phi, theta, psi, wx, wy, wz, fx, fy, fz, g):
    """The prediction's terms at ``eta`` for the body rates ``w`` and specific
    force ``f``: R (9, row major); dR/dphi f, dR/dtheta f, dR/dpsi f (3
    each); W^-1 (9, row major); d(W^-1 w)/dphi, d(W^-1 w)/dtheta (3 each);
    the acceleration R f - g e3 (3); the Euler-angle rates W^-1 w (3)."""
    cph, sph = math.cos(phi), math.sin(phi)
    cth, sth = math.cos(theta), math.sin(theta)
    cps, sps = math.cos(psi), math.sin(psi)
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
            -r10 * fx - r11 * fy - r12 * fz, r00 * fx + r01 * fy + r02 * fz, 0.0,
            1.0, w01, w02, 0.0, cph, -sph, 0.0, w21, w22,
            cph * tth * wy - sph * tth * wz, -sph * wy - cph * wz, (cph * wy - sph * wz) / cth,
            u / (cth * cth), 0.0, u * sth / (cth * cth),
            r00 * fx + r01 * fy + r02 * fz, r10 * fx + r11 * fy + r12 * fz,
            r20 * fx + r21 * fy + r22 * fz - g,
            wx + w01 * wy + w02 * wz, cph * wy - sph * wz, w21 * wy + w22 * wz)


def ekf(c, s, t, gyro_x, gyro_y, gyro_z, accel_x, accel_y, accel_z, imu_new, pos_x, pos_y,
        pos_z, pos_new, baro_z, baro_new, yaw, yaw_new):
    """The law of :class:`ExtendedKalmanFilter` (the module docstring)."""
    dt, delay, g, qa, qg, qbg, qba, rp, rb, ry = c
    if not math.isfinite(gyro_x + gyro_y + gyro_z + accel_x + accel_y + accel_z + imu_new + pos_x
                         + pos_y + pos_z + pos_new + baro_z + baro_new + yaw + yaw_new):
        raise NonFiniteInput("ExtendedKalmanFilter", gyro_x, gyro_y, gyro_z, accel_x, accel_y,
                             accel_z, imu_new, pos_x, pos_y, pos_z, pos_new, baro_z, baro_new,
                             yaw, yaw_new)
    if imu_new != 0.0 and s[_HAVE] != 0.0:  # predict: the model's 39 terms unrolled into s
        (s[_W], s[_W + 1], s[_W + 2], s[_W + 3], s[_W + 4], s[_W + 5], s[_W + 6], s[_W + 7],
         s[_W + 8], s[_W + 9], s[_W + 10], s[_W + 11], s[_W + 12], s[_W + 13], s[_W + 14],
         s[_W + 15], s[_W + 16], s[_W + 17], s[_W + 18], s[_W + 19], s[_W + 20], s[_W + 21],
         s[_W + 22], s[_W + 23], s[_W + 24], s[_W + 25], s[_W + 26], s[_W + 27], s[_W + 28],
         s[_W + 29], s[_W + 30], s[_W + 31], s[_W + 32], s[_W + 33], s[_W + 34], s[_W + 35],
         s[_W + 36], s[_W + 37], s[_W + 38]) = imu_model(
            s[6], s[7], s[8], 0.5 * (s[_U] + gyro_x) - s[9], 0.5 * (s[_U + 1] + gyro_y) - s[10],
            0.5 * (s[_U + 2] + gyro_z) - s[11], accel_x - s[12], accel_y - s[13],
            accel_z - s[14], g)
        for i in range(3):  # F's entries off the identity that vary (F, docstring)
            for j in range(3):
                s[_F + N * (3 + i) + 6 + j] = s[_W + 9 + 3 * j + i] * dt
                s[_F + N * (3 + i) + 12 + j] = -s[_W + 3 * i + j] * dt
                s[_F + N * (6 + i) + 9 + j] = -s[_W + 18 + 3 * i + j] * dt
            s[_F + N * (6 + i) + 6] = (1.0 if i == 0 else 0.0) + s[_W + 27 + i] * dt
            s[_F + N * (6 + i) + 7] = (1.0 if i == 1 else 0.0) + s[_W + 30 + i] * dt
            s[_F + N * (6 + i) + 8] = 1.0 if i == 2 else 0.0
            s[i] += s[3 + i] * dt
            s[3 + i] += s[_W + 33 + i] * dt
            s[6 + i] += s[_W + 36 + i] * dt
        # T = F P on rows 0..8 (F's rows 9.. are the identity's): each row block
        # (p, v, eta) over F's nonzero columns only, in the order of a full product
        for j in range(N):
            for i in range(3):
                s[_T + N * i + j] = s[_P + N * i + j] + dt * s[_P + N * (3 + i) + j]
                acc = s[_P + N * (3 + i) + j]
                for k in range(3):
                    acc += s[_F + N * (3 + i) + 6 + k] * s[_P + N * (6 + k) + j]
                for k in range(3):
                    acc += s[_F + N * (3 + i) + 12 + k] * s[_P + N * (12 + k) + j]
                s[_T + N * (3 + i) + j] = acc
                acc = 0.0
                for k in range(6, 12):
                    acc += s[_F + N * (6 + i) + k] * s[_P + N * k + j]
                s[_T + N * (6 + i) + j] = acc
        # P = T F^T, symmetric: its upper triangle on rows 0..8, mirrored; the
        # columns 9.. are T's (F's rows 9.. are the identity's), the rest is P's
        for i in range(9):
            for j in range(i, 9):
                if j < 3:
                    acc = s[_T + N * i + j] + s[_T + N * i + 3 + j] * dt
                elif j < 6:
                    acc = s[_T + N * i + j]
                    for k in range(3):
                        acc += s[_T + N * i + 6 + k] * s[_F + N * j + 6 + k]
                    for k in range(3):
                        acc += s[_T + N * i + 12 + k] * s[_F + N * j + 12 + k]
                else:
                    acc = 0.0
                    for k in range(6, 12):
                        acc += s[_T + N * i + k] * s[_F + N * j + k]
                s[_P + N * i + j] = acc
                s[_P + N * j + i] = acc
            for j in range(9, N):
                s[_P + N * i + j] = s[_T + N * i + j]
                s[_P + N * j + i] = s[_T + N * i + j]
        for i in range(3):  # + Q
            s[_P + N * (3 + i) + 3 + i] += qa * dt
            s[_P + N * (9 + i) + 9 + i] += qbg * dt
            s[_P + N * (12 + i) + 12 + i] += qba * dt
            for j in range(3):
                acc = 0.0
                for k in range(3):
                    acc += s[_W + 18 + 3 * i + k] * s[_W + 18 + 3 * j + k]
                s[_P + N * (6 + i) + 6 + j] += qg * dt * acc
    if imu_new != 0.0:
        s[_U], s[_U + 1], s[_U + 2] = gyro_x, gyro_y, gyro_z
        s[_U + 3], s[_U + 4], s[_U + 5], s[_HAVE] = accel_x, accel_y, accel_z, 1.0
    w = _RING + 3 * (int(s[_COUNT]) % (delay + 1))
    s[w], s[w + 1], s[w + 2] = s[0], s[1], s[2]
    old = _RING + 3 * ((int(s[_COUNT]) + 1) % (delay + 1))  # the estimate of delay steps ago
    s[_COUNT] += 1.0
    s[_Z], s[_Z + 1], s[_Z + 2], s[_Z + 3], s[_Z + 4] = pos_x, pos_y, pos_z, baro_z, yaw
    nis = 0.0
    for m in range(5):
        if (pos_new if m < 3 else (baro_new if m == 3 else yaw_new)) == 0.0:
            continue
        h = m if m < 3 else (2 if m == 3 else 8)
        v = s[_Z + m] - (s[old + m] if m < 3 else s[h])
        v = math.atan2(math.sin(v), math.cos(v)) if m == 4 else v  # the yaw wrapped
        r = rp if m < 3 else (rb if m == 3 else ry)
        S = s[_P + N * h + h] + r
        for i in range(N):
            s[_K + i] = s[_P + N * i + h] / S
            s[i] += s[_K + i] * v
        for i in range(N):  # P's row h, and (I - K H) P's column h
            s[_T + i] = s[_P + N * h + i]
        for i in range(N):
            s[_T + N + i] = s[_P + N * i + h] - s[_K + i] * s[_T + h]
        for i in range(N):  # Joseph form (I - K H) P (I - K H)^T + K r K^T, symmetric
            for j in range(i, N):
                acc = (s[_P + N * i + j] - s[_K + i] * s[_T + j] - s[_T + N + i] * s[_K + j]
                       + r * s[_K + i] * s[_K + j])
                s[_P + N * i + j] = acc
                s[_P + N * j + i] = acc
        for e in range(delay + 1):
            for a in range(3):
                s[_RING + 3 * e + a] += s[_K + a] * v
        nis += v * v / S if m < 3 else 0.0
    phi_dot, theta_dot, psi_dot = euler_rates(s[6], s[7], s[_U] - s[9], s[_U + 1] - s[10],
                                              s[_U + 2] - s[11])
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
                 initial: tuple = (0.0,) * 12, std_position_0: float = 0.05,
                 std_velocity_0: float = 0.05, std_angle_0: float = 0.02,
                 std_gyro_bias_0: float = 1.7e-3, std_accel_bias_0: float = 0.05):
        named = dict(dt=dt, imu_rate=imu_rate, g=g)
        noise = dict(std_position_0=std_position_0, std_velocity_0=std_velocity_0,
                     std_angle_0=std_angle_0, std_gyro_bias_0=std_gyro_bias_0,
                     std_accel_bias_0=std_accel_bias_0, latency=latency, gyro_noise_density=gyro_noise_density,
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
        self.delay_steps = int(delay)
        self.q = (accel_noise_density ** 2, gyro_noise_density ** 2, gyro_bias_walk ** 2,
                  accel_bias_walk ** 2)
        self.r = (position_std ** 2, baro_std ** 2, yaw_std ** 2)
        x0 = [float(v) for v in initial[0:3] + initial[6:9] + initial[3:6]] + [0.0] * 6
        std0 = ([std_position_0] * 3 + [std_velocity_0] * 3 + [std_angle_0] * 3
                + [std_gyro_bias_0] * 3 + [std_accel_bias_0] * 3)
        self.x0, self.P0 = tuple(x0), tuple(v * v for v in std0)
        state = x0 + [0.0] * (_RING - N) + x0[0:3] * (delay + 1)
        for i in range(N):
            state[_P + N * i + i] = std0[i] ** 2
        self.bind((1.0 / imu_rate, int(delay), float(g), *self.q, *self.r), state)

    def covariance(self) -> list[list[float]]:
        """The filter's covariance now (15 x 15, the state's order)."""
        return [list(self.state[_P + N * i:_P + N * (i + 1)]) for i in range(N)]

    def estimate(self) -> list[float]:
        """The filter's state now: p, v, eta, b_g, b_a (15)."""
        return list(self.state[:N])
