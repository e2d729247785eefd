"""The same seed gives the same episode record on an idle machine and on a
loaded one: nothing in the loop (RRT-Connect included) is bounded by time."""

import json
import subprocess
import sys

from tbas_drake.episode import run_episode
from tbas_drake.scenario import load_scenario

BUSY_LOOP = "while True: pass"


def _record_without_wall_time(record) -> str:
    return json.dumps(
        {k: v for k, v in record.items() if k != "wall_time_s"},
        sort_keys=True)


def _default_episode() -> dict:
    record = run_episode(load_scenario()).record
    assert record["outcome"] == "retrieved", record.get("events")
    return record


def test_same_seed_same_record_under_load():
    idle = _default_episode()
    # Two CPU-hungry processes, one per core of a 2-core machine, beside
    # the second run.
    hogs = [subprocess.Popen([sys.executable, "-c", BUSY_LOOP])
            for _ in range(2)]
    try:
        loaded = _default_episode()
    finally:
        for hog in hogs:
            hog.kill()
            hog.wait()
    assert loaded["actions"] == idle["actions"]
    assert loaded["target"]["final_W"] == idle["target"]["final_W"]
    assert loaded["contacts"] == idle["contacts"]
    assert _record_without_wall_time(loaded) == _record_without_wall_time(
        idle)
