"""The `tbas` command: outputs, and bad input as one line and exit 2."""

import json
from pathlib import Path
import subprocess
import sys

import pytest

from tbas_drake.cli import main


def _tbas(*args, cwd=None):
    return subprocess.run([sys.executable, "-m", "tbas_drake.cli", *args],
                          capture_output=True, text=True, cwd=cwd,
                          timeout=300)


def test_identify_writes_the_record_and_contact_sheet(tmp_path: Path):
    out = tmp_path / "episode"
    done = _tbas("identify", "--tool", "I", "--seed", "3", "--out", str(out))
    assert done.returncode == 0, done.stderr
    assert "phase = swing" in done.stdout
    record = json.loads((out / "episode.json").read_text())
    assert record["tool"] == "I" and record["seed"] == 3
    assert (out / "camera_contact_sheet.png").stat().st_size > 10_000
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]


def _bad_tool(tmp_path, text):
    path = tmp_path / "bad_tool.yaml"
    path.write_text(text)
    return str(path)


BAD = {
    "unknown tool": (["--tool", "spoon"], "unknown tool 'spoon'"),
    "missing file": (["--tool", "nowhere/tool.yaml"], "no such tool file"),
    "malformed": (["--tool", "MALFORMED"], "malformed YAML"),
    "self-intersecting": (["--tool", "BOWTIE"], "self-intersecting"),
    "negative mass": (["--tool", "NEGATIVE"], "mass must be positive"),
    "unknown option": (["--colour", "red"], "unrecognized arguments"),
    "bad seed": (["--seed", "x"], "invalid int value"),
    "target off table": (["--target", "0.1", "-0.5"], "off the table"),
    "scenario key": (["--scenario", "SCENARIO"], "unknown to the schema"),
}

BAD_FILES = {
    "MALFORMED": "name: [oops\n",
    "BOWTIE": ("name: b\ncolor: [1, 0, 0]\nthickness: 0.02\nmass: 0.1\n"
               "parts:\n  - [[0, 0], [0.3, 0.02], [0.3, 0], [0, 0.02]]\n"),
    "NEGATIVE": ("name: n\ncolor: [1, 0, 0]\nthickness: 0.02\nmass: -0.1\n"
                 "parts:\n  - [[0, 0], [0.3, 0], [0.3, 0.02], [0, 0.02]]\n"),
}


@pytest.mark.parametrize("case", sorted(BAD))
def test_bad_input_is_one_line_exit_2_and_writes_nothing(case, tmp_path,
                                                         capsys):
    args, expected = BAD[case]
    files = {}
    for name, text in BAD_FILES.items():
        files[name] = _bad_tool(tmp_path, text).replace(
            "bad_tool", name.lower())
        Path(files[name]).write_text(text)
    scenario = tmp_path / "scenario.yaml"
    scenario.write_text("targt: {present: false}\n")
    files["SCENARIO"] = str(scenario)
    args = [files.get(a, a) for a in args]
    out = tmp_path / "out"
    command = "run"
    code = main([command, *args, "--out", str(out)])
    captured = capsys.readouterr()
    assert code == 2
    lines = captured.err.strip().splitlines()
    assert len(lines) == 1, captured.err
    assert expected in lines[0]
    assert "Traceback" not in captured.err
    assert not out.exists()
