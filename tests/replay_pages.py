"""One default episode through `tbas run --replay`, shared by
tests/test_replay.py and tests/test_replay_browser.py (and their
pytest-xdist workers), and the reading of its replay.html: Meshcat's
messages, decoded."""

import base64
import fcntl
import json
import os
from pathlib import Path
import re
import shutil

import msgpack
import numpy as np

from tbas_drake.experiments import cli

# The default episode (retrieved after ~20 s simulated); the bound keeps a
# planner change from making the test long.
SCENARIO_YAML = "time_limit_s: 40.0\n"
ARM = "/drake/visualizer/arm"
LINKS = [f"{ARM}/link{i}" for i in (1, 2, 3)]
TOOL = "/drake/visualizer/tool/tool"
TARGET = "/drake/visualizer/target/target"
# Written last into a directory that made_once filled.
DONE = ".done"


def made_once(tmp_path_factory, name: str, make) -> Path:
    """A directory that make(directory) filled once in this test session:
    pytest-xdist's workers share it (the first fills it under a lock, the
    others wait for it), so the episode runs once, not once a worker."""
    if "PYTEST_XDIST_WORKER" not in os.environ:
        directory = tmp_path_factory.mktemp(name)
        make(directory)
        return directory
    root = tmp_path_factory.getbasetemp().parent  # the session's, shared
    directory = root / name
    with open(root / f"{name}.lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        if not (directory / DONE).exists():
            shutil.rmtree(directory, ignore_errors=True)
            directory.mkdir()
            make(directory)
            (directory / DONE).touch()
    return directory


def _run_with_replay(root: Path):
    scenario = root / "short.yaml"
    scenario.write_text(SCENARIO_YAML)
    code = cli.main(["run", "--replay", "--no-video", "--quiet",
                     "--scenario", str(scenario), "--out", str(root / "out")])
    assert code == 0


def replay_run(tmp_path_factory) -> dict:
    """The episode, made once a session (made_once): its scenario file,
    output directory, record, page and the page's Meshcat messages."""
    root = made_once(tmp_path_factory, "replay_run", _run_with_replay)
    scenario, out = root / "short.yaml", root / "out"
    record = json.loads((out / "episode.json").read_text())
    html = (out / "replay.html").read_text()
    return {"scenario": scenario, "out": out, "record": record,
            "html": html, "messages": meshcat_messages(html)}


def meshcat_messages(html: str) -> list[dict]:
    """The Meshcat commands StaticHtml embedded (msgpack, base64 data:
    URLs), decoded."""
    found = re.findall(
        r'fetch\("data:application/octet-binary;base64,([A-Za-z0-9+/=]*)"\)',
        html)
    return [msgpack.unpackb(base64.b64decode(b64), strict_map_key=False)
            for b64 in found]


def animation_tracks(messages) -> dict:
    """{path: {track name: [(frame, value), ...]}} of the animation."""
    (animation,) = [m for m in messages if m["type"] == "set_animation"]
    return {a["path"]: {t["name"]: [(k["time"], k["value"])
                                    for k in t["keys"]]
                        for t in a["clip"]["tracks"]}
            for a in animation["animations"]}


def value_at(keys, frame):
    """A track's value at `frame` (keys held between, as the replay's
    keys are laid out)."""
    before = [value for f, value in keys if f <= frame]
    return before[-1]


def last_transform(messages, path) -> np.ndarray:
    matrices = [m["matrix"] for m in messages
                if m["type"] == "set_transform" and m["path"] == path]
    return np.array(matrices[-1]).reshape(4, 4).T  # column-major
