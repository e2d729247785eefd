"""An evaluation's plan: what each episode is (EpisodeSpec: the tool, the
target's position, the seed, what differs from the scenario file), where
the targets go, and each episode's scenario."""

import dataclasses as dc
from pathlib import Path
import re

import numpy as np

BUILTIN_TOOLS = ("I", "T", "F", "branch", "cloud")
# Random and grid targets lie in this region, under the blinder.
TARGET_X_RANGE = (-0.3, 0.3)
TARGET_Y_RANGE = (0.6, 0.9)
# Target positions are rounded to the millimetre, so that a plan, and its
# file names, are reproducible.
TARGET_DECIMALS = 3


@dc.dataclass(frozen=True)
class EpisodeSpec:
    """What one episode is: the tool (a name or a tool file), the target's
    position on the table (None: no target), the scenario seed, and what
    differs from the scenario file (`overrides`: dotted scenario keys and
    their values, e.g. (("time_limit_s", 30.0),))."""

    tool: str
    target_W: tuple[float, float] | None
    seed: int
    mode: str = "run"
    use_localization: bool = True
    scenario: str | None = None
    memory_path: str | None = None
    overrides: tuple = ()
    tool_label: str = ""

    @property
    def label(self) -> str:
        return self.tool_label or safe_label(Path(self.tool).stem)

    @property
    def episode_id(self) -> str:
        if self.target_W is None:
            where = "none"
        else:
            where = "x{:+.3f}y{:+.3f}".format(*self.target_W)
        return f"{self.label}_{where}_{self.seed}"

    def to_dict(self) -> dict:
        return {
            "tool": self.tool,
            "tool_label": self.label,
            "target_W": (
                None
                if self.target_W is None
                else [float(v) for v in self.target_W]
            ),
            "seed": self.seed,
            "mode": self.mode,
            "use_localization": self.use_localization,
            "scenario": self.scenario,
            "memory_path": self.memory_path,
            "overrides": {k: v for k, v in self.overrides},
        }


def safe_label(text: str) -> str:
    """`text` fit for a file name: runs of other characters become '-'."""
    return re.sub(r"[^A-Za-z0-9.-]+", "-", text) or "tool"


def random_targets(n: int, seed: int = 0) -> list[tuple[float, float]]:
    """`n` positions drawn uniformly under the blinder, rounded to the
    millimetre (so a plan, and its file names, are reproducible)."""
    rng = np.random.default_rng(seed)
    xs = rng.uniform(*TARGET_X_RANGE, size=n)
    ys = rng.uniform(*TARGET_Y_RANGE, size=n)
    return [(round(float(x), TARGET_DECIMALS), round(float(y), TARGET_DECIMALS))
            for x, y in zip(xs, ys)]


def grid_targets(nx: int, ny: int) -> list[tuple[float, float]]:
    """An nx × ny grid spanning the target region, corners included (one
    point along an axis sits at the middle of its range)."""

    def axis(n, bounds):
        if n == 1:
            return [round(sum(bounds) / 2, TARGET_DECIMALS)]
        return [round(float(v), TARGET_DECIMALS)
                for v in np.linspace(*bounds, n)]

    return [
        (x, y)
        for y in axis(ny, TARGET_Y_RANGE)
        for x in axis(nx, TARGET_X_RANGE)
    ]


def _positions(targets, random_targets_n, target_seed: int,
               grid) -> list:
    """The explicit targets, then the random ones, then the grid."""
    positions = list(targets or [])
    if random_targets_n:
        positions += random_targets(random_targets_n, target_seed)
    if grid is not None:
        positions += grid_targets(*grid)
    return positions


def _check_unique(plan: list[EpisodeSpec]):
    ids = [spec.episode_id for spec in plan]
    if len(set(ids)) != len(ids):
        duplicate = next(i for i in ids if ids.count(i) > 1)
        raise ValueError(f"the plan has episode {duplicate} twice")


def make_plan(
    tools=BUILTIN_TOOLS,
    *,
    targets=None,
    random_targets_n=None,
    target_seed: int = 0,
    grid: tuple[int, int] | None = None,
    no_target_cases: int = 1,
    seeds: int = 1,
    first_seed: int = 0,
    mode: str = "run",
    use_localization: bool = True,
    scenario: str | None = None,
    memory_path: str | None = None,
    overrides: dict | None = None,
    tool_labels: dict | None = None,
) -> list[EpisodeSpec]:
    """Tools × target positions × seeds, then the no-target cases.

    Targets are the explicit `targets`, or `random_targets_n` seeded random
    ones, or a `grid` (nx, ny). Target episodes use seeds first_seed ..
    first_seed + seeds - 1. No-target case k (k = 0 .. K-1) uses the next
    block of seeds, first_seed + k·seeds + j, so every no-target episode is
    a different run (the scenario seed is the only thing that tells two of
    them apart)."""
    if seeds < 1:
        raise ValueError("seeds must be >= 1")
    if no_target_cases < 0:
        raise ValueError("no_target_cases must be >= 0")
    positions = _positions(targets, random_targets_n, target_seed, grid)
    overrides = tuple(sorted((overrides or {}).items()))
    tool_labels = tool_labels or {}
    common = dict(
        mode=mode,
        use_localization=use_localization,
        scenario=scenario,
        memory_path=memory_path,
        overrides=overrides,
    )
    plan = []
    for tool in tools:
        label = tool_labels.get(tool, "")
        for position in positions:
            for j in range(seeds):
                plan.append(
                    EpisodeSpec(
                        tool,
                        tuple(float(v) for v in position),
                        first_seed + j,
                        tool_label=label,
                        **common,
                    )
                )
        for k in range(no_target_cases):
            for j in range(seeds):
                plan.append(
                    EpisodeSpec(
                        tool,
                        None,
                        first_seed + k * seeds + j,
                        tool_label=label,
                        **common,
                    )
                )
    _check_unique(plan)
    return plan


def apply_overrides(scenario, overrides):
    """Sets dotted keys (`target.mass_kg`) on the scenario dataclass."""
    for key, value in overrides:
        *path, name = key.split(".")
        obj = scenario
        for part in path:
            obj = getattr(obj, part)
        if not hasattr(obj, name):
            raise ValueError(f"scenario has no key {key!r}")
        setattr(obj, name, value)
    return scenario


def scenario_for(spec: EpisodeSpec):
    """The spec's validated scenario (raises ScenarioError)."""
    from tbas_drake.experiments.scenario import load_scenario, validate_scenario

    scenario = load_scenario(spec.scenario)
    scenario.tool = spec.tool
    scenario.seed = spec.seed
    if spec.target_W is None:
        scenario.target.present = False
    else:
        scenario.target.present = True
        scenario.target.position_W = list(spec.target_W)
    apply_overrides(scenario, spec.overrides)
    return validate_scenario(scenario, spec.episode_id)
