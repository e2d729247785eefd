"""The sensation modules' configs: loadable from YAML (defaults round-trip,
a partial file keeps the other defaults), `problems()` naming each invalid
field, and the systems built from them."""

import math

from pydrake.common.yaml import yaml_dump_typed, yaml_load_typed
import pytest

from tbas_drake.sensation.associative_memory import AssociativeMemory
from tbas_drake.sensation.contact.config import (
    ContactLineSolverConfig,
    DetectionConfig,
    PruningConfig,
)
from tbas_drake.sensation.contact.solver import ContactLineSolver
from tbas_drake.sensation.inertia_estimator import (
    InertiaEstimator,
    InertiaEstimatorConfig,
)
from tbas_drake.sensation.likelihood.evidence import EvidenceParameters
from tbas_drake.sensation.likelihood.grid import GridSpec
from tbas_drake.sensation.visual_haptic_memory import (
    GridConfig,
    VisualHapticMemory,
    VisualHapticMemoryConfig,
)

CONFIGS = [
    ContactLineSolverConfig,
    DetectionConfig,
    PruningConfig,
    InertiaEstimatorConfig,
    VisualHapticMemoryConfig,
    GridConfig,
    EvidenceParameters,
]


@pytest.mark.parametrize("schema", CONFIGS)
def test_defaults_round_trip_through_yaml_and_are_valid(schema):
    default = schema()
    assert default.problems() == []
    loaded = yaml_load_typed(schema=schema, data=yaml_dump_typed(default))
    assert loaded == default


def test_a_partial_contact_file_keeps_the_other_defaults():
    config = yaml_load_typed(
        schema=ContactLineSolverConfig,
        data="pruning: {object_radius_m: 0.03}\ndetection: {onset_N: 0.5}\n",
    )
    assert config.pruning.object_radius_m == 0.03
    assert config.detection.onset_N == 0.5
    assert config.detection.release_N == DetectionConfig().release_N
    assert config.solve_period_s == ContactLineSolverConfig().solve_period_s
    cleared = yaml_load_typed(schema=PruningConfig,
                              data="object_radius_m: null\n")
    assert cleared.object_radius_m is None


def test_contact_problems_name_the_fields():
    config = ContactLineSolverConfig(
        period_s=0.0,
        samples_per_period=0,
        detection=DetectionConfig(onset_N=0.1, release_N=0.12),
        pruning=PruningConfig(object_radius_m=-0.01, continuity_m=0.0),
    )
    assert config.problems() == [
        "period_s: must be positive, got 0.0",
        "samples_per_period: must be at least 1, got 0",
        "detection.release_N: must be at most onset_N (0.1), got 0.12",
        "pruning.continuity_m: must be positive, got 0.0",
        "pruning.object_radius_m: must be positive, got -0.01",
    ]
    with pytest.raises(ValueError, match="period_s: must be positive"):
        ContactLineSolver(config)


def test_inertia_config_from_yaml_and_its_problems():
    config = yaml_load_typed(schema=InertiaEstimatorConfig,
                             data="end_s: .inf\nbias_model: full\n")
    assert math.isinf(config.end_s) and config.bias_model == "full"
    bad = InertiaEstimatorConfig(bias_model="some", start_s=2.0, end_s=1.0,
                                 force_sigma_N=-0.1)
    assert bad.problems() == [
        "end_s: must be at least start_s (2.0), got 1.0",
        "force_sigma_N: must be at least 0.0, got -0.1",
        "bias_model: must be one of auto, in_plane, full, none, got 'some'",
    ]
    with pytest.raises(ValueError, match="bias_model"):
        InertiaEstimator(bias_model="some")


def test_inertia_estimator_takes_its_config_and_overrides():
    dut = InertiaEstimator(config=InertiaEstimatorConfig(end_s=0.2,
                                                         bias_model="none"))
    assert dut.end_s == 0.2 and dut.bias_model == "none"
    # A keyword replaces the config's field of that name.
    dut = InertiaEstimator(config=InertiaEstimatorConfig(end_s=0.2),
                           end_s=0.5)
    assert dut.end_s == 0.5 and dut.config.bias_model == "auto"


def test_memory_grid_config_is_the_grid():
    assert GridConfig().spec() == GridSpec()
    bad = VisualHapticMemoryConfig(
        grid=GridConfig(x_range_m=[1.0, -1.0], cell_m=0.0),
        evidence=EvidenceParameters(camera_miss_probability=1.5),
    )
    assert bad.problems() == [
        "grid.x_range_m: must be [low, high] with low < high, got [1.0, -1.0]",
        "grid.cell_m: must be positive, got 0.0",
        "evidence.camera_miss_probability: must be at most 1.0, got 1.5",
    ]


def test_memory_system_takes_its_config():
    memory = AssociativeMemory(a_m_per_N2s2=2.0)
    config = VisualHapticMemoryConfig(
        grid=GridConfig(x_range_m=[-1.0, 1.0], y_range_m=[0.0, 1.1],
                        cell_m=0.02)
    )
    dut = VisualHapticMemory(memory, config=config, occluders=())
    # 2 m by 1.1 m in 2 cm cells.
    assert dut.grid.shape == (55, 100)
    with pytest.raises(ValueError, match="update_period_s"):
        VisualHapticMemory(memory, update_period_s=0.0)
