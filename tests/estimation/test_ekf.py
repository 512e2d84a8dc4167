"""The EKF law against filterpy's ExtendedKalmanFilter on the same recorded
measurements (the same model written again with numpy: the rotation as a
matrix product, W^-1 by matrix inversion, the Jacobian by complex-step
differentiation), and the in-loop filter against its replay; the block's
checks."""
from __future__ import annotations

import math

import numpy as np
import pytest
from filterpy.kalman import ExtendedKalmanFilter as FilterpyEKF

from controllers.block import NonFiniteInput
from cosim.estimation.ekf import ExtendedKalmanFilter
from cosim.scenario import estimator_block
from cosim.signals import ESTIMATED

INPUTS = ExtendedKalmanFilter.inputs


def rotation(eta):
    """Rz(psi) Ry(theta) Rx(phi) as a product of the three elementary rotations."""
    phi, theta, psi = eta
    c, s = np.cos, np.sin
    rx = np.array([[1, 0, 0], [0, c(phi), -s(phi)], [0, s(phi), c(phi)]])
    ry = np.array([[c(theta), 0, s(theta)], [0, 1, 0], [-s(theta), 0, c(theta)]])
    rz = np.array([[c(psi), -s(psi), 0], [s(psi), c(psi), 0], [0, 0, 1]])
    return rz @ ry @ rx


def euler_rates_matrix(eta):
    """W^-1: the inverse of the matrix W that maps the Euler-angle rates to the body rates."""
    phi, theta = eta[0], eta[1]
    c, s = np.cos, np.sin
    w = np.array([[1, 0, -s(theta)], [0, c(phi), s(phi) * c(theta)],
                  [0, -s(phi), c(phi) * c(theta)]])
    return np.linalg.inv(w)


def step(x, u, dt, g):
    """One Euler step of the kinematics with the IMU's u (gyro, accelerometer) less the biases."""
    p, v, eta, bg, ba = x[0:3], x[3:6], x[6:9], x[9:12], x[12:15]
    acc = rotation(eta) @ (u[3:6] - ba) - np.array([0.0, 0.0, g])
    return np.concatenate([p + v * dt, v + acc * dt, eta + euler_rates_matrix(eta) @ (u[0:3] - bg)
                           * dt, bg, ba])


def jacobian(x, u, dt, g, h=1e-30):
    """d step / dx by complex-step differentiation (exact to rounding)."""
    cols = []
    for k in range(15):
        xc = x.astype(complex)
        xc[k] += 1j * h
        cols.append(step(xc, u, dt, g).imag / h)
    return np.array(cols).T


class Oracle(FilterpyEKF):
    """filterpy's EKF with the law's model: predict_x is the step above on
    the first 15 states (the clones of the position stay)."""

    def predict_x(self, u=0):
        self.x[:15] = step(self.x[:15, 0], u, self.dt, self.g)[:, None]

    def resize(self, J):
        """x, P to J x, J P J^T (a clone added, or states dropped)."""
        self.x, self.P = J @ self.x, J @ self.P @ J.T
        self.dim_x, self._I = len(self.x), np.eye(len(self.x))


def wrap(a, b):
    d = a - b
    return np.arctan2(np.sin(d), np.cos(d))


def run_oracle(block, cols):
    """filterpy on the recorded measurements, on the state augmented by a
    clone of the position for each fix that arrives (stochastic cloning):
    the clone added at the row the fix was taken (``delay`` rows before it
    arrives, read from the recording), its innovation against the clone,
    then the clone dropped."""
    (dt, _, g, qa, qg, qbg, qba, rp, rb, ry), delay = block.constants[:10], block.delay_steps
    pos_new, n = cols["pos_new"], len(cols["time"])
    kf = Oracle(dim_x=15, dim_z=3)
    kf.dt, kf.g = dt, g
    kf.x = np.array(block.x0)[:, None]
    kf.P = np.diag(block.P0)
    clones = []  # the arrival rows of the clones x[15:], in order
    u, states, covs, nis = None, [], [], []
    for row in range(n):
        z = {k: cols[k][row] for k in INPUTS}
        new = np.array([z[k] for k in INPUTS[:6]])
        if z["imu_new"] and u is not None:  # the gyro's mean, the newest accelerometer sample
            mean = np.concatenate([0.5 * (u[:3] + new[:3]), new[3:]])
            wi = euler_rates_matrix(kf.x[6:9, 0])
            kf.F = np.eye(kf.dim_x)
            kf.F[:15, :15] = jacobian(kf.x[:15, 0], mean, dt, g)
            kf.Q = np.zeros((kf.dim_x, kf.dim_x))
            kf.Q[:15, :15] = dt * np.diag([0.0] * 3 + [qa] * 3 + [0.0] * 3 + [qbg] * 3 + [qba] * 3)
            kf.Q[6:9, 6:9] = qg * dt * wi @ wi.T
            kf.predict(mean)
        if z["imu_new"]:
            u = new
        if delay and row + delay < n and pos_new[row + delay]:  # a fix that arrives is taken
            kf.resize(np.vstack([np.eye(kf.dim_x), np.eye(3, kf.dim_x)]))
            clones.append(row + delay)
        at = 15 + 3 * clones.index(row) if delay and pos_new[row] else 0
        nis.append(0.0)
        for flag, zv, rows, r, res in (
                ("pos_new", [z["pos_x"], z["pos_y"], z["pos_z"]], [at, at + 1, at + 2], rp,
                 np.subtract),
                ("baro_new", [z["baro_z"]], [2], rb, np.subtract),
                ("yaw_new", [z["yaw"]], [8], ry, wrap)):
            if not z[flag]:
                continue
            H = np.zeros((len(rows), kf.dim_x))
            H[range(len(rows)), rows] = 1.0
            kf.update(np.array(zv)[:, None], lambda x, H=H: H, lambda x, H=H: H @ x,
                      R=np.eye(len(rows)) * r, residual=res)
            if flag == "pos_new":
                y = np.reshape(kf.y, -1)
                nis[-1] = float(y @ np.linalg.solve(kf.S, y))
        if at:  # the clone used: dropped
            keep = [i for i in range(kf.dim_x) if not at <= i < at + 3]
            kf.resize(np.eye(kf.dim_x)[keep])
            clones.remove(row)
        states.append(kf.x[:15, 0].copy())
        covs.append(kf.P[:15, :15].copy())
    return np.array(states), np.array(covs), np.array(nis)


def replay(block, cols):
    """The law stepped over the recorded inputs: its outputs, states and covariances."""
    block.reset()
    outs, states, covs = [], [], []
    for row, t in enumerate(cols["time"]):
        outs.append(block.step(float(t), *(float(cols[k][row]) for k in INPUTS)))
        states.append(block.estimate())
        covs.append(block.covariance())
    return np.array(outs), np.array(states), np.array(covs)


def lose_fixes(cols, latency: float, every: int = 3):
    """The recording with the fixes before ``latency`` (s) and every
    ``every``-th other one lost: the measurements of a filter at ``latency``
    whose fixes are sometimes lost (each fix arrives ``latency`` after a
    sampling instant of the recording's rate)."""
    lost = dict(cols, pos_new=cols["pos_new"].copy())
    fixes = np.flatnonzero(cols["pos_new"])
    early, every_other = cols["time"][fixes] < latency, np.arange(len(fixes)) % every == 1
    lost["pos_new"][fixes[early | every_other]] = 0
    return lost


@pytest.fixture(scope="module")
def replays(estimated_config, estimated_run):
    """By name, ``(block, columns, replay)``: the filter at the recording's
    50 ms latency (two clones); the same measurements to a filter without
    latency (no clone: each fix applied to the state now); and to a filter at
    200 ms (five clones), a third of the fixes lost (their clones unused)."""
    _, cols = estimated_run
    out = {}
    for name, latency, c in (("latency_50ms", 0.05, cols), ("no_latency", 0.0, cols),
                             ("latency_200ms_lost", 0.2, lose_fixes(cols, 0.2))):
        block = estimator_block(estimated_config.replace(sensors__position_latency=latency),
                                "estimated")
        out[name] = block, c, replay(block, c)
    return out


@pytest.fixture(params=["latency_50ms", "no_latency", "latency_200ms_lost"])
def replayed(request, replays):
    return replays[request.param]


def test_the_in_loop_filter_is_its_replay_bit_for_bit(replays):
    block, cols, (outs, _, _) = replays["latency_50ms"]
    assert block.clones == 2 and replays["latency_200ms_lost"][0].clones == 5
    recorded = np.column_stack([cols[k] for k in ESTIMATED + ("nis_position",)])
    assert np.array_equal(outs, recorded)
    assert cols["pos_new"].sum() > 30 and cols["imu_new"].all()


def test_the_filter_matches_filterpy_to_1e_9(replayed):
    block, cols, (outs, states, covs) = replayed
    ref_states, ref_covs, ref_nis = run_oracle(block, cols)
    assert np.abs(states - ref_states).max() < 1e-9
    assert np.abs(covs - ref_covs).max() < 1e-9 * np.abs(ref_covs).max()
    assert np.abs(outs[:, -1] - ref_nis).max() < 1e-9
    assert np.array_equal(covs, covs.transpose(0, 2, 1))  # kept symmetric, bit for bit
    assert np.abs(states[-1, 9:] - states[0, 9:]).max() > 1e-4  # the biases were estimated
    # the estimate follows the truth
    for name in ("x", "y", "z"):
        assert np.sqrt(np.mean((cols[f"{name}_est"] - cols[name]) ** 2)) < 0.02


def test_the_filter_refuses_a_non_finite_input(estimated_config):
    block = estimator_block(estimated_config, "estimated")
    inputs = [0.0] * len(INPUTS)
    inputs[4] = math.nan
    with pytest.raises(NonFiniteInput, match="input accel_y must be finite"):
        block.step(0.0, *inputs)


@pytest.mark.parametrize("change, message", [
    ({"dt": 0.0}, "dt must be > 0"),
    ({"position_std": -1.0}, "position_std must be >= 0"),
    ({"baro_std": 0.0}, "baro_std must be > 0"),
    ({"latency": 0.0015}, "latency must be a multiple of the step"),
    ({"initial": (0.0,) * 11}, "initial must be the twelve finite states"),
    ({"position_start": math.inf}, "position_start must be finite, got inf"),
    ({"latency": 0.351}, r"latency 0.351 s at position_rate 20.0 Hz needs 9 clones .* at most 8"),
])
def test_bad_parameters_are_refused_naming_them(change, message):
    args = dict(dt=1e-3, imu_rate=1000.0, latency=0.05, g=9.81, gyro_noise_density=1e-4,
                accel_noise_density=4e-3, gyro_bias_walk=2e-6, accel_bias_walk=1e-4,
                position_std=0.01, baro_std=0.1, yaw_std=0.02)
    with pytest.raises(ValueError, match=message):
        ExtendedKalmanFilter(**{**args, **change})
