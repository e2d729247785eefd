"""The contingency check over time (the paper's Fig. 6) as a PNG."""

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from tbas_drake.core.messages import Contingency  # noqa: E402
from tbas_drake.perception.frame_segmentation import SELF_ID_BASE  # noqa: E402

# The contingency check's default detection threshold, drawn as a line.
DETECTION_THRESHOLD = 0.9


def plot_contingency(
    samples: list[Contingency],
    path,
    *,
    threshold: float | None = DETECTION_THRESHOLD,
    swing_start_s: float | None = None,
    labels: dict[int, str] | None = None,
    title: str = "Contingency check (canonical correlation)",
):
    """Draws the first canonical correlation of every tracked object
    against time, with the detection moment marked, to `path` (PNG).
    `samples` are Contingency values sampled over time (their time_s is
    the abscissa); `labels` names objects by id (default: "object k", and
    "arm link i" for the arm's own links)."""
    labels = dict(labels or {})
    series: dict[int, tuple[list[float], list[float]]] = {}
    for c in samples:
        for obj_id, rho in zip(c.object_ids, c.correlations):
            times, values = series.setdefault(obj_id, ([], []))
            times.append(c.time_s)
            values.append(rho)
    final = samples[-1] if samples else Contingency()
    fig, ax = plt.subplots(figsize=(6.4, 3.6), dpi=120)
    for obj_id in sorted(series):
        times, values = series[obj_id]
        is_self = obj_id >= SELF_ID_BASE
        name = labels.get(obj_id) or (
            f"arm link {obj_id - SELF_ID_BASE + 1}"
            if is_self
            else f"object {obj_id}"
        )
        if obj_id == final.tool_id:
            name += " (tool)"
        ax.plot(
            times,
            values,
            label=name,
            linestyle=":" if is_self else "-",
            linewidth=2.2 if obj_id == final.tool_id else 1.2,
        )
    if threshold is not None:
        ax.axhline(threshold, color="0.5", linestyle="--", linewidth=0.8)
    if swing_start_s is not None:
        ax.axvline(swing_start_s, color="0.7", linewidth=0.8)
    if final.detected_at_s is not None:
        ax.axvline(final.detected_at_s, color="k", linewidth=1.2)
        ax.annotate(
            "tool detected",
            (final.detected_at_s, 1.02),
            xycoords=("data", "axes fraction"),
            ha="center",
            fontsize=8,
        )
    ax.set_xlabel("time [s]")
    ax.set_ylabel("first canonical correlation")
    ax.set_ylim(-0.02, 1.05)
    ax.set_title(title, fontsize=10, pad=14)
    ax.legend(fontsize=7, loc="lower right", ncol=2)
    fig.tight_layout()
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path)
    plt.close(fig)
    return Path(path)
