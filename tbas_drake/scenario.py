"""The scenario: everything that defines one episode, loaded from YAML.

`load_scenario(path)` reads models/scenarios/default.yaml and then the given
file on top of it, so a scenario file overrides only what it names.
"""

import dataclasses as dc
from pathlib import Path

import numpy as np
from pydrake.common.yaml import yaml_load_typed
from pydrake.multibody.plant import MultibodyPlantConfig
from pydrake.systems.analysis import SimulatorConfig
from pydrake.systems.sensors import CameraConfig

MODELS_DIR = Path(__file__).resolve().parent.parent / "models"
DEFAULT_SCENARIO = MODELS_DIR / "scenarios" / "default.yaml"


class ScenarioError(ValueError):
    """A scenario that cannot be run."""


@dc.dataclass
class TargetConfig:
    present: bool = True
    position_W: list[float] = dc.field(default_factory=lambda: [0.05, 0.78])
    mass_kg: float = 0.2
    friction: float = 0.3


@dc.dataclass
class BlinderConfig:
    """The opaque screen, above the table region x_range × y_range at
    height_m; visual only. `present: false` takes it away (`tbas learn`)."""

    present: bool = True
    x_range: list[float] = dc.field(default_factory=lambda: [-0.35, 0.35])
    y_range: list[float] = dc.field(default_factory=lambda: [0.55, 0.95])
    height_m: float = 0.25


@dc.dataclass
class DistractorConfig:
    """A box on a circle; optionally it first moves in step with the hand
    (copying the hand's motion, shifted by `in_step_offset_W`) until
    `in_step_until_s`, then on its circle."""

    present: bool = True
    center_W: list[float] = dc.field(default_factory=lambda: [-0.50, 0.30])
    radius_m: float = 0.10
    period_s: float = 3.0
    in_step_until_s: float = 0.0
    in_step_offset_W: list[float] = dc.field(
        default_factory=lambda: [-0.9, 0.0])


@dc.dataclass
class PostConfig:
    """A fixed post (a welded cylinder standing on the table) to poke, for
    measuring contact sensing apart from the target. Absent by default."""

    present: bool = False
    position_W: list[float] = dc.field(default_factory=lambda: [0.0, 0.6])
    radius_m: float = 0.015
    height_m: float = 0.08


@dc.dataclass
class WristSensorConfig:
    force_sigma_N: float = 0.05
    torque_sigma_Nm: float = 0.005
    # Constant bias [τx, τy, τz, fx, fy, fz].
    bias: list[float] = dc.field(default_factory=lambda: [0.0] * 6)
    rate_hz: float = 1000.0


@dc.dataclass
class CameraNoiseConfig:
    pixel_sigma: float = 0.0  # in 0..255 intensity units
    drop_probability: float = 0.0


@dc.dataclass
class SwingConfig:
    duration_s: float = 5.0
    rest_s: float = 0.5  # held still before the swing (sensor calibration)


@dc.dataclass
class Scenario:
    tool: str = "T"
    seed: int = 0
    time_limit_s: float = 120.0
    plant: MultibodyPlantConfig = dc.field(
        default_factory=lambda: MultibodyPlantConfig(
            time_step=1e-3, contact_model="point",
            discrete_contact_approximation="sap"))
    simulator: SimulatorConfig = dc.field(default_factory=SimulatorConfig)
    camera: CameraConfig = dc.field(default_factory=CameraConfig)
    camera_noise: CameraNoiseConfig = dc.field(
        default_factory=CameraNoiseConfig)
    wrist_sensor: WristSensorConfig = dc.field(
        default_factory=WristSensorConfig)
    target: TargetConfig = dc.field(default_factory=TargetConfig)
    blinder: BlinderConfig = dc.field(default_factory=BlinderConfig)
    distractor: DistractorConfig = dc.field(default_factory=DistractorConfig)
    post: PostConfig = dc.field(default_factory=PostConfig)
    swing: SwingConfig = dc.field(default_factory=SwingConfig)
    table_friction: float = 0.3


def _check(condition: bool, message: str):
    if not condition:
        raise ScenarioError(message)


def validate_scenario(s: Scenario, source: str = "scenario") -> Scenario:
    """Raise ScenarioError naming the first value that cannot be run."""
    _check(s.plant.time_step > 0, f"{source}: plant.time_step must be > 0")
    _check(s.time_limit_s > 0, f"{source}: time_limit_s must be > 0")
    _check(s.seed >= 0, f"{source}: seed must be >= 0")
    _check(s.wrist_sensor.force_sigma_N >= 0
           and s.wrist_sensor.torque_sigma_Nm >= 0,
           f"{source}: wrist_sensor noise must be >= 0")
    _check(len(s.wrist_sensor.bias) == 6,
           f"{source}: wrist_sensor.bias must have 6 entries")
    _check(s.wrist_sensor.rate_hz > 0, f"{source}: wrist_sensor.rate_hz > 0")
    _check(s.camera_noise.pixel_sigma >= 0,
           f"{source}: camera_noise.pixel_sigma must be >= 0")
    _check(0 <= s.camera_noise.drop_probability < 1,
           f"{source}: camera_noise.drop_probability must be in [0, 1)")
    _check(s.camera.width > 0 and s.camera.height > 0 and s.camera.fps > 0,
           f"{source}: camera width, height and fps must be > 0")
    _check(s.swing.duration_s > 0 and s.swing.rest_s >= 0,
           f"{source}: swing.duration_s must be > 0, rest_s >= 0")
    _check(len(s.target.position_W) == 2,
           f"{source}: target.position_W must be [x, y]")
    _check(s.target.mass_kg > 0, f"{source}: target.mass_kg must be > 0")
    _check(s.target.friction > 0 and s.table_friction > 0,
           f"{source}: friction coefficients must be > 0")
    if s.target.present:
        x, y = s.target.position_W
        _check(y > 0 and np.hypot(x, y) < 1.1,
               f"{source}: target {s.target.position_W} is off the table "
               "(need y > 0 and within 1.1 m of the base)")
    _check(s.distractor.radius_m >= 0 and s.distractor.period_s > 0,
           f"{source}: distractor radius must be >= 0 and period > 0")
    for name in ("x_range", "y_range"):
        r = getattr(s.blinder, name)
        _check(len(r) == 2 and r[0] < r[1],
               f"{source}: blinder.{name} must be [low, high] with low < high")
    return s


def default_scenario() -> Scenario:
    return yaml_load_typed(schema=Scenario, filename=str(DEFAULT_SCENARIO),
                           defaults=Scenario())


def load_scenario(path: str | Path | None = None) -> Scenario:
    """The default scenario with `path`'s values on top; raise ScenarioError
    for a missing, malformed or invalid file."""
    scenario = default_scenario()
    if path is not None:
        path = Path(path)
        if not path.is_file():
            raise ScenarioError(f"{path}: no such scenario file")
        try:
            scenario = yaml_load_typed(schema=Scenario, filename=str(path),
                                       defaults=scenario)
        except (RuntimeError, ValueError, TypeError) as e:
            first_line = str(e).strip().splitlines()[0] if str(e) else ""
            raise ScenarioError(f"{path}: {first_line}") from None
    return validate_scenario(scenario, str(path or DEFAULT_SCENARIO))
