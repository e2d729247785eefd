"""The visual-haptic associative memory: what a push does to the target.

Learned from the robot's own pokes while the target was in view (`tbas
learn`): for each poke, the contact solver's impulse J = ∫f dt and the
camera's view of the target's displacement d; and, while the robot acts,
from each blow it felt and where it found the target afterwards
(VisualHapticMemory). The model and its recall are in memory_model.py
(s = a·|J|², σ² = (σ0 + slope·s)² + s²·var(ln a)), how it learns in
memory_learning.py; this module is the memory's public face and its file.

The memory also keeps what the robot learned about the object it poked:
its radius and its colour (the camera tracks objects by colour).

Everything here is data and pure functions: `learn_memory`,
`update_memory`, `predict`, `save_memory`, `load_memory`. A file that is
corrupt or written by an incompatible version gives a MemoryFileError that
names the problem.
"""

import json
import math
from pathlib import Path

import numpy as np

from tbas_drake.sensation.memory_learning import (
    MIN_POKES,
    OnlineRule,
    learn_memory,
    update_memory,
)
from tbas_drake.sensation.memory_model import (
    MIN_SPREAD_M,
    POKE_COLUMNS,
    AssociativeMemory,
    DisplacementPrediction,
    MemoryFitError,
    Poke,
    SpreadStatistics,
    poke_features,
    predict,
)

FORMAT_NAME = "tbas-associative-memory"
# 2: the spread learned from the residuals (σ² = (σ0 + slope·s)² +
# s²·var(ln a)), its statistics and the gain's variance; no torque term.
FORMAT_VERSION = 2
# A colour is RGB.
_COLOR_CHANNELS = 3


class MemoryFileError(ValueError):
    """A memory file that cannot be used (missing, corrupt, incompatible)."""


def memory_to_dict(memory: AssociativeMemory) -> dict:
    statistics = memory.statistics
    return {
        "format": FORMAT_NAME,
        "format_version": FORMAT_VERSION,
        "created_utc": memory.created_utc,
        "code_version": memory.code_version,
        "tool": memory.tool,
        "num_pokes": int(memory.num_pokes),
        "online_updates": int(memory.online_updates),
        "target": {
            "radius_m": memory.target_radius_m,
            "color": None
            if memory.target_color is None
            else list(memory.target_color),
        },
        "fit": {
            "model": "s = a*|J|^2",
            "a_m_per_N2s2": memory.a_m_per_N2s2,
            "gain_log_variance": memory.gain_log_variance,
            "r_squared": memory.r_squared,
            "median_abs_error_m": memory.median_abs_error_m,
        },
        "spread": {
            "model": "sigma^2 = (sigma0 + slope*s)^2 + (s^2)*gain_log_variance",
            "sigma0_m": memory.sigma0_m,
            "slope": memory.sigma_slope,
            "lateral_sigma_m": memory.lateral_sigma_m,
            "statistics": {
                "information": np.asarray(statistics.information,
                                          float).tolist(),
                "moments": np.asarray(statistics.moments, float).tolist(),
                "weight": statistics.weight,
                "lateral_sum_m2": statistics.lateral_sum_m2,
            },
        },
        "pokes": {
            "columns": list(POKE_COLUMNS),
            "rows": np.asarray(memory.pokes, float).tolist(),
        },
    }


def save_memory(memory: AssociativeMemory, path) -> Path:
    """Writes the memory as JSON (atomically: a temporary file, renamed)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    text = json.dumps(memory_to_dict(memory), indent=2, allow_nan=True)
    temporary = path.with_name(path.name + ".tmp")
    temporary.write_text(text + "\n")
    temporary.replace(path)
    return path


def _get(data: dict, key: str, where: str, source: str):
    if not isinstance(data, dict) or key not in data:
        raise MemoryFileError(f"{source}: missing key '{where}{key}'")
    return data[key]


def _number(
    data, key, where, source, *, minimum=None, positive=False, allow_nan=False
) -> float:
    value = _get(data, key, where, source)
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise MemoryFileError(
            f"{source}: '{where}{key}' must be a number, got {value!r}"
        )
    value = float(value)
    if math.isnan(value) and allow_nan:
        return value
    if not math.isfinite(value):
        raise MemoryFileError(f"{source}: '{where}{key}' must be finite")
    if positive and value <= 0:
        raise MemoryFileError(f"{source}: '{where}{key}' must be > 0")
    if minimum is not None and value < minimum:
        raise MemoryFileError(
            f"{source}: '{where}{key}' must be >= {minimum}, got {value}"
        )
    return value


def _count(data, key: str, source: str, minimum: int) -> int:
    value = _get(data, key, "", source)
    if isinstance(value, bool) or not isinstance(value, int) or (
            value < minimum):
        raise MemoryFileError(
            f"{source}: '{key}' must be an integer >= {minimum}"
        )
    return value


def _check_format(data, source: str) -> None:
    """The file is an associative memory of the version this code reads."""
    if not isinstance(data, dict):
        raise MemoryFileError(f"{source}: not a JSON object")
    if data.get("format") != FORMAT_NAME:
        raise MemoryFileError(
            f"{source}: not an associative memory file (format is "
            f"{data.get('format')!r}, expected {FORMAT_NAME!r})"
        )
    version = _get(data, "format_version", "", source)
    if version != FORMAT_VERSION:
        raise MemoryFileError(
            f"{source}: incompatible format_version {version!r}; this code "
            f"reads version {FORMAT_VERSION} (regenerate with `tbas learn`)"
        )


def _read_provenance(data: dict, source: str) -> tuple[int, int]:
    """Checks the strings saying where the memory came from; returns the
    number of pokes it was fitted to and of those learned while acting."""
    for key in ("created_utc", "code_version", "tool"):
        if not isinstance(_get(data, key, "", source), str):
            raise MemoryFileError(f"{source}: '{key}' must be a string")
    num_pokes = _count(data, "num_pokes", source, 1)
    online = _count(data, "online_updates", source, 0)
    if online > num_pokes:
        raise MemoryFileError(
            f"{source}: 'online_updates' must be at most 'num_pokes'"
        )
    return num_pokes, online


def _is_unit_color(color) -> bool:
    """_COLOR_CHANNELS numbers (not booleans) in [0, 1]."""
    return (
        isinstance(color, list)
        and len(color) == _COLOR_CHANNELS
        and all(
            isinstance(c, (int, float))
            and not isinstance(c, bool)
            and 0.0 <= c <= 1.0
            for c in color
        )
    )


def _read_target(data: dict, source: str):
    """(radius, colour or None) of the object the memory was learned on."""
    target = _get(data, "target", "", source)
    radius = _number(target, "radius_m", "target.", source, positive=True)
    color = _get(target, "color", "target.", source)
    if color is not None:
        if not _is_unit_color(color):
            raise MemoryFileError(
                f"{source}: 'target.color' must be null or 3 numbers in [0, 1]"
            )
        color = tuple(float(c) for c in color)
    return radius, color


def _read_fit(data: dict, source: str) -> dict:
    """The fit's AssociativeMemory fields; it must predict a displacement."""
    fit = _get(data, "fit", "", source)
    a = _number(fit, "a_m_per_N2s2", "fit.", source, minimum=0.0)
    gain_log_variance = _number(fit, "gain_log_variance", "fit.", source,
                            minimum=0.0)
    r_squared = _number(fit, "r_squared", "fit.", source, allow_nan=True)
    median_error = _number(
        fit, "median_abs_error_m", "fit.", source, allow_nan=True
    )
    if a == 0.0:
        raise MemoryFileError(
            f"{source}: the fit predicts no displacement at all (a = 0)"
        )
    return dict(
        a_m_per_N2s2=a,
        gain_log_variance=gain_log_variance,
        r_squared=r_squared,
        median_abs_error_m=median_error,
    )


def _array(data, key: str, where: str, source: str, shape) -> np.ndarray:
    """A finite array of `shape` (numbers nested as lists)."""
    value = _get(data, key, where, source)
    try:
        array = np.array(value, dtype=float)
    except (TypeError, ValueError):
        array = None
    if array is None or array.shape != shape:
        raise MemoryFileError(
            f"{source}: '{where}{key}' must be {' by '.join(map(str, shape))}"
            " numbers"
        )
    if not np.all(np.isfinite(array)):
        raise MemoryFileError(f"{source}: '{where}{key}' must be finite")
    return array


def _read_statistics(spread: dict, source: str) -> SpreadStatistics:
    where = "spread.statistics."
    statistics = _get(spread, "statistics", "spread.", source)
    return SpreadStatistics(
        information=_array(statistics, "information", where, source, (2, 2)),
        moments=_array(statistics, "moments", where, source, (2,)),
        weight=_number(statistics, "weight", where, source,
                               minimum=0.0),
        lateral_sum_m2=_number(statistics, "lateral_sum_m2", where, source,
                               minimum=0.0),
    )


def _read_spread(data: dict, source: str) -> dict:
    """The spread's AssociativeMemory fields."""
    spread = _get(data, "spread", "", source)
    sigma0 = _number(spread, "sigma0_m", "spread.", source, positive=True)
    slope = _number(spread, "slope", "spread.", source, minimum=0.0)
    lateral = _number(
        spread, "lateral_sigma_m", "spread.", source, positive=True
    )
    return dict(sigma0_m=sigma0, sigma_slope=slope, lateral_sigma_m=lateral,
                statistics=_read_statistics(spread, source))


def _read_pokes(data: dict, source: str) -> np.ndarray:
    """The learning samples, rows of POKE_COLUMNS."""
    pokes = _get(data, "pokes", "", source)
    rows = _get(pokes, "rows", "pokes.", source)
    try:
        rows = np.array(rows, dtype=float).reshape(-1, len(POKE_COLUMNS))
    except (TypeError, ValueError):
        raise MemoryFileError(
            f"{source}: 'pokes.rows' must be rows of {len(POKE_COLUMNS)} "
            "numbers"
        ) from None
    if not np.all(np.isfinite(rows)):
        raise MemoryFileError(f"{source}: 'pokes.rows' must be finite")
    return rows


def memory_from_dict(data, source: str = "memory") -> AssociativeMemory:
    """Strict validation; raises MemoryFileError naming the first problem
    (checked in the file's order: format, provenance, target, fit, spread,
    pokes)."""
    _check_format(data, source)
    num_pokes, online = _read_provenance(data, source)
    radius, color = _read_target(data, source)
    fit = _read_fit(data, source)
    spread = _read_spread(data, source)
    rows = _read_pokes(data, source)
    return AssociativeMemory(
        **fit,
        **spread,
        target_radius_m=radius,
        target_color=color,
        tool=data["tool"],
        num_pokes=num_pokes,
        online_updates=online,
        created_utc=data["created_utc"],
        code_version=data["code_version"],
        pokes=rows,
    )


def load_memory(path) -> AssociativeMemory:
    """Reads and validates a memory file; MemoryFileError if it cannot be
    used (the message names the file and the problem)."""
    path = Path(path)
    if not path.is_file():
        raise MemoryFileError(f"{path}: no such memory file")
    try:
        data = json.loads(path.read_text())
    except UnicodeDecodeError:
        raise MemoryFileError(f"{path}: not a text file") from None
    except json.JSONDecodeError as e:
        raise MemoryFileError(
            f"{path}: corrupt JSON ({e.msg} at line {e.lineno})"
        ) from None
    return memory_from_dict(data, str(path))


__all__ = [
    "AssociativeMemory",
    "DisplacementPrediction",
    "MemoryFileError",
    "MemoryFitError",
    "OnlineRule",
    "Poke",
    "SpreadStatistics",
    "learn_memory",
    "update_memory",
    "predict",
    "save_memory",
    "load_memory",
    "memory_to_dict",
    "memory_from_dict",
    "poke_features",
    "FORMAT_VERSION",
    "MIN_POKES",
    "MIN_SPREAD_M",
]
