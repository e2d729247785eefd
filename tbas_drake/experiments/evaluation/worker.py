"""What a worker does with one EpisodeSpec: runs its episode and returns
the record, with the spec and the worker's peak memory; an episode that
raises, or a worker that fails, gives an "error" record instead."""

import os
import resource
import sys
import time
import traceback
from typing import Callable

from tbas_drake.experiments.evaluation.plan import EpisodeSpec, scenario_for

# ru_maxrss is in kilobytes on Linux, in bytes on macOS.
BYTES_PER_KB = 1024.0
# The frames of an error's traceback that its record keeps.
TRACEBACK_FRAMES = 8


def run_spec_episode(spec: EpisodeSpec) -> dict:
    """The default episode function: one real episode, its record."""
    from tbas_drake.experiments.episode import run_episode
    from tbas_drake.experiments.payload import load_carryable_tool

    scenario = scenario_for(spec)
    # A scenario whose hand starts empty (`tool: null`, by an override)
    # takes its tool from the table.
    tool = (None if scenario.tool is None
            else load_carryable_tool(scenario.tool))
    result = run_episode(
        scenario,
        tool=tool,
        empty_hand=tool is None,
        mode=spec.mode,
        use_localization=spec.use_localization,
        memory_path=spec.memory_path,
    )
    return result.record


def _peak_rss_mb() -> float:
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    return peak / (BYTES_PER_KB * BYTES_PER_KB if sys.platform == "darwin"
                   else BYTES_PER_KB)


def _first_line(error: Exception) -> str:
    lines = str(error).strip().splitlines()
    return lines[0] if lines else ""


def execute_spec(spec: EpisodeSpec, episode_fn: Callable | None = None) -> dict:
    """Runs in the worker: the episode's record, or an "error" record with
    the exception's message; plus the spec and the worker's peak memory."""
    episode_fn = episode_fn or run_spec_episode
    start = time.perf_counter()
    try:
        record = dict(episode_fn(spec))
    except Exception as e:  # noqa: BLE001 (one episode must not stop all)
        record = {
            "tool": spec.label,
            "seed": spec.seed,
            "outcome": "error",
            "message": f"{type(e).__name__}: {_first_line(e)}",
            "traceback": traceback.format_exc(limit=TRACEBACK_FRAMES),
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


def worker_failed(spec: EpisodeSpec, error: Exception) -> dict:
    """The record of an episode whose worker failed outside the episode
    function (the process died, or the record could not come back)."""
    return {
        "tool": spec.label,
        "seed": spec.seed,
        "outcome": "error",
        "message": f"the worker failed: {type(error).__name__}: "
        f"{_first_line(error)}",
        "spec": spec.to_dict(),
        "episode_id": spec.episode_id,
        "worker": None,
    }
