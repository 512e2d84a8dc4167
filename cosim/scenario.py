"""What a scenario is: its plant, its source blocks, the controllers' model copy.

A scenario of a configuration (``[scenarios.<name>]``, declared in
``cosim.schema.SCENARIO_DEFAULTS``) is resolved once per build into a
:class:`Scenario` (:func:`scenario_of`): its FMU parameters (``[plant]``, then
its own on top) and the parts it has. This module builds from it what the
diagram (``cosim.diagram.paper_diagram``) wires: the source blocks
(trajectory, disturbance, wind, measurement noise, payload), the plant block
and its ports, and a preset's controller blocks with the scenario's model
copy (:func:`controller_blocks`; the validation, ``cosim.config``, builds
them once so that a value the blocks refuse is reported naming its key).

Every function that takes ``scenario`` takes a name of
``cosim.schema.SCENARIOS`` or the :class:`Scenario` that :func:`scenario_of`
resolved from the same configuration.
"""
from __future__ import annotations

import re
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

from controllers.parameters import QuadcopterParameters
from controllers.presets import build_controller_blocks

from .checks import ConfigError
from .schema import MODEL_PARAMETERS, check_scenario, fuzzy_message
from .signals import FORCE, STATES

__all__ = [
    "Scenario",
    "scenario_of",
    "plant_parameters",
    "scenario_sources",
    "plant_ports",
    "plant_block",
    "controller_parameters",
    "controller_blocks",
    "trajectory_block",
    "disturbance_block",
    "noise_block",
    "wind_block",
    "payload_block",
    "disturbance_duration",
    "noise_duration",
    "block_fmu_path",
    "fmu_blocks",
    "sensor_blocks",
    "estimator_block",
]


@dataclass(frozen=True, eq=False)
class Scenario:
    """A scenario of a configuration, resolved once (:func:`scenario_of`).

    Attributes
    ----------
    name : its name (``cosim.schema.SCENARIOS``)
    plant : its FMU parameters: ``[plant]``, then ``[scenarios.<name>.plant]``
        on top (SI units, by FMU variable name)
    disturbance : it has the ``[disturbance]`` profile on U1..U4
    wind : it has the ``[wind]`` block
    noise : the controllers see measured states (the scenario's flag or
        ``[noise] enabled``)
    payload : it has the ``[payload]`` schedule
    mismatch : the controllers' model copy is divided by the ``[mismatch]``
        ratios
    sensors : the controllers fly on the EKF's estimate from the
        ``[sensors]`` (and then see no measurement noise block)
    config : the configuration it was resolved from
    """

    name: str
    plant: dict[str, float]
    disturbance: bool
    wind: bool
    noise: bool
    payload: bool
    mismatch: bool
    sensors: bool
    config: Any = field(repr=False)

    @property
    def sources(self) -> dict[str, bool]:
        """Which source blocks it has (:func:`scenario_sources`)."""
        return {"disturbance": self.disturbance, "wind": self.wind, "noise": self.noise,
                "payload": self.payload}


def scenario_of(cfg, scenario: str | Scenario) -> Scenario:
    """The scenario ``scenario`` of ``cfg``, resolved (a :class:`Scenario`
    resolved from ``cfg`` as it is)."""
    if isinstance(scenario, Scenario) and scenario.config is cfg:
        return scenario
    name = check_scenario(scenario.name if isinstance(scenario, Scenario) else scenario)
    table = cfg["scenarios"][name]
    return Scenario(name=name, plant={**cfg["plant"], **table["plant"]},
                    disturbance=table["disturbance"], wind=table["wind"],
                    noise=(table["noise"] or cfg["noise"]["enabled"]) and not table["sensors"],
                    payload=table["payload"], mismatch=table["mismatch"],
                    sensors=table["sensors"], config=cfg)


def plant_parameters(cfg, scenario: str | Scenario) -> dict[str, float]:
    """The FMU parameters of a scenario: ``[plant]``, then the scenario's own
    (``[scenarios.<name>.plant]``) on top."""
    return dict(scenario_of(cfg, scenario).plant)


def scenario_sources(cfg, scenario: str | Scenario) -> dict[str, bool]:
    """Which source blocks a scenario has: ``disturbance`` (the
    ``[disturbance]`` profile), ``wind``, ``noise`` (measurement noise: the
    scenario's flag or ``[noise] enabled``) and ``payload`` (the
    ``[payload]`` schedule)."""
    return scenario_of(cfg, scenario).sources


# --------------------------------------------------------------------------
# The plant
# --------------------------------------------------------------------------

def plant_ports(cfg, scenario: str | Scenario = "ideal"
                ) -> tuple[tuple[str, ...], tuple[str, ...]]:
    """The plant block's inputs and outputs in ``scenario``: the paper's, the
    payload input when the scenario has a payload, the wind inputs when it
    has wind, the actual rotor speeds and body rates when its plant has a
    rotor lag or Newton-Euler dynamics, and the body rates and the specific
    force that the IMU reads in a scenario with sensors. The paper's scenarios
    need only the paper's plant (an FMU with these ports alone runs them)."""
    from .plant import OPTION_OUTPUTS, PAYLOAD_INPUTS, PLANT_INPUTS, PLANT_OUTPUTS, WIND_INPUTS
    sc = scenario_of(cfg, scenario)
    params = sc.plant
    options = params.get("tau_motor", 0.0) > 0.0 or params.get("newton_euler", 0.0) != 0.0
    outputs = PLANT_OUTPUTS + (OPTION_OUTPUTS if options else ())
    if sc.sensors:
        outputs += tuple(p for p in ("p", "q", "r") + FORCE if p not in outputs)
    return (PLANT_INPUTS + (PAYLOAD_INPUTS if sc.payload else ())
            + (WIND_INPUTS if sc.wind else ()), outputs)


def plant_block(cfg, fmu_path: str | Path | None = None, scenario: str | Scenario = "ideal"):
    """The plant FMU as a block with the FMU parameters of ``scenario``
    (``[plant]``, and the scenario's own) and its ports (:func:`plant_ports`):
    the FMU at ``fmu_path``, or the one built if needed (``fmu.build_fmu()``)."""
    from .plant import FMUPlant
    if fmu_path is None:
        from fmu import build_fmu
        fmu_path = build_fmu()
    sc = scenario_of(cfg, scenario)
    inputs, outputs = plant_ports(cfg, sc)
    return FMUPlant(fmu_path, parameters=dict(sc.plant), inputs=inputs, outputs=outputs)


# --------------------------------------------------------------------------
# Blocks that are FMUs ([blocks.<name>])
# --------------------------------------------------------------------------

def block_fmu_path(source: str | Path | None, value: str) -> Path:
    """The FMU file of a ``[blocks.<name>] fmu`` value: an absolute path, or
    one relative to the folder of the configuration file ``source`` (the
    working folder without one)."""
    path = Path(value).expanduser()
    if path.is_absolute() or source is None:
        return path
    return Path(source).resolve().parent / path


def fmu_blocks(cfg, preset: str | None = None) -> dict[str, dict[str, Any]]:
    """The ``[blocks.<name>]`` tables that apply to ``preset`` (None: all),
    by block name, each ``{"fmu": Path, "map": {port: variable}}`` with its
    file resolved (:func:`block_fmu_path`)."""
    out = {}
    for name, table in cfg["blocks"].items():
        if preset is None or not table.get("presets") or preset in table["presets"]:
            out[name] = {"fmu": block_fmu_path(cfg.source, table["fmu"]),
                         "map": dict(table.get("map", {}))}
    return out


# --------------------------------------------------------------------------
# The source blocks
# --------------------------------------------------------------------------

def disturbance_duration(sim: dict, dist: dict) -> float:
    """Seconds from ``disturbance.start_time`` covered by its noise table."""
    return max(sim["stop_time"] - dist["start_time"], 0.0) + 1.0


def noise_duration(sim: dict) -> float:
    """Seconds from ``simulation.start_time`` covered by the measurement-noise table."""
    return sim["stop_time"] - sim["start_time"] + 1.0


def trajectory_block(cfg):
    """The ``[trajectory]`` block (``cosim.sources.trajectories``)."""
    from .sources.trajectories import make_trajectory
    tr = cfg["trajectory"]
    return make_trajectory(tr["kind"], **tr[tr["kind"]])


def disturbance_block(cfg, scenario: str | Scenario):
    """The ``[disturbance]`` profile in a scenario with it, else ``NoDisturbance``."""
    from .sources.disturbances import Disturbance, NoDisturbance
    if not scenario_of(cfg, scenario).disturbance:
        return NoDisturbance()
    d = dict(cfg["disturbance"])
    seed = d.pop("seed")
    # 0 before d["start_time"] (none in the run when that is at or after stop_time)
    return Disturbance(seed=cfg.seed if seed < 0 else seed,
                       duration=disturbance_duration(cfg["simulation"], d), **d)


def noise_block(cfg):
    """The ``[noise]`` measurement noise (in a scenario with it)."""
    from .sources.noise import MeasurementNoise
    n = dict(cfg["noise"])
    n["enabled"] = True  # in the diagram only when on ([noise] enabled or the scenario's)
    seed = n.pop("seed")
    # A seed of its own so that noise and disturbance are independent draws.
    return MeasurementNoise(seed=(cfg.seed + 1000003) if seed < 0 else seed,
                            start_time=cfg.start_time,
                            duration=noise_duration(cfg["simulation"]), **n)


def payload_block(cfg):
    """The ``[payload]`` schedule (in a scenario with a payload)."""
    from .sources.payload import PayloadSchedule
    return PayloadSchedule(**cfg["payload"])


def wind_block(cfg):
    """The ``[wind]`` block (in a scenario with wind)."""
    from .sources.wind import Wind
    w = dict(cfg["wind"])
    seed = w.pop("seed")
    airspeed = w.pop("airspeed")
    # A seed of its own, independent of the disturbance and the noise.
    return Wind(seed=(cfg.seed + 2000003) if seed < 0 else seed,
                airspeed=airspeed if airspeed > 0 else None, start_time=cfg.start_time,
                duration=noise_duration(cfg["simulation"]), **w)


#: The FMU's default start value of every state (fmu/src/model.c, as in [3]).
START_DEFAULT = 0.01
#: Offsets of the sensors' derived seeds from ``simulation.seed`` (independent draws).
SENSOR_SEEDS = {"imu": 3000017, "position": 3000027, "barometer": 3000037, "yaw": 3000047}


def sensor_blocks(cfg) -> dict[str, Any]:
    """The ``[sensors]`` blocks of a scenario with sensors, by diagram name:
    ``imu``, ``position``, ``barometer``, ``yaw`` (``cosim.estimation.sensors``;
    each its own seed: ``sensors.seed`` + 0..3, or derived from
    ``simulation.seed``)."""
    from .estimation.sensors import Barometer, Imu, PositionSensor, YawSensor
    from .estimation.grades import sensor_table
    from .estimation.spec import check_samples
    sn, sim = sensor_table(cfg["sensors"]), cfg["simulation"]
    check_samples(sn, sim, noise_duration(sim))

    def common(i: int, name: str) -> dict[str, Any]:
        seed = cfg.seed + SENSOR_SEEDS[name] if sn["seed"] < 0 else sn["seed"] + i
        return {"seed": seed, "start_time": cfg.start_time, "duration": noise_duration(sim)}

    imu = {k: sn[k] for k in ("gyro_noise_density", "gyro_bias_instability", "gyro_bias_initial",
                              "gyro_scale_factor", "accel_noise_density",
                              "accel_bias_instability", "accel_bias_initial",
                              "accel_scale_factor", "bias_time")}
    return {
        "imu": Imu(rate=sn["imu_rate"], **imu, **common(0, "imu")),
        "position": PositionSensor(cfg.step * sim["controller_period"], sn["position_rate"],
                                   sn["position_std"], sn["position_latency"],
                                   sn["position_dropout"], **common(1, "position")),
        "barometer": Barometer(sn["baro_rate"], sn["baro_std"], **common(2, "barometer")),
        "yaw": YawSensor(sn["yaw_rate"], sn["yaw_std"], **common(3, "yaw")),
    }


def estimator_block(cfg, scenario: str | Scenario):
    """The EKF (``cosim.estimation.ekf``) on the ``[sensors]``' noise figures,
    started at the plant's start values with the ``[estimator]``
    uncertainty (and the sensors' initial bias uncertainty), its gravity the
    controllers' model copy's, the position fix's sample instants the
    position sensor's (the filter clones its position at them)."""
    from .estimation.ekf import ExtendedKalmanFilter
    from .estimation.grades import sensor_table
    sc = scenario_of(cfg, scenario)
    sn = sensor_table(cfg["sensors"])
    walk = 1.0 / sn["bias_time"] ** 0.5
    return ExtendedKalmanFilter(
        cfg.step * cfg["simulation"]["controller_period"], sn["imu_rate"],
        sn["position_latency"], controller_parameters(cfg, sc).g, sn["gyro_noise_density"],
        sn["accel_noise_density"], sn["gyro_bias_instability"] * walk,
        sn["accel_bias_instability"] * walk, sn["position_std"], sn["baro_std"], sn["yaw_std"],
        position_rate=sn["position_rate"], position_start=cfg.start_time,
        initial=tuple(sc.plant.get(f"{s}_0", START_DEFAULT) for s in STATES),
        std_gyro_bias_0=sn["gyro_bias_initial"], std_accel_bias_0=sn["accel_bias_initial"],
        **cfg["estimator"])


# --------------------------------------------------------------------------
# The controllers' tables -> the controller blocks
# --------------------------------------------------------------------------

def controller_parameters(cfg, scenario: str | Scenario = "ideal") -> QuadcopterParameters:
    """The controllers' copy of the physical parameters: the plant's, then
    ``[controller.model]`` on top (model mismatch); in a scenario with
    ``mismatch`` (the ``mismatch`` scenario) its m and Ix, Iy, Iz divided by
    ``[mismatch] mass_ratio`` and ``inertia_ratio`` (the plant is that much
    heavier than the controllers believe)."""
    params = _model_copy(cfg)
    return _mismatched(cfg, params) if scenario_of(cfg, scenario).mismatch else params


def _model_copy(cfg) -> QuadcopterParameters:
    """The plant's parameters with ``[controller.model]`` on top (no scenario's mismatch)."""
    fields = {k: v for k, v in cfg["plant"].items()
              if k in QuadcopterParameters.__dataclass_fields__}
    fields.update(cfg["controller"]["model"])
    return QuadcopterParameters(**fields)


def _mismatched(cfg, params: QuadcopterParameters) -> QuadcopterParameters:
    """``params`` with m and Ix, Iy, Iz divided by the ``[mismatch]`` ratios."""
    mass, inertia = cfg["mismatch"]["mass_ratio"], cfg["mismatch"]["inertia_ratio"]
    return replace(params, m=params.m / mass, Ix=params.Ix / inertia, Iy=params.Iy / inertia,
                   Iz=params.Iz / inertia)


def _fuzzy_key(fz: dict, key: str, msg: str) -> tuple[str, Any]:
    """The key (and its value) of the ``[fuzzy]`` table ``fz`` at ``key`` a
    rule-base error is about."""
    if "must share input ranges" in msg:  # the user changed one of the two input ranges
        for rb in ("kp", "kd"):
            for k in ("error_range", "error_rate_range"):
                if isinstance(fz.get(rb), dict) and k in fz[rb]:
                    return f"{key}.{rb}.{k}", fz[rb][k]
    m = re.search(r"\bfuzzy\.(kp|kd)\b", msg)
    if m and isinstance(fz.get(m.group(1)), dict):
        return f"{key}.{m.group(1)}", "<table>"
    return key, "<table>"


def controller_blocks(cfg, preset: str, scenario: str | Scenario = "ideal", **extra: Any
                      ) -> dict[str, Any]:
    """The seven controller blocks of a preset, built by the controllers package.

    The global tables (``[controller]``, ``[fuzzy]``), then the preset's own
    ``[presets.<preset>]`` on top: its ``kp`` and ``kd``, its ``attitude`` and
    ``thrust`` gains over ``[controller.attitude]`` and ``[controller.thrust]``,
    and its ``fuzzy`` rule bases in place of ``[fuzzy]`` when not empty.
    ``scenario``: the controllers' model copy is that of the scenario
    (:func:`controller_parameters`). ``extra``: further overrides of
    ``build_controller_blocks``, over all of these (e.g. ``gains="fixed"``,
    used by the configuration's validation).
    """
    ctl = cfg["controller"]
    own = cfg["presets"].get(preset, {}) if isinstance(preset, str) else {}
    prefix = f"presets.{preset}"
    dt = cfg.step * cfg["simulation"]["controller_period"]
    overrides: dict[str, Any] = {"signs": ctl["signs"]}
    where = {"signs": "controller.signs"}
    if ctl["max_tilt"]:
        overrides["max_tilt"] = ctl["max_tilt"]
        where["max_tilt"] = "controller.max_tilt"
    for table in ("attitude", "thrust", "reference_derivatives", "adaptive"):
        overrides.update(ctl[table])
        where.update({k: f"controller.{table}.{k}" for k in ctl[table]})
    for table in ("attitude", "thrust"):
        overrides.update(own.get(table, {}))
        where.update({k: f"{prefix}.{table}.{k}" for k in own.get(table, {})})
    for gain in ("kp", "kd"):
        if gain in own:
            overrides[gain] = own[gain]
            where[gain] = f"{prefix}.{gain}"
    overrides.update(extra)
    for name in extra:
        where.pop(name, None)
    fuzzy = own.get("fuzzy") or cfg["fuzzy"]  # the preset's rule bases replace [fuzzy]
    fuzzy_key = f"{prefix}.fuzzy" if own.get("fuzzy") else "fuzzy"
    try:
        params = _model_copy(cfg)
    except (ValueError, TypeError) as exc:
        raise ConfigError("controller.model", ctl["model"], f"rejected: {exc}") from None
    if scenario_of(cfg, scenario).mismatch:
        try:
            params = _mismatched(cfg, params)
        except (ValueError, TypeError) as exc:
            raise ConfigError("mismatch", cfg["mismatch"], f"gives no physical model copy: "
                                                           f"{exc}") from None
    try:
        return build_controller_blocks(preset, dt, params, fuzzy or None, **overrides)
    except ArithmeticError as exc:  # e.g. a parameter whose square overflows
        model = {**{k: v for k, v in cfg["plant"].items() if k in MODEL_PARAMETERS},
                 **ctl["model"]}
        raise ConfigError("controller.model" if ctl["model"] else "controller", model or overrides,
                          f"a value overflows in the controller blocks ({exc}): out of any "
                          "physical range") from None
    except (ValueError, TypeError) as exc:
        msg = str(exc)
        if fuzzy and ("fuzzy." in msg or "rule base" in msg):
            key, value = _fuzzy_key(fuzzy, fuzzy_key, msg)
            raise ConfigError(key, value, "rejected by the fuzzy gain scheduler: "
                                          f"{fuzzy_message(msg, fuzzy_key)}") from None
        for name, key in where.items():
            if msg.startswith(name + " ") or f" {name} " in msg:
                raise ConfigError(key, overrides[name], f"rejected by the controller blocks: {msg}") from None
        raise ConfigError("controller", overrides, f"rejected by the controller blocks: {msg}") from None
