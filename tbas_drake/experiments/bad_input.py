"""Input a command cannot run with: one line on stderr, exit code 2, and
nothing written. The checks of an output path that every command shares."""

import os
from pathlib import Path

EXIT_BAD_INPUT = 2


class BadInput(Exception):
    """Input the command cannot run with; its message is one line."""


def _existing_parent(out: Path) -> Path:
    """The nearest directory above `out` that exists, which must be one;
    missing parents are made when the results are written (out/demo on a
    fresh clone)."""
    parent = out.resolve().parent
    while not parent.exists():
        parent = parent.parent
    if not parent.is_dir():
        raise BadInput(f"--out {out}: {parent} is not a directory")
    return parent


def check_output_dir(out: Path):
    if out.exists() and not out.is_dir():
        raise BadInput(f"--out {out}: exists and is not a directory")
    # The nearest directory that exists must be writable.
    parent = _existing_parent(out)
    for where in (parent, out) if out.exists() else (parent,):
        if not os.access(where, os.W_OK | os.X_OK):
            raise BadInput(f"--out {out}: {where} is not writable")


def check_output_file(out: Path):
    if out.is_dir():
        raise BadInput(f"--out {out}: is a directory; give a file name")
    parent = _existing_parent(out)
    if not os.access(parent, os.W_OK | os.X_OK) or (
            out.exists() and not os.access(out, os.W_OK)):
        raise BadInput(f"--out {out}: not writable")
