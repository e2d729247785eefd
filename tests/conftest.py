"""Shared fixtures: tool files written by the tests, never seen by the code."""

from pathlib import Path
import textwrap

import pytest

HOOK_YAML = textwrap.dedent("""\
    name: hook
    color: [0.85, 0.55, 0.10]
    thickness: 0.02
    mass: 0.25
    parts:
      - [[0.00, -0.01], [0.36, -0.01], [0.36, 0.01], [0.00, 0.01]]
      - [[0.34, 0.01], [0.36, 0.01], [0.36, 0.12], [0.34, 0.12]]
    """)


@pytest.fixture
def hook_file(tmp_path: Path) -> Path:
    path = tmp_path / "hook.yaml"
    path.write_text(HOOK_YAML)
    return path
