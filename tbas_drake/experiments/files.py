"""Files written whole or not at all: a temporary file beside the target,
then a rename, so a reader (or a resumed evaluation) never sees half a
record."""

from contextlib import contextmanager
import json
import os
from pathlib import Path
import tempfile

import numpy as np

# What open() gives a new file before the umask (mkstemp's files are 0600).
NEW_FILE_MODE = 0o666
# The JSON files' indentation.
JSON_INDENT = 2


def file_mode() -> int:
    """What open() would give a new file (mkstemp's files are 0600)."""
    umask = os.umask(0)
    os.umask(umask)
    return NEW_FILE_MODE & ~umask


@contextmanager
def _replaced_atomically(path: Path):
    """Yields (fd, name) of a temporary file beside `path` to be written;
    it then replaces `path`, or is removed if the writing fails."""
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.")
    try:
        yield fd, tmp
        os.chmod(tmp, file_mode())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def write_text_atomic(path: Path, text: str):
    with _replaced_atomically(Path(path)) as (fd, tmp):
        with os.fdopen(fd, "w", newline="") as f:
            f.write(text)


def save_figure_atomic(fig, path: Path, **savefig_kwargs):
    """fig.savefig(path, **savefig_kwargs), whole or not at all."""
    with _replaced_atomically(Path(path)) as (fd, tmp):
        os.close(fd)
        fig.savefig(tmp, **savefig_kwargs)


def _json_default(value):
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    raise TypeError(f"cannot write {type(value).__name__} to JSON")


def write_json_atomic(path: Path, data):
    write_text_atomic(
        path,
        json.dumps(data, indent=JSON_INDENT, default=_json_default) + "\n")
