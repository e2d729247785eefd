"""Many episodes at once: the evaluation engine behind `tbas evaluate`.

A plan is tools × target positions × seeds, plus no-target cases. Each
episode runs in a worker process (a local process pool, or the workers of a
Dask distributed cluster), and its record (the episode record of
docs/design.md, plus the episode's spec and the worker's peak memory) is written
atomically to OUT/episodes/<tool>_<target>_<seed>.json by this process, so
the workers need no shared file system. A record already there for the same
spec is not run again: an interrupted evaluation resumes where it stopped.
At the end OUT/summary.json, OUT/summary.csv and the plots are written.

    plan = make_plan(["T", "I"], random_targets=4, no_target_cases=1,
                     seeds=2)
    summary = run_evaluation(plan, "out/evaluation", workers=2)

An episode's right outcome is "retrieved" when its target lies within the
tool's pull reach (tool_pull_reach_m: scoring.pull_reach_m, a brute-force
search over the arm's joint angles for where a face of the tool's true
outline can get behind a target and pull it in, independent of the
planner's own reach), "not_found" when there is no target. A target beyond
the pull reach is a beyond-reach case, counted apart: the success rate is
over the other episodes, and the summary lists the beyond-reach cases with
their outcomes (`not_found` is right there, and so is a true retrieval: a
first touch may have pushed the target within reach). Between the pull
reach and the touch reach (tool_reach_m: the bare hand's reach plus the
outline's farthest point) the tool can touch the target but not pull it in.
A "retrieved" counts only if the target's final position (ground truth)
is clear of the screen and within the bare hand's reach, and no episode
whose target left the table (`target_off_table` in the record) succeeds.
In `identify` mode (no retrieval) an episode succeeds when the tool was
detected. An episode whose function raises is recorded with outcome "error"
and its message, and the evaluation goes on.

This module imports pydrake only inside the worker's episode function, so
the parent and the plan are cheap.
"""

from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
import csv
import dataclasses as dc
import io
import json
import math
import multiprocessing
import os
from pathlib import Path
import re
import resource
import statistics
import sys
import tempfile
import time
import traceback
from typing import Callable

import numpy as np

from tbas_drake.core.arm_model import BARE_REACH_M, ArmParameters
from tbas_drake.experiments.files import (
    file_mode,
    write_json_atomic,
    write_text_atomic,
)

BUILTIN_TOOLS = ("I", "T", "F", "branch", "cloud")
# A local worker process is replaced after this many episodes (each
# leaves its diagram behind in memory).
EPISODES_PER_WORKER = 10
# The target's radius in the world (ground truth, for scoring only).
TARGET_RADIUS_M = 0.03
# Random and grid targets lie in this region, under the blinder.
TARGET_X_RANGE = (-0.3, 0.3)
TARGET_Y_RANGE = (0.6, 0.9)
ENGINES = ("local", "dask")
SUMMARY_VERSION = 1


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
        return self.tool_label or _safe(Path(self.tool).stem)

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


def _safe(text: str) -> str:
    return re.sub(r"[^A-Za-z0-9.-]+", "-", text) or "tool"


# ------------------------------------------------------------------ plans


def random_targets(n: int, seed: int = 0) -> list[tuple[float, float]]:
    """`n` positions drawn uniformly under the blinder, rounded to the
    millimetre (so a plan, and its file names, are reproducible)."""
    rng = np.random.default_rng(seed)
    xs = rng.uniform(*TARGET_X_RANGE, size=n)
    ys = rng.uniform(*TARGET_Y_RANGE, size=n)
    return [(round(float(x), 3), round(float(y), 3)) for x, y in zip(xs, ys)]


def grid_targets(nx: int, ny: int) -> list[tuple[float, float]]:
    """An nx × ny grid spanning the target region, corners included (one
    point along an axis sits at the middle of its range)."""

    def axis(n, bounds):
        if n == 1:
            return [round(sum(bounds) / 2, 3)]
        return [round(float(v), 3) for v in np.linspace(*bounds, n)]

    return [
        (x, y)
        for y in axis(ny, TARGET_Y_RANGE)
        for x in axis(nx, TARGET_X_RANGE)
    ]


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
    positions = list(targets or [])
    if random_targets_n:
        positions += random_targets(random_targets_n, target_seed)
    if grid is not None:
        positions += grid_targets(*grid)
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
    ids = [spec.episode_id for spec in plan]
    if len(set(ids)) != len(ids):
        duplicate = next(i for i in ids if ids.count(i) > 1)
        raise ValueError(f"the plan has episode {duplicate} twice")
    return plan


def tool_reach_m(tool) -> float:
    """The bare hand's reach plus the tool polygon's farthest point from
    the grip point G."""
    coords = np.asarray(tool.shape_G.exterior.coords)
    return BARE_REACH_M + float(np.max(np.hypot(coords[:, 0], coords[:, 1])))


def tool_pull_reach_m(tool) -> float:
    """The oracle for "within reach": how far from the base a face of the
    tool's true outline can still pull a target in (scoring.pull_reach_m
    over the arm's link lengths and joint limits, the world's target
    radius; none of the planner's code)."""
    from tbas_drake.experiments.scoring import pull_reach_m

    arm = ArmParameters()
    return pull_reach_m(tool.shape_G, TARGET_RADIUS_M,
                        link_lengths=arm.link_lengths_m,
                        q_lower=arm.position_lower_rad,
                        q_upper=arm.position_upper_rad)


def beyond_reach(spec: EpisodeSpec, reach_m: float) -> bool:
    """A `run` episode whose target lies beyond the tool's pull reach."""
    return (spec.mode == "run" and spec.target_W is not None
            and math.hypot(*spec.target_W) > reach_m)


def expected_outcome(spec: EpisodeSpec, reach_m: float) -> str | None:
    if spec.mode != "run":
        return None
    if spec.target_W is None or math.hypot(*spec.target_W) > reach_m:
        return "not_found"
    return "retrieved"


# -------------------------------------------------------- worker side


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
    from tbas_drake.world.scenario import load_scenario, validate_scenario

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


def run_spec_episode(spec: EpisodeSpec) -> dict:
    """The default episode function: one real episode, its record."""
    from tbas_drake.experiments.episode import run_episode
    from tbas_drake.experiments.payload import load_carryable_tool

    scenario = scenario_for(spec)
    result = run_episode(
        scenario,
        tool=load_carryable_tool(spec.tool),
        mode=spec.mode,
        use_localization=spec.use_localization,
        memory_path=spec.memory_path,
    )
    return result.record


def _peak_rss_mb() -> float:
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    # Linux reports kilobytes, macOS bytes.
    return peak / (1024.0 * 1024.0 if sys.platform == "darwin" else 1024.0)


def execute_spec(spec: EpisodeSpec, episode_fn: Callable | None = None) -> dict:
    """Runs in the worker: the episode's record, or an "error" record with
    the exception's message; plus the spec and the worker's peak memory."""
    episode_fn = episode_fn or run_spec_episode
    start = time.perf_counter()
    try:
        record = dict(episode_fn(spec))
    except Exception as e:  # noqa: BLE001 (one episode must not stop all)
        lines = str(e).strip().splitlines()
        record = {
            "tool": spec.label,
            "seed": spec.seed,
            "outcome": "error",
            "message": f"{type(e).__name__}: {lines[0] if lines else ''}",
            "traceback": traceback.format_exc(limit=8),
            "wall_time_s": time.perf_counter() - start,
        }
    record["spec"] = spec.to_dict()
    record["episode_id"] = spec.episode_id
    record["worker"] = {
        "pid": os.getpid(),
        "host": _hostname(),
        "peak_rss_mb": _peak_rss_mb(),
    }
    return record


def _hostname() -> str:
    try:
        return os.uname().nodename
    except AttributeError:  # pragma: no cover (not POSIX)
        return ""


# -------------------------------------------------------- parent side


def record_path(out: Path, spec: EpisodeSpec) -> Path:
    return Path(out) / "episodes" / f"{spec.episode_id}.json"


def load_finished(out: Path, spec: EpisodeSpec) -> dict | None:
    """The finished record of this spec in `out`, or None (missing,
    unreadable, or from a different spec)."""
    path = record_path(out, spec)
    try:
        record = json.loads(path.read_text())
    except (OSError, ValueError):
        return None
    if not isinstance(record, dict) or "outcome" not in record:
        return None
    if record.get("spec") != json.loads(json.dumps(spec.to_dict())):
        return None
    return record


def target_retrieved(final_W, blinder_x, blinder_y,
                     target_radius_m: float = TARGET_RADIUS_M,
                     bare_reach_m: float = BARE_REACH_M) -> bool:
    """Ground truth for `retrieved`: the target's final centre lies wholly
    clear of the screen and within the bare hand's reach."""
    if final_W is None:
        return False
    x, y = final_W
    (x0, x1), (y0, y1) = blinder_x, blinder_y
    r = target_radius_m
    clear = x <= x0 - r or x >= x1 + r or y <= y0 - r or y >= y1 + r
    return bool(clear and math.hypot(x, y) <= bare_reach_m)


def outcome_is_right(outcome: str, expected: str, target_out: bool,
                     target_present: bool) -> bool:
    """`retrieved` is right only if the ground truth agrees; where a target
    lies beyond the oracle's pull reach, `not_found` is right, and so is a
    true retrieval (a first touch may have pushed it within reach)."""
    if outcome == "retrieved":
        return target_out and target_present
    return outcome == expected


def _score(record: dict, spec: EpisodeSpec, reach_m: float,
           touch_reach_m: float | None = None) -> dict:
    expected = expected_outcome(spec, reach_m)
    outcome = record.get("outcome")
    if outcome == "error":
        success = False
    elif spec.mode == "run":
        blinder = scenario_for(spec).blinder
        target_out = target_retrieved(
            (record.get("target") or {}).get("final_W"),
            blinder.x_range, blinder.y_range)
        record["target_out"] = target_out
        success = outcome_is_right(outcome, expected, target_out,
                                   spec.target_W is not None)
        # A target knocked off the table is a failure, whatever was said.
        if record.get("target_off_table", False):
            success = False
    else:
        detected = (record.get("contingency") or {}).get("tool_detected")
        success = bool(detected)
    record["expected_outcome"] = expected
    record["beyond_reach"] = beyond_reach(spec, reach_m)
    record["pull_reach_m"] = reach_m
    record["tool_reach_m"] = touch_reach_m
    record["success"] = success
    return record


class _LocalEngine:
    """`workers` worker processes (the "spawn" start method: fork is unsafe
    with Drake's and VTK's threads), each a single-process pool given one
    episode at a time. A worker that dies (a crash in C++) takes only its
    own episode with it, recorded as an error, and is replaced. Each
    worker is also replaced after `episodes_per_worker` episodes: pydrake
    never frees a diagram holding Python LeafSystems (their bound-method
    callbacks keep them alive), about 16 MB per episode, so a long-lived
    worker would grow without bound. (ProcessPoolExecutor's own
    max_tasks_per_child deadlocks on Python 3.11, CPython gh-115634.)"""

    def __init__(self, workers: int,
                 episodes_per_worker: int = EPISODES_PER_WORKER):
        self.workers = workers
        self.episodes_per_worker = episodes_per_worker

    def run(self, specs, episode_fn):
        context = multiprocessing.get_context("spawn")
        queue = list(specs)
        running = {}  # future -> (pool, spec, episodes the pool has run)
        idle = []  # (pool, episodes run) that can take another
        try:
            while queue or running:
                while queue and len(running) < self.workers:
                    pool, used = idle.pop() if idle else (
                        ProcessPoolExecutor(max_workers=1,
                                            mp_context=context), 0)
                    spec = queue.pop(0)
                    future = pool.submit(execute_spec, spec, episode_fn)
                    running[future] = (pool, spec, used + 1)
                done, _ = wait(running, return_when=FIRST_COMPLETED)
                for future in done:
                    pool, spec, used = running.pop(future)
                    try:
                        record = future.result()
                    except BrokenProcessPool as e:
                        record = _died(spec, e)
                        used = self.episodes_per_worker  # it is gone
                    except Exception as e:  # noqa: BLE001 (unpicklable)
                        record = _died(spec, e)
                    if used >= self.episodes_per_worker:
                        pool.shutdown()
                    else:
                        idle.append((pool, used))
                    yield spec, record
        finally:
            for pool, _ in idle:
                pool.shutdown()
            for pool, _, _ in running.values():
                pool.shutdown(cancel_futures=True)


def _died(spec: EpisodeSpec, error: Exception) -> dict:
    """The record of an episode whose worker failed outside the episode
    function (the process died, or the record could not come back)."""
    text = str(error).strip().splitlines()
    return {
        "tool": spec.label,
        "seed": spec.seed,
        "outcome": "error",
        "message": f"the worker failed: {type(error).__name__}: "
        f"{text[0] if text else ''}",
        "spec": spec.to_dict(),
        "episode_id": spec.episode_id,
        "worker": None,
    }


class _InlineEngine:
    """In this process, one after another (tests, debugging)."""

    workers = 1

    def run(self, specs, episode_fn):
        for spec in specs:
            yield spec, execute_spec(spec, episode_fn)


class _DaskEngine:
    """The workers of a Dask distributed cluster: the one at `scheduler`
    (tcp://host:port), or a LocalCluster of `workers` single-threaded
    worker processes started here and closed at the end. Each worker must
    have this package installed (and the tool files it is given)."""

    def __init__(self, workers: int, scheduler: str | None = None):
        self.workers = workers
        self.scheduler = scheduler

    def run(self, specs, episode_fn):
        from distributed import Client, LocalCluster, as_completed

        cluster = None
        if self.scheduler is None:
            cluster = LocalCluster(
                n_workers=self.workers,
                threads_per_worker=1,
                processes=True,
                dashboard_address=None,
                memory_limit=0,
            )
            client = Client(cluster)
        else:
            client = Client(self.scheduler)
        try:
            futures = {}
            for spec in specs:
                # pure=False: two submissions are two runs; key by episode.
                future = client.submit(
                    execute_spec,
                    spec,
                    episode_fn,
                    pure=False,
                    key=f"tbas-{spec.episode_id}-{time.time_ns()}",
                )
                futures[future.key] = (future, spec)
            for future in as_completed([f for f, _ in futures.values()]):
                _, spec = futures[future.key]
                try:
                    record = future.result()
                except Exception as e:  # noqa: BLE001 (KilledWorker etc.)
                    record = _died(spec, e)
                yield spec, record
                future.release()
        finally:
            client.close()
            if cluster is not None:
                cluster.close()


def make_engine(engine: str, workers: int, scheduler: str | None = None,
                episodes_per_worker: int = EPISODES_PER_WORKER):
    if engine == "local":
        return _LocalEngine(workers, episodes_per_worker)
    if engine == "dask":
        return _DaskEngine(workers, scheduler)
    if engine == "inline":
        return _InlineEngine()
    raise ValueError(f"unknown engine {engine!r} (known: {ENGINES})")


def _reaches(plan) -> dict:
    from tbas_drake.experiments.payload import load_carryable_tool

    reaches = {}
    for spec in plan:
        if spec.tool not in reaches:
            reaches[spec.tool] = tool_pull_reach_m(
                load_carryable_tool(spec.tool))
    return reaches


def _touch_reaches(plan) -> dict:
    """tool_reach_m per tool, for the records (None if not a tool file)."""
    from tbas_drake.experiments.payload import load_carryable_tool

    reaches = {}
    for tool in {spec.tool for spec in plan}:
        try:
            reaches[tool] = tool_reach_m(load_carryable_tool(tool))
        except ValueError:
            reaches[tool] = None
    return reaches


def run_evaluation(
    plan: list[EpisodeSpec],
    out,
    *,
    workers: int | None = None,
    engine: str = "local",
    scheduler: str | None = None,
    episode_fn: Callable | None = None,
    progress: bool = True,
    retry_errors: bool = False,
    plots: bool = True,
    reaches: dict | None = None,
    episodes_per_worker: int = EPISODES_PER_WORKER,
) -> dict:
    """Runs the plan's unfinished episodes and writes every record, the
    summary (returned), the CSV table and the plots under `out`. A local
    worker process is replaced after `episodes_per_worker` episodes.

    `episode_fn(spec) -> record` replaces the real episode (it must be
    importable by the workers, i.e. a module-level function). `reaches`
    maps each spec.tool to its pull reach in m (default: tool_pull_reach_m
    of the tool files)."""
    from tqdm import tqdm

    out = Path(out)
    (out / "episodes").mkdir(parents=True, exist_ok=True)
    workers = workers or os.cpu_count() or 1
    reaches = reaches if reaches is not None else _reaches(plan)
    touch_reaches = _touch_reaches(plan)
    records, todo = {}, []
    for spec in plan:
        record = load_finished(out, spec)
        if record is None or (
            retry_errors and record.get("outcome") == "error"
        ):
            todo.append(spec)
        else:
            records[spec.episode_id] = record

    bar = tqdm(
        total=len(plan),
        initial=len(records),
        unit="episode",
        desc="tbas evaluate",
        disable=not progress,
        dynamic_ncols=True,
        file=sys.stderr,
    )
    _postfix(bar, records)
    start = time.perf_counter()
    if todo:
        runner = make_engine(engine, min(workers, len(todo)), scheduler,
                             episodes_per_worker)
        for spec, record in runner.run(todo, episode_fn):
            record = _score(record, spec, reaches[spec.tool],
                            touch_reaches.get(spec.tool))
            write_json_atomic(record_path(out, spec), record)
            records[spec.episode_id] = record
            _postfix(bar, records)
            bar.update(1)
    wall_s = time.perf_counter() - start
    bar.close()

    ordered = [records[spec.episode_id] for spec in plan]
    summary = summarise(ordered)
    summary["throughput"] = {
        "engine": engine,
        "workers": min(workers, max(len(todo), 1)),
        "episodes_run": len(todo),
        "episodes_resumed": len(plan) - len(todo),
        "wall_s": wall_s,
        "episodes_per_minute": (
            60.0 * len(todo) / wall_s if todo and wall_s > 0 else None
        ),
    }
    summary["machine"] = machine_description()
    summary["date"] = time.strftime("%Y-%m-%d %H:%M %Z")
    write_json_atomic(out / "summary.json", summary)
    write_text_atomic(out / "summary.csv", summary_csv(ordered))
    write_text_atomic(out / "summary.md", summary_markdown(summary))
    if plots:
        write_plots(summary, ordered, out)
    return summary


def machine_description() -> dict:
    import platform

    model = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                model = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return {
        "cpu": model,
        "cores": os.cpu_count(),
        "platform": platform.platform(),
        "python": platform.python_version(),
    }


def summary_markdown(summary: dict) -> str:
    """The results section's text: the table, the figures, the machine."""
    machine = summary.get("machine") or {}
    throughput = summary.get("throughput") or {}
    rate = throughput.get("episodes_per_minute")
    memory = summary["peak_rss_mb"]["max"]
    lines = [
        format_table(summary),
        "",
        f"{summary['episodes']} episodes, {summary['errors']} errors; "
        f"peak memory per worker "
        f"{'–' if memory is None else f'{memory:.0f} MB'}; "
        + (
            f"{rate:.2f} episodes/min with {throughput.get('workers')} "
            f"{throughput.get('engine')} workers. "
            if rate
            else ""
        )
        + f"Measured {summary.get('date')} on {machine.get('cpu')} "
        f"({machine.get('cores')} cores), {machine.get('platform')}.",
        "",
        "![success and actions per tool](success_per_tool.png)",
        "![module errors per tool](module_errors_per_tool.png)",
        "",
    ]
    lines[2:2] = _beyond_reach_lines(summary)
    return "\n".join(lines)


def _beyond_reach_lines(summary: dict) -> list[str]:
    """What the table's columns mean, and the beyond-reach cases one by
    one (they are not in the success rate)."""
    lines = [
        "Success is over the episodes within the tool's pull reach and the "
        "no-target cases; beyond reach counts the episodes whose target lies "
        "beyond it (not_found, or a true retrieval, is right there). "
        "Contact error is each felt contact's against Drake's tool–target "
        "contact; a false contact was felt with no tool–target contact "
        "then, a missed one is a tool–target contact that none felt.",
        "",
    ]
    cases = summary.get("beyond_reach_cases") or []
    if cases:
        lines += ["| beyond reach | distance (m) | pull reach (m) | outcome "
                  "| right |", "|---|---|---|---|---|"]
        for case in cases:
            reach = case.get("pull_reach_m")
            lines.append(
                f"| {case['episode_id']} | {case['distance_m']:.3f} | "
                f"{'–' if reach is None else format(reach, '.3f')} | "
                f"{case['outcome']} | {'yes' if case['right'] else 'no'} |")
        lines.append("")
    return lines


def _postfix(bar, records):
    scored = [r.get("success") for r in records.values()
              if not r.get("beyond_reach")]
    scored = [s for s in scored if s is not None]
    if scored:
        bar.set_postfix(
            success=f"{sum(scored) / len(scored):.0%}", refresh=False
        )


# ------------------------------------------------------------ summary

MODULE_ERRORS = (
    "inertia_mass_rel",
    "inertia_com_rel",
    "inertia_izz_rel",
    "contact_error_m",
    "iou_truth",
    "detected_at_s",
)


def _get(record, *keys):
    value = record
    for key in keys:
        if not isinstance(value, dict):
            return None
        value = value.get(key)
    return value


def _finite(value):
    return (
        isinstance(value, (int, float))
        and not isinstance(value, bool)
        and math.isfinite(value)
    )


def _median(values):
    values = [float(v) for v in values if _finite(v)]
    return statistics.median(values) if values else None


def module_errors(record: dict) -> dict:
    """One episode's module errors: lists, so that tools pool them."""
    rel = _get(record, "inertia", "rel_error") or {}
    contacts = record.get("contacts") or []
    return {
        "inertia_mass_rel": [rel.get("mass")],
        "inertia_com_rel": [rel.get("com")],
        "inertia_izz_rel": [rel.get("izz")],
        "contact_error_m": [
            c.get("error_m") for c in contacts if isinstance(c, dict)
        ],
        "iou_truth": [_get(record, "body_schema", "iou_truth")],
        "detected_at_s": [_get(record, "contingency", "detected_at_s")],
    }


CONTACT_COUNTS = ("felt", "scored", "false_contacts", "target_contacts",
                  "missed_contacts")


def contact_counts(records: list[dict]) -> dict:
    """The records' contact_scoring counts, summed (records without one,
    e.g. errors and `identify` episodes, add nothing)."""
    totals = {name: 0 for name in CONTACT_COUNTS}
    for record in records:
        counts = record.get("contact_scoring")
        if isinstance(counts, dict):
            for name in CONTACT_COUNTS:
                value = counts.get(name)
                if isinstance(value, int) and not isinstance(value, bool):
                    totals[name] += value
    return totals


def _outcome_counts(records: list[dict]) -> dict:
    outcomes = {}
    for record in records:
        key = str(record.get("outcome"))
        outcomes[key] = outcomes.get(key, 0) + 1
    return outcomes


def _beyond_reach_summary(records: list[dict]) -> dict:
    beyond = [r for r in records if r.get("beyond_reach")]
    return {
        "episodes": len(beyond),
        "right": sum(bool(r.get("success")) for r in beyond),
        "outcomes": _outcome_counts(beyond),
    }


def _group_summary(records: list[dict]) -> dict:
    # Beyond-reach cases are counted apart, not in the success rate.
    scored = [r.get("success") for r in records
              if r.get("success") is not None and not r.get("beyond_reach")]
    pooled = {name: [] for name in MODULE_ERRORS}
    for record in records:
        for name, values in module_errors(record).items():
            pooled[name] += values
    outcomes = _outcome_counts(records)
    return {
        "episodes": len(records),
        "success_rate": (sum(scored) / len(scored)) if scored else None,
        "scored_episodes": len(scored),
        "beyond_reach": _beyond_reach_summary(records),
        "errors": sum(r.get("outcome") == "error" for r in records),
        "outcomes": outcomes,
        "actions_median": _median(r.get("actions") for r in records),
        "sim_time_s_median": _median(r.get("sim_time_s") for r in records),
        "wall_time_s_median": _median(r.get("wall_time_s") for r in records),
        "module_errors_median": {
            name: _median(values) for name, values in pooled.items()
        },
        "contact_scoring": contact_counts(records),
    }


def _tool_of(record: dict) -> str:
    return _get(record, "spec", "tool_label") or record.get("tool") or "?"


def summarise(records: list[dict]) -> dict:
    """summary.json: overall and per-tool success, medians of actions and
    sim time, and the module errors' medians (contact errors pooled over
    every scored contact of the group's episodes), plus peak worker memory.

    `success_rate` is over `scored_episodes`: every episode with a success
    value except the beyond-reach cases, which `beyond_reach` counts apart
    (episodes, right, outcomes) and `beyond_reach_cases` lists.
    `contact_scoring` sums the records' counts: felt (located felt
    contacts), scored (against a tool–target contact), false_contacts (felt,
    no tool–target contact then), target_contacts (Drake's tool–target
    contacts that count) and missed_contacts (of those, none felt)."""
    overall = _group_summary(records)
    tools = {}
    for record in records:
        tools.setdefault(_tool_of(record), []).append(record)
    memory = [_get(r, "worker", "peak_rss_mb") for r in records]
    memory = [m for m in memory if _finite(m)]
    summary = {
        "version": SUMMARY_VERSION,
        "episodes": overall["episodes"],
        "success_rate": overall["success_rate"],
        "scored_episodes": overall["scored_episodes"],
        "beyond_reach": overall["beyond_reach"],
        "beyond_reach_cases": [
            {
                "episode_id": r.get("episode_id"),
                "tool": _tool_of(r),
                "target_W": _get(r, "spec", "target_W"),
                "distance_m": math.hypot(*_get(r, "spec", "target_W")),
                "pull_reach_m": r.get("pull_reach_m"),
                "outcome": r.get("outcome"),
                "target_out": r.get("target_out"),
                "right": r.get("success"),
            }
            for r in records
            if r.get("beyond_reach") and _get(r, "spec", "target_W")
        ],
        "errors": overall["errors"],
        "outcomes": overall["outcomes"],
        "actions_median": overall["actions_median"],
        "sim_time_s_median": overall["sim_time_s_median"],
        "module_errors_median": overall["module_errors_median"],
        "contact_scoring": overall["contact_scoring"],
        "per_tool": {
            tool: _group_summary(group) for tool, group in tools.items()
        },
        "peak_rss_mb": {
            "max": max(memory) if memory else None,
            "median": _median(memory),
        },
        "error_messages": sorted(
            {
                str(r.get("message"))
                for r in records
                if r.get("outcome") == "error"
            }
        ),
    }
    return summary


CSV_COLUMNS = (
    "episode_id",
    "tool",
    "target_x",
    "target_y",
    "seed",
    "mode",
    "use_localization",
    "expected_outcome",
    "outcome",
    "success",
    "beyond_reach",
    "target_off_table",
    "actions",
    "sim_time_s",
    "wall_time_s",
    "inertia_mass_rel",
    "inertia_com_rel",
    "inertia_izz_rel",
    "contacts",
    "contacts_scored",
    "false_contacts",
    "target_contacts",
    "missed_contacts",
    "contact_error_m_median",
    "iou_truth",
    "detected_at_s",
    "peak_rss_mb",
    "message",
)


def summary_csv(records: list[dict]) -> str:
    buffer = io.StringIO()
    writer = csv.DictWriter(buffer, fieldnames=CSV_COLUMNS, lineterminator="\n")
    writer.writeheader()
    for record in records:
        errors = module_errors(record)
        target = _get(record, "spec", "target_W") or [None, None]
        writer.writerow(
            {
                "episode_id": record.get("episode_id"),
                "tool": _tool_of(record),
                "target_x": target[0],
                "target_y": target[1],
                "seed": record.get("seed", _get(record, "spec", "seed")),
                "mode": _get(record, "spec", "mode"),
                "use_localization": _get(record, "spec", "use_localization"),
                "expected_outcome": record.get("expected_outcome"),
                "outcome": record.get("outcome"),
                "success": record.get("success"),
                "beyond_reach": record.get("beyond_reach"),
                "target_off_table": record.get("target_off_table"),
                "actions": record.get("actions"),
                "sim_time_s": record.get("sim_time_s"),
                "wall_time_s": record.get("wall_time_s"),
                "inertia_mass_rel": errors["inertia_mass_rel"][0],
                "inertia_com_rel": errors["inertia_com_rel"][0],
                "inertia_izz_rel": errors["inertia_izz_rel"][0],
                "contacts": len(record.get("contacts") or []),
                "contacts_scored": _get(record, "contact_scoring", "scored"),
                "false_contacts": _get(
                    record, "contact_scoring", "false_contacts"),
                "target_contacts": _get(
                    record, "contact_scoring", "target_contacts"),
                "missed_contacts": _get(
                    record, "contact_scoring", "missed_contacts"),
                "contact_error_m_median": _median(errors["contact_error_m"]),
                "iou_truth": errors["iou_truth"][0],
                "detected_at_s": errors["detected_at_s"][0],
                "peak_rss_mb": _get(record, "worker", "peak_rss_mb"),
                "message": record.get("message"),
            }
        )
    return buffer.getvalue()


# -------------------------------------------------------------- plots


def _save_figure(fig, path: Path):
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.")
    os.close(fd)
    try:
        fig.savefig(tmp, format="png", dpi=110)
        os.chmod(tmp, file_mode())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def write_plots(summary: dict, records: list[dict], out: Path):
    """success_per_tool.png (success rate and actions per tool) and
    module_errors_per_tool.png (one box plot per module error)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    tools = list(summary["per_tool"])
    per_tool = summary["per_tool"]
    fig, (ax_success, ax_actions) = plt.subplots(1, 2, figsize=(9, 3.6))
    rates = [per_tool[t]["success_rate"] or 0.0 for t in tools]
    ax_success.bar(tools, rates, color="tab:green")
    ax_success.set_ylim(0, 1.05)
    ax_success.set_ylabel("success rate")
    for i, t in enumerate(tools):
        ax_success.text(
            i,
            rates[i] + 0.02,
            f"n={per_tool[t]['episodes']}",
            ha="center",
            fontsize=8,
        )
    actions = {
        t: [r.get("actions") for r in records if _tool_of(r) == t]
        for t in tools
    }
    data = [
        [float(a) for a in actions[t] if _finite(a)] or [math.nan]
        for t in tools
    ]
    ax_actions.boxplot(data, tick_labels=tools)
    ax_actions.set_ylabel("actions per episode")
    fig.suptitle(
        f"{summary['episodes']} episodes, success "
        f"{(summary['success_rate'] or 0):.0%}"
    )
    fig.tight_layout()
    _save_figure(fig, out / "success_per_tool.png")
    plt.close(fig)

    titles = {
        "inertia_mass_rel": "mass rel. error",
        "inertia_com_rel": "COG rel. error",
        "inertia_izz_rel": "Izz rel. error",
        "contact_error_m": "contact error (m)",
        "iou_truth": "polygon IoU",
        "detected_at_s": "tool detected at (s)",
    }
    fig, axes = plt.subplots(2, 3, figsize=(11, 6))
    for ax, name in zip(axes.flat, MODULE_ERRORS):
        data = []
        for t in tools:
            values = []
            for record in records:
                if _tool_of(record) == t:
                    values += [
                        float(v)
                        for v in module_errors(record)[name]
                        if _finite(v)
                    ]
            data.append(values or [math.nan])
        ax.boxplot(data, tick_labels=tools)
        ax.set_title(titles[name], fontsize=10)
        if all(math.isnan(values[0]) for values in data):
            ax.text(
                0.5,
                0.5,
                "no data",
                transform=ax.transAxes,
                ha="center",
                va="center",
                color="gray",
            )
            ax.set_yticks([])
    fig.tight_layout()
    _save_figure(fig, out / "module_errors_per_tool.png")
    plt.close(fig)


# ------------------------------------------------------ `tbas evaluate`


def _int_at_least(low):
    import argparse

    def parse(text):
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(
                f"invalid int value: {text!r}"
            ) from None
        if value < low:
            raise argparse.ArgumentTypeError(f"must be >= {low}, got {value}")
        return value

    return parse


def _positive_float(text):
    import argparse

    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"invalid float value: {text!r}"
        ) from None
    if not (math.isfinite(value) and value > 0):
        raise argparse.ArgumentTypeError(f"must be > 0, got {text}")
    return value


def add_evaluate_command(commands):
    """The `tbas evaluate` subparser (called by tbas_drake.experiments.cli)."""
    p = commands.add_parser(
        "evaluate", help="many episodes in parallel; summary and plots"
    )
    p.add_argument(
        "--tools",
        nargs="+",
        default=list(BUILTIN_TOOLS),
        metavar="TOOL",
        help="tool names or tool files (default: the five built-in tools)",
    )
    where = p.add_mutually_exclusive_group()
    where.add_argument(
        "--targets",
        type=_int_at_least(0),
        metavar="N",
        help="N seeded random target positions under the blinder (default 4)",
    )
    where.add_argument(
        "--grid",
        nargs=2,
        type=_int_at_least(1),
        metavar=("NX", "NY"),
        help="an NX × NY grid of target "
        "positions over x in [-0.3, 0.3], y in [0.6, 0.9]",
    )
    p.add_argument(
        "--target-seed",
        type=_int_at_least(0),
        default=0,
        help="seed of the random target positions (default 0)",
    )
    p.add_argument(
        "--no-target-cases",
        type=_int_at_least(0),
        default=1,
        metavar="K",
        help="no-target episodes per tool and seed (default 1)",
    )
    p.add_argument(
        "--seeds",
        type=_int_at_least(1),
        default=1,
        metavar="S",
        help="seeds per case (default 1)",
    )
    p.add_argument(
        "--first-seed",
        type=_int_at_least(0),
        default=0,
        help="the first seed (default 0)",
    )
    p.add_argument(
        "--workers",
        type=_int_at_least(1),
        metavar="W",
        help="worker processes (default: all cores)",
    )
    p.add_argument(
        "--out",
        default="out/evaluation",
        help="output directory (default: out/evaluation)",
    )
    p.add_argument("--scenario", help="scenario YAML for every episode")
    p.add_argument(
        "--time-limit",
        type=_positive_float,
        metavar="SECONDS",
        help="override the scenario's time_limit_s",
    )
    p.add_argument(
        "--mode",
        choices=("run", "identify"),
        default="run",
        help="whole episodes, or swing and assimilation only",
    )
    p.add_argument(
        "--baseline",
        action="store_true",
        help="no contact localisation (use_localization=False)",
    )
    p.add_argument(
        "--memory",
        help="associative memory file (default: "
        "models/memory/default_memory.json)",
    )
    p.add_argument(
        "--engine",
        choices=ENGINES,
        default="local",
        help="local process pool, or Dask distributed",
    )
    p.add_argument(
        "--scheduler",
        metavar="ADDRESS",
        help="Dask scheduler, e.g. tcp://host:8786 (default: a "
        "LocalCluster of --workers processes)",
    )
    p.add_argument(
        "--retry-errors",
        action="store_true",
        help="run again the episodes recorded as errors",
    )
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    return p


def plan_from_args(args) -> list[EpisodeSpec]:
    """The plan the command line asks for, every input checked (raises
    BadInput, ToolFileError or ScenarioError)."""
    from tbas_drake.core.paths import MODELS_DIR
    from tbas_drake.experiments.bad_input import BadInput
    from tbas_drake.experiments.payload import load_carryable_tool
    from tbas_drake.world.scenario import load_scenario

    default_memory = MODELS_DIR / "memory" / "default_memory.json"
    load_scenario(args.scenario)  # a bad file fails here, once
    labels = {}
    for name in args.tools:
        label = _safe(load_carryable_tool(name).name)
        if label in labels.values():
            raise BadInput(
                f"tbas evaluate: --tools: two tools are named {label!r}"
            )
        labels[name] = label
    if args.scheduler is not None and args.engine != "dask":
        raise BadInput("tbas evaluate: --scheduler needs --engine dask")
    if args.engine == "dask":
        try:
            import distributed  # noqa: F401
        except ImportError:
            raise BadInput(
                "tbas evaluate: --engine dask needs the "
                "'distributed' extra (pip install "
                "'tbas-drake[distributed]')"
            ) from None
    use_localization = not args.baseline
    if args.memory is not None and not Path(args.memory).is_file():
        raise BadInput(f"tbas evaluate: --memory {args.memory}: no such file")
    if args.memory is not None:
        from tbas_drake.sensation.associative_memory import load_memory

        load_memory(args.memory)  # a corrupt file fails here, once
    if (
        args.mode == "run"
        and use_localization
        and args.memory is None
        and not default_memory.is_file()
    ):
        raise BadInput(
            f"tbas evaluate: no associative memory at "
            f"{default_memory} (run `tbas learn`, give --memory, "
            "or use --baseline or --mode identify)"
        )
    overrides = {}
    if args.time_limit is not None:
        overrides["time_limit_s"] = args.time_limit
    n_random = (
        4 if args.targets is None and args.grid is None else (args.targets)
    )
    plan = make_plan(
        args.tools,
        random_targets_n=n_random,
        target_seed=args.target_seed,
        grid=tuple(args.grid) if args.grid else None,
        no_target_cases=args.no_target_cases,
        seeds=args.seeds,
        first_seed=args.first_seed,
        mode=args.mode,
        use_localization=use_localization,
        scenario=(
            str(Path(args.scenario).resolve()) if args.scenario else None
        ),
        memory_path=(str(Path(args.memory).resolve()) if args.memory else None),
        overrides=overrides,
        tool_labels={name: labels[name] for name in args.tools},
    )
    if not plan:
        raise BadInput(
            "tbas evaluate: the plan is empty (no targets and "
            "no no-target cases)"
        )
    # Tool files travel by path: make them absolute for the workers.
    plan = [
        dc.replace(spec, tool=str(Path(spec.tool).resolve()))
        if Path(spec.tool).suffix in (".yaml", ".yml")
        else spec
        for spec in plan
    ]
    for spec in plan:
        scenario_for(spec)
    return plan


def evaluate_command(args) -> int:
    """`tbas evaluate`: exit 0 when the evaluation ran, whatever the
    episodes' outcomes."""
    from tbas_drake.experiments.bad_input import BadInput, check_output_dir

    out = Path(args.out)
    check_output_dir(out)
    plan = plan_from_args(args)
    if not args.quiet:
        print(
            f"tbas evaluate: {len(plan)} episodes, engine {args.engine}, "
            f"out {out}",
            flush=True,
        )
    if args.scheduler is not None:
        _check_scheduler(args.scheduler, BadInput)
    summary = run_evaluation(
        plan,
        out,
        workers=args.workers,
        engine=args.engine,
        scheduler=args.scheduler,
        progress=not args.quiet,
        retry_errors=args.retry_errors,
    )
    if not args.quiet:
        print(format_table(summary), flush=True)
        print(f"wrote {out}/summary.json, summary.csv and plots", flush=True)
    return 0


def _check_scheduler(address: str, bad_input):
    """Connects once before anything is written, so an unreachable or
    malformed address is bad input, not a traceback after OUT exists."""
    from distributed import Client

    try:
        Client(address, timeout="10s").close()
    except (OSError, TimeoutError, ValueError, TypeError) as e:
        text = str(e).strip().splitlines()
        raise bad_input(
            f"tbas evaluate: --scheduler {address}: "
            f"{text[0] if text else type(e).__name__}"
        ) from None


def format_table(summary: dict) -> str:
    """The per-tool table, as Markdown (README's results section)."""

    def show(value, spec):
        return "–" if value is None else format(value, spec)

    lines = [
        "| tool | episodes | success | beyond reach | actions | "
        "sim time (s) | mass err | COG err | Izz err | contact err (mm) | "
        "false contacts | missed contacts | IoU | detected at (s) |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    rows = list(summary["per_tool"].items()) + [
        (
            "all",
            {
                **summary,
                "module_errors_median": summary["module_errors_median"],
            },
        )
    ]
    for tool, group in rows:
        errors = group["module_errors_median"]
        contact = errors["contact_error_m"]
        beyond = group.get("beyond_reach") or {}
        counts = group.get("contact_scoring") or {}
        lines.append(
            f"| {tool} | {group['episodes']} | "
            f"{show(group['success_rate'], '.0%')} | "
            f"{beyond.get('episodes', 0)} ({beyond.get('right', 0)} right) | "
            f"{show(group['actions_median'], '.0f')} | "
            f"{show(group['sim_time_s_median'], '.1f')} | "
            f"{show(errors['inertia_mass_rel'], '.1%')} | "
            f"{show(errors['inertia_com_rel'], '.1%')} | "
            f"{show(errors['inertia_izz_rel'], '.1%')} | "
            f"{show(None if contact is None else 1000 * contact, '.0f')} | "
            f"{counts.get('false_contacts', 0)} of "
            f"{counts.get('felt', 0)} felt | "
            f"{counts.get('missed_contacts', 0)} of "
            f"{counts.get('target_contacts', 0)} | "
            f"{show(errors['iou_truth'], '.2f')} | "
            f"{show(errors['detected_at_s'], '.2f')} |"
        )
    return "\n".join(lines)
