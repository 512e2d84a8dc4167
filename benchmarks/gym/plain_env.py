"""The peer of the vector environment: a plain Gymnasium environment over fmpy.

What a user would write without quadcosim: a ``gymnasium.Env`` that holds the
policy's set points (``phi_ref theta_ref`` in rad, ``U1`` in N), runs the
inner loops in Python (the reference derivatives' filter, the attitude SMC,
the allocation: :mod:`benchmarks.peers.equations`, the peers' own
implementation) and steps the plant FMU through fmpy's ``FMU2Slave``, one
communication step per environment step; its observation is quadcosim's
(the position errors to the spiral now and at three points ahead, the
velocities, the attitude and the rates), its reward the squared position
error, and it ends on the tilt and position bounds.
"""
from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave

from benchmarks.peers import equations as eq

STATES = ("x", "y", "z", "vx", "vy", "vz", "phi", "theta", "psi",
          "phi_dot", "theta_dot", "psi_dot")
LOOKAHEAD = (0.1, 0.2, 0.3)


class PlainTrackEnv(gym.Env):
    """Spiral tracking with the inner loops' set points (module docstring)."""

    def __init__(self, fmu_path, step: float = 1e-3, stop_time: float = 30.0,
                 max_error: float = 10.0):
        md = read_model_description(str(fmu_path))
        self.vr = {v.name: v.valueReference for v in md.modelVariables}
        self.fmu = FMU2Slave(guid=md.guid, unzipDirectory=extract(str(fmu_path)),
                             modelIdentifier=md.coSimulation.modelIdentifier,
                             instanceName="plain")
        self.fmu.instantiate()
        self.inputs = [self.vr[f"Omega{i}"] for i in range(1, 5)]
        self.outputs = [self.vr[s] for s in STATES]
        self.h, self.stop_time, self.max_error = step, stop_time, max_error
        self.svf = eq.svf_coefficients(eq.OMEGA_F, step)
        self.action_space = gym.spaces.Box(np.array([-1.5, -1.5, 0.0]),
                                           np.array([1.5, 1.5, 50.0]), dtype=np.float64)
        self.observation_space = gym.spaces.Box(-np.inf, np.inf, (21,), dtype=np.float64)
        self.started = False

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        if self.started:
            self.fmu.reset()
        self.fmu.setupExperiment(startTime=0.0)
        self.fmu.enterInitializationMode()
        self.fmu.exitInitializationMode()
        self.started = True
        self.t = 0.0
        self.memory = (0.0,) * 7
        self.s = self.fmu.getReal(self.outputs)
        return self._observation(), {}

    def _observation(self):
        ref = eq.spiral(np.array([self.t, *(self.t + tau for tau in LOOKAHEAD)]))
        pos = np.array(self.s[:3])
        ahead = (ref[:3, 1:].T - pos).ravel()
        return np.concatenate([ref[:3, 0] - pos, self.s[3:], ahead])

    def step(self, action):
        phi_ref, theta_ref, U1 = (float(a) for a in action)
        x, y, z, vx, vy, vz, phi, theta, psi, p, q, r = self.s
        self.memory, d = eq.reference_derivatives(self.svf, self.memory, phi_ref, theta_ref)
        U2, U3, U4 = eq.attitude_smc(phi, theta, psi, p, q, r, phi_ref, d[0], d[1], theta_ref,
                                     d[2], d[3], eq.SPIRAL["yaw"], 0.0, 0.0)
        self.fmu.setReal(self.inputs, list(eq.allocation(U1, U2, U3, U4)))
        self.fmu.doStep(currentCommunicationPoint=self.t, communicationStepSize=self.h)
        self.t += self.h
        self.s = self.fmu.getReal(self.outputs)
        obs = self._observation()
        reward = -float(obs[0] ** 2 + obs[1] ** 2 + obs[2] ** 2)
        terminated = (abs(self.s[6]) >= math.pi / 2 or abs(self.s[7]) >= math.pi / 2
                      or bool(np.any(np.abs(obs[:3]) > self.max_error)))
        truncated = self.t + self.h > self.stop_time + 1e-12
        return obs, reward, terminated, truncated, {}

    def close(self):
        self.fmu.terminate()
        self.fmu.freeInstance()
