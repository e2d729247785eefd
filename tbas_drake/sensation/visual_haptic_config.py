"""The VisualHapticMemory's settings (a scenario's `visual_haptic_memory`
section)."""

from dataclasses import dataclass, field

from tbas_drake.core.arm_model import BARE_REACH_M
from tbas_drake.core.config_checks import (
    interval,
    positive_fields,
    within,
)
from tbas_drake.sensation.likelihood.evidence import EvidenceParameters
from tbas_drake.sensation.likelihood.grid import GridSpec
from tbas_drake.sensation.memory_experience import MemoryLearningConfig


@dataclass
class GridConfig:
    """The likelihood grid (GridSpec) as plain fields."""

    x_range_m: list[float] = field(
        default_factory=lambda: list(GridSpec().x_range)
    )
    y_range_m: list[float] = field(
        default_factory=lambda: list(GridSpec().y_range)
    )
    cell_m: float = GridSpec().cell_m
    table_radius_m: float = GridSpec().table_radius_m

    def spec(self) -> GridSpec:
        return GridSpec(
            tuple(self.x_range_m),
            tuple(self.y_range_m),
            self.cell_m,
            self.table_radius_m,
        )

    def problems(self) -> list[str]:
        found = interval("x_range_m", self.x_range_m)
        found += interval("y_range_m", self.y_range_m)
        found += positive_fields(self, "cell_m", "table_radius_m")
        return found


@dataclass
class VisualHapticMemoryConfig:
    grid: GridConfig = field(default_factory=GridConfig)
    update_period_s: float = 0.05
    # The bare arm's reach, to which the tool's extent adds (the map's
    # mass_within_reach).
    bare_reach_m: float = BARE_REACH_M
    evidence: EvidenceParameters = field(default_factory=EvidenceParameters)
    # The associative memory learns from the blows it feels (off: it stays
    # as loaded; the blows are recorded all the same).
    learn_online: bool = True
    learning: MemoryLearningConfig = field(
        default_factory=MemoryLearningConfig)

    def problems(self) -> list[str]:
        found = within("grid", self.grid.problems())
        found += positive_fields(self, "update_period_s", "bare_reach_m")
        found += within("evidence", self.evidence.problems())
        found += within("learning", self.learning.problems())
        return found
