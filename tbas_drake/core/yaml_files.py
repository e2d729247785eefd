"""Why a YAML file (a tool, a scenario) could not be read, in one line."""

from pathlib import Path

import yaml

# What reading and parsing a YAML file raises when the file is the problem.
READ_ERRORS = (yaml.YAMLError, OSError, UnicodeDecodeError)


def read_problem(path: Path, error: Exception) -> str:
    """One line naming `path` and what is wrong with it: malformed YAML (at
    its line, when the parser knows it) or unreadable."""
    if isinstance(error, yaml.YAMLError):
        mark = getattr(error, "problem_mark", None)
        where = f" at line {mark.line + 1}" if mark else ""
        return f"{path}: malformed YAML{where}"
    return f"{path}: cannot read ({error})"
