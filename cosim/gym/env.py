"""``quadcosim/Track-v0``: trajectory tracking with the plant FMU as a Gymnasium environment.

The policy replaces the outer loop of Fig. 3 (:mod:`cosim.gym.diagram`):
each step it gives the inner loops' set points, the attitude SMC keeps the
attitude and the allocation turns the thrust and the torques into rotor
speeds for the FMU. One environment step is one controller sample
(``[simulation] controller_period`` communication steps); the scenario's
sources (trajectory, disturbance, wind, noise, payload) are the
configuration's. docs/gym.md describes the spaces, the reward, the
termination and the seeding.
"""
from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

from ..metrics import AXES, TILT_LIMIT, divergence_message
from ..scenario import (controller_parameters, disturbance_block, noise_block, scenario_of,
                        wind_block)
from ..signals import STATES
from ..simulation import as_config
from .diagram import POLICY, policy_diagram
from .stepper import Stepper

__all__ = ["TrackEnv", "OBSERVATION", "ACTION"]

#: the observation's first twelve entries (the lookahead points follow: three per point)
OBSERVATION = ("e_x", "e_y", "e_z", "vx", "vy", "vz", "phi", "theta", "psi",
               "phi_dot", "theta_dot", "psi_dot")
#: the action's entries: the inner loops' set points (rad, rad, N)
ACTION = ("phi_ref", "theta_ref", "U1")
#: the blocks that take a seed of their own, rebuilt on each reset
_SEEDED = {"disturbance": disturbance_block, "noise": lambda cfg, sc: noise_block(cfg),
           "wind": lambda cfg, sc: wind_block(cfg)}


class TrackEnv(gym.Env):
    """Track the configuration's trajectory with the inner loops' set points.

    Parameters
    ----------
    config : Config, TOML path, dict of tables or None (the defaults)
        The horizon (``[simulation] start_time stop_time step``), the
        controller sample (``controller_period``), the divergence bound
        (``max_position_error``), the trajectory and the scenario's tables.
    scenario : str
        ``cosim.schema.SCENARIOS`` (``ideal``, ``disturbed``, ...).
    preset : str
        The preset whose inner loops (gains, model copy) the policy drives
        and whose outer loop it replaces.
    fmu_path : path of the plant FMU (default ``fmu.build_fmu()``)
    lookahead : tuple of float
        The times ahead (s) of the reference points in the observation.
    effort_weight : float
        The weight of the effort in the reward (1 / rad² and per unit of
        the relative thrust).
    max_tilt : float or None
        The bound of ``phi_ref`` and ``theta_ref`` (rad); default
        ``[controller] max_tilt`` when set, else pi/2.
    record : bool
        Keep every communication point's recorded columns in ``rows``
        (the master's row, the applied inputs left out).
    """

    metadata = {"render_modes": []}

    def __init__(self, config: Any = None, scenario: str = "ideal", preset: str = "fuzzy",
                 fmu_path: str | Path | None = None, lookahead: tuple[float, ...] = (0.1, 0.2, 0.3),
                 effort_weight: float = 0.01, max_tilt: float | None = None, record: bool = False):
        self.config = cfg = as_config(config)
        self.scenario = scenario_of(cfg, scenario)
        self.lookahead = tuple(float(t) for t in lookahead)
        if not all(math.isfinite(t) and t > 0 for t in self.lookahead):
            raise ValueError(f"lookahead times must be finite and > 0 s, got {lookahead!r}")
        if not (math.isfinite(effort_weight) and effort_weight >= 0):
            raise ValueError(f"effort_weight must be finite and >= 0, got {effort_weight!r}")
        self.effort_weight = float(effort_weight)
        self.policy_diagram = pd = policy_diagram(cfg, preset, self.scenario, fmu_path)
        self.period = cfg["simulation"]["controller_period"]
        self.max_position_error = cfg["simulation"]["max_position_error"]
        tilt = max_tilt if max_tilt is not None else (cfg["controller"]["max_tilt"] or TILT_LIMIT)
        if not (math.isfinite(tilt) and 0 < tilt <= TILT_LIMIT):
            raise ValueError(f"max_tilt must be in (0, pi/2] rad, got {tilt!r}")
        self.U1_max = float(pd.removed["thrust_hsmc"].U1_max)
        params = controller_parameters(cfg, self.scenario)
        self.U1_hover = params.m * params.g
        self.action_space = gym.spaces.Box(np.array([-tilt, -tilt, 0.0]),
                                           np.array([tilt, tilt, self.U1_max]), dtype=np.float64)
        n = len(OBSERVATION) + 3 * len(self.lookahead)
        self.observation_space = gym.spaces.Box(-np.inf, np.inf, (n,), dtype=np.float64)
        self._measured = "noise" if self.scenario.noise else pd.diagram.plant
        self.record = record
        self.rows: list[dict[str, float]] = []
        self.stepper: Stepper | None = None
        self.run_seed: int | None = None

    # ------------------------------------------------------------ the API
    def reset(self, *, seed: int | None = None, options: dict | None = None):
        """Start a fresh FMU instance at the start time. ``seed`` is the run's
        ``[simulation] seed`` (the disturbance, noise and wind seeds that
        derive from it); without one, a seed drawn from the generator that
        the last ``seed`` started. Returns the observation and
        ``{"time", "seed"}``."""
        super().reset(seed=seed)
        self.run_seed = seed if seed is not None else int(self.np_random.integers(2 ** 31 - 1))
        cfg = self.config.with_values({"simulation.seed": self.run_seed})
        d = self.policy_diagram.diagram
        for name, build in _SEEDED.items():
            if name in d.blocks:
                d.blocks[name] = build(cfg, self.scenario)
        self.stepper = Stepper(d, POLICY, cfg.start_time, cfg.stop_time, cfg.step)
        self.stepper.start()
        self.rows = []
        return self._observation(), {"time": self.stepper.time, "seed": self.run_seed}

    def step(self, action):
        """Hold ``action`` (phi_ref, theta_ref in rad, U1 in N) over one
        controller sample. Returns the observation, the reward, whether the
        run diverged or failed (terminated), whether the horizon ends
        (truncated) and ``{"time"}`` (with ``"divergence"`` or ``"error"``)."""
        if self.stepper is None:
            raise RuntimeError("call reset() before step()")
        a = np.asarray(action, dtype=np.float64)
        if a.shape != (3,) or not np.all(np.isfinite(a)) or not self.action_space.contains(a):
            raise ValueError(f"action {action!r} is not in the action space: phi_ref and "
                             f"theta_ref in [{self.action_space.low[0]:g}, "
                             f"{self.action_space.high[0]:g}] rad, U1 in [0, {self.U1_max:g}] N")
        st = self.stepper
        if st.k + self.period > st.n_steps:
            raise RuntimeError(f"the horizon ends at t = {st.time:.6g} s: reset() first")
        self.policy_diagram.setpoints.hold(float(a[0]), float(a[1]), float(a[2]))
        info: dict[str, Any] = {}
        try:
            for _ in range(self.period):
                st.controls()
                if self.record:
                    self.rows.append(st.row())
                st.advance()
                what = self._diverged()
                if what is not None:
                    info["divergence"] = f"diverged at t = {st.time:.6g} s: {what}"
                    break
        except Exception as exc:  # noqa: BLE001 - a block's failure ends the episode
            info["error"] = f"{type(exc).__name__} at t = {st.time:.6g} s: {exc}"
        info["time"] = st.time
        terminated = "divergence" in info or "error" in info
        truncated = not terminated and st.k + self.period > st.n_steps
        return (self._observation(), self._reward(a), terminated, truncated, info)

    def close(self) -> None:
        """Free the FMU instance and hand its library back (safe twice)."""
        d = self.policy_diagram.diagram
        d.blocks[d.plant].close()
        self.stepper = None

    # ----------------------------------------------------------- the parts
    def _observation(self) -> np.ndarray:
        st = self.stepper
        m = self._measured
        sensed = {s: st.value(m, f"{s}_meas" if m == "noise" else s) for s in STATES}
        ref = [st.value("trajectory", f"{a}_ref") for a in AXES]
        vel = [st.value("trajectory", f"v{a}_ref") for a in AXES]
        acc = [st.value("trajectory", f"a{a}_ref") for a in AXES]
        obs = [ref[i] - sensed[a] for i, a in enumerate(AXES)]
        obs += [sensed[s] for s in OBSERVATION[3:]]
        for tau in self.lookahead:  # controllers.policy.lookahead_errors, by the same operations
            half = 0.5 * tau * tau
            obs += [ref[i] + tau * vel[i] + half * acc[i] - sensed[a] for i, a in enumerate(AXES)]
        return np.array(obs, dtype=np.float64)

    def _diverged(self) -> str | None:
        """The project's criterion (``cosim.metrics.divergence``) on the plant's
        states now, or None."""
        st, plant = self.stepper, self.policy_diagram.diagram.plant
        for angle in ("phi", "theta"):
            v = abs(st.value(plant, angle))
            if v >= TILT_LIMIT:
                return divergence_message(angle, v, self.max_position_error)
        for a in AXES:
            v = abs(st.value("trajectory", f"{a}_ref") - st.value(plant, a))
            if v > self.max_position_error:
                return divergence_message(a, v, self.max_position_error)
        return None

    def _reward(self, a: np.ndarray) -> float:
        """Minus the squared position error of the plant (m²) and the weighted
        effort: the tilt set points squared (rad²) and the thrust's relative
        departure from hover squared."""
        st, plant = self.stepper, self.policy_diagram.diagram.plant
        # products, not ** 2: C's pow(x, 2) is not always x * x, NumPy's square is
        e = [st.value("trajectory", f"{x}_ref") - st.value(plant, x) for x in AXES]
        thrust = (a[2] - self.U1_hover) / self.U1_hover
        effort = a[0] * a[0] + a[1] * a[1] + thrust * thrust
        return float(-(e[0] * e[0] + e[1] * e[1] + e[2] * e[2]) - self.effort_weight * effort)
