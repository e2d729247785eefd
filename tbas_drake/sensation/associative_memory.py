"""The visual-haptic associative memory: what a push does to the target.

Learned from the robot's own pokes while the target was in view (`tbas
learn`): for each poke, the contact solver's impulse J = ∫f dt (and torque
impulse T = ∫τ dt) and the camera's view of the target's displacement d.
A body sliding with Coulomb friction after an impulse J travels about
J² / (2 m² μ g); the memory does not assume m or μ, it fits

    s = a·|J|² + b·T²          (s: displacement along the push, a, b ≥ 0)

by non-negative least squares, and a spread that grows with the prediction,
σ(s) = σ0 + σ1·s, plus the spread across the push (lateral σ). The torque
term is off by default: the contact torque about Go is J times a lever arm
that depends on where on the tool the contact was, not on the target, so it
would tie the memory to the tool it was learned with.

The memory also keeps what the robot learned about the object it poked: its
radius and its colour (the camera tracks objects by colour).

Everything here is data and pure functions: `learn_memory`, `predict`,
`save_memory`, `load_memory`. A file that is corrupt or written by an
incompatible version gives a MemoryFileError that names the problem.
"""

from dataclasses import dataclass, field
import datetime
import json
import math
from pathlib import Path
import subprocess

import numpy as np
from scipy.optimize import nnls

FORMAT_NAME = "tbas-associative-memory"
FORMAT_VERSION = 1
# The columns of the learning samples kept in the file.
POKE_COLUMNS = ("Jx_Ns", "Jy_Ns", "T_Nms", "dx_m", "dy_m")
# Pokes a fit needs: the spread's two parameters (σ0, σ1) and one more.
MIN_POKES = 3
# The column scale's floor (an all-zero column stays unscaled).
_MIN_COLUMN_SCALE = 1e-300
# A colour is RGB.
_COLOR_CHANNELS = 3
_REPO_ROOT = Path(__file__).resolve().parents[2]


class MemoryFileError(ValueError):
    """A memory file that cannot be used (missing, corrupt, incompatible)."""


class MemoryFitError(ValueError):
    """Pokes that cannot be fitted (too few of them carry an impulse)."""


@dataclass(frozen=True)
class Poke:
    """One learning sample: the impulse the contact solver measured (only
    its line matters here, not its sign), the torque impulse, and the
    target's displacement seen by the camera, in W."""

    impulse_W: np.ndarray  # (2,) N·s
    torque_impulse_Nms: float
    displacement_W: np.ndarray  # (2,) m


@dataclass(frozen=True)
class DisplacementPrediction:
    """The memory's recall: displacement along the push ~ N(mean, σ²),
    truncated at 0, and across it ~ N(0, lateral σ²)."""

    mean_m: float
    sigma_m: float
    lateral_sigma_m: float


@dataclass
class AssociativeMemory:
    """s = a·J² + b·T², σ(s) = σ0 + σ1·s; see the module docstring."""

    a_m_per_N2s2: float
    b_m_per_N2m2s2: float = 0.0
    sigma0_m: float = 0.005
    sigma_slope: float = 0.2
    lateral_sigma_m: float = 0.005
    use_torque_impulse: bool = False
    target_radius_m: float = 0.03
    target_color: tuple[float, float, float] | None = None
    tool: str = "unknown"
    num_pokes: int = 0
    r_squared: float = float("nan")
    median_abs_error_m: float = float("nan")
    created_utc: str = ""
    code_version: str = ""
    # The learning samples, kept in the file for plots and re-fits:
    # rows of POKE_COLUMNS [Jx, Jy, T, dx, dy].
    pokes: np.ndarray = field(
        default_factory=lambda: np.zeros((0, len(POKE_COLUMNS)))
    )


def poke_features(impulse_W, torque_impulse_Nms, displacement_W=None):
    """(J², T², s): squared impulse, squared torque impulse and, when a
    displacement is given, the displacement along the impulse's line
    (|d·Ĵ|, the push always moves the target away from the tool) and across
    it (signed)."""
    J = np.asarray(impulse_W, dtype=float)
    J2 = float(J @ J)
    T2 = float(torque_impulse_Nms) ** 2
    if displacement_W is None:
        return J2, T2, None, None
    d = np.asarray(displacement_W, dtype=float)
    if J2 <= 0.0:
        return J2, T2, float(np.linalg.norm(d)), 0.0
    u = J / math.sqrt(J2)
    along = abs(float(d @ u))
    across = float(d[1] * u[0] - d[0] * u[1])
    return J2, T2, along, across


def predict(
    memory: AssociativeMemory, impulse_W, torque_impulse_Nms: float = 0.0
) -> DisplacementPrediction:
    """The displacement distribution the memory recalls for an impulse."""
    J2, T2, _, _ = poke_features(impulse_W, torque_impulse_Nms)
    mean = memory.a_m_per_N2s2 * J2
    if memory.use_torque_impulse:
        mean += memory.b_m_per_N2m2s2 * T2
    sigma = memory.sigma0_m + memory.sigma_slope * mean
    return DisplacementPrediction(
        float(mean), float(sigma), float(memory.lateral_sigma_m)
    )


def _code_version() -> str:
    """The package version, plus the git commit when run from a checkout."""
    version = "unknown"
    try:
        import tomllib

        with open(_REPO_ROOT / "pyproject.toml", "rb") as f:
            version = tomllib.load(f)["project"]["version"]
    except (OSError, KeyError, ValueError):
        pass
    try:
        commit = subprocess.run(
            ["git", "rev-parse", "--short", "HEAD"],
            cwd=_REPO_ROOT,
            capture_output=True,
            text=True,
            timeout=5,
            check=True,
        ).stdout.strip()
        if commit:
            version += f"+g{commit}"
    except (OSError, subprocess.SubprocessError):
        pass
    return version


def _as_poke(record) -> Poke:
    if isinstance(record, Poke):
        return record
    impulse, torque, displacement = record
    return Poke(
        np.asarray(impulse, float).reshape(2),
        float(torque),
        np.asarray(displacement, float).reshape(2),
    )


def learn_memory(
    pokes,
    *,
    tool: str = "unknown",
    target_radius_m: float = 0.03,
    target_color=None,
    use_torque_impulse: bool = False,
    min_sigma_m: float = 0.002,
) -> AssociativeMemory:
    """Fits the memory to pokes: a list of Poke or (impulse vector, torque
    impulse, displacement vector) records. Pokes with no impulse are
    ignored. Raises MemoryFitError with fewer than MIN_POKES usable
    pokes."""
    records = [_as_poke(r) for r in pokes]
    rows, features = [], []
    for p in records:
        J2, T2, along, across = poke_features(
            p.impulse_W, p.torque_impulse_Nms, p.displacement_W
        )
        if J2 <= 0.0 or not np.all(np.isfinite([J2, T2, along, across])):
            continue
        rows.append([*p.impulse_W, p.torque_impulse_Nms, *p.displacement_W])
        features.append((J2, T2, along, across))
    if len(features) < MIN_POKES:
        raise MemoryFitError(
            f"need at least {MIN_POKES} pokes with an impulse, "
            f"got {len(features)}"
        )
    F = np.array(features)
    J2, T2, s, lateral = F[:, 0], F[:, 1], F[:, 2], F[:, 3]
    if use_torque_impulse:
        A = np.column_stack([J2, T2])
    else:
        A = J2[:, None]
    # Scale columns so that NNLS is well conditioned.
    scale = np.maximum(np.abs(A).max(axis=0), _MIN_COLUMN_SCALE)
    coefficients, _ = nnls(A / scale, s)
    coefficients = coefficients / scale
    a = float(coefficients[0])
    b = float(coefficients[1]) if use_torque_impulse else 0.0
    prediction = A @ coefficients
    residual = s - prediction
    total = float(np.sum((s - s.mean()) ** 2))
    r_squared = 1.0 - float(residual @ residual) / total if total > 0 else 1.0
    # Spread: E|r| = sqrt(2/π)·σ for Gaussian residuals; σ = σ0 + σ1·ŝ.
    B = np.column_stack([np.ones_like(prediction), prediction])
    spread, _ = nnls(B, np.abs(residual) * math.sqrt(math.pi / 2))
    sigma0 = max(float(spread[0]), min_sigma_m)
    lateral_sigma = max(float(np.sqrt(np.mean(lateral**2))), min_sigma_m)
    color = (
        None if target_color is None else tuple(float(c) for c in target_color)
    )
    return AssociativeMemory(
        a_m_per_N2s2=a,
        b_m_per_N2m2s2=b,
        sigma0_m=sigma0,
        sigma_slope=float(spread[1]),
        lateral_sigma_m=lateral_sigma,
        use_torque_impulse=use_torque_impulse,
        target_radius_m=float(target_radius_m),
        target_color=color,
        tool=str(tool),
        num_pokes=len(features),
        r_squared=float(r_squared),
        median_abs_error_m=float(np.median(np.abs(residual))),
        created_utc=datetime.datetime.now(datetime.timezone.utc).isoformat(
            timespec="seconds"
        ),
        code_version=_code_version(),
        pokes=np.array(rows, dtype=float),
    )


def memory_to_dict(memory: AssociativeMemory) -> dict:
    return {
        "format": FORMAT_NAME,
        "format_version": FORMAT_VERSION,
        "created_utc": memory.created_utc,
        "code_version": memory.code_version,
        "tool": memory.tool,
        "num_pokes": int(memory.num_pokes),
        "target": {
            "radius_m": memory.target_radius_m,
            "color": None
            if memory.target_color is None
            else list(memory.target_color),
        },
        "fit": {
            "model": "s = a*|J|^2 + b*T^2 (b used only if use_torque_impulse)",
            "a_m_per_N2s2": memory.a_m_per_N2s2,
            "b_m_per_N2m2s2": memory.b_m_per_N2m2s2,
            "use_torque_impulse": bool(memory.use_torque_impulse),
            "r_squared": memory.r_squared,
            "median_abs_error_m": memory.median_abs_error_m,
        },
        "spread": {
            "model": "sigma = sigma0 + slope * s",
            "sigma0_m": memory.sigma0_m,
            "slope": memory.sigma_slope,
            "lateral_sigma_m": memory.lateral_sigma_m,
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


def _read_provenance(data: dict, source: str) -> int:
    """Checks the strings saying where the memory came from; returns the
    number of pokes it was fitted to."""
    for key in ("created_utc", "code_version", "tool"):
        if not isinstance(_get(data, key, "", source), str):
            raise MemoryFileError(f"{source}: '{key}' must be a string")
    num_pokes = _get(data, "num_pokes", "", source)
    if (
        isinstance(num_pokes, bool)
        or not isinstance(num_pokes, int)
        or num_pokes < 1
    ):
        raise MemoryFileError(
            f"{source}: 'num_pokes' must be a positive integer"
        )
    return num_pokes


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
    b = _number(fit, "b_m_per_N2m2s2", "fit.", source, minimum=0.0)
    use_torque = _get(fit, "use_torque_impulse", "fit.", source)
    if not isinstance(use_torque, bool):
        raise MemoryFileError(
            f"{source}: 'fit.use_torque_impulse' must be true or false"
        )
    r_squared = _number(fit, "r_squared", "fit.", source, allow_nan=True)
    median_error = _number(
        fit, "median_abs_error_m", "fit.", source, allow_nan=True
    )
    if a == 0.0 and (b == 0.0 or not use_torque):
        raise MemoryFileError(
            f"{source}: the fit predicts no displacement at all (a = 0)"
        )
    return dict(
        a_m_per_N2s2=a,
        b_m_per_N2m2s2=b,
        use_torque_impulse=use_torque,
        r_squared=r_squared,
        median_abs_error_m=median_error,
    )


def _read_spread(data: dict, source: str) -> dict:
    """The spread's AssociativeMemory fields."""
    spread = _get(data, "spread", "", source)
    sigma0 = _number(spread, "sigma0_m", "spread.", source, positive=True)
    slope = _number(spread, "slope", "spread.", source, minimum=0.0)
    lateral = _number(
        spread, "lateral_sigma_m", "spread.", source, positive=True
    )
    return dict(sigma0_m=sigma0, sigma_slope=slope, lateral_sigma_m=lateral)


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
    num_pokes = _read_provenance(data, source)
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
    "Poke",
    "learn_memory",
    "predict",
    "save_memory",
    "load_memory",
    "memory_to_dict",
    "memory_from_dict",
    "poke_features",
    "FORMAT_VERSION",
]
