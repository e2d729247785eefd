"""Figures of an episode, drawn headless with matplotlib's Agg backend."""

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402


def contact_sheet(frames: list[np.ndarray], times_s: list[float],
                  path: Path, *, columns: int = 6, max_frames: int = 24,
                  title: str = "") -> Path:
    """A grid of camera frames with their times: what the robot saw."""
    if not frames:
        raise ValueError("no camera frames to draw")
    step = max(1, int(np.ceil(len(frames) / max_frames)))
    chosen = list(range(0, len(frames), step))
    rows = int(np.ceil(len(chosen) / columns))
    fig, axes = plt.subplots(rows, columns,
                             figsize=(2.0 * columns, 2.1 * rows + 0.4),
                             squeeze=False)
    for ax in axes.flat:
        ax.axis("off")
    for ax, k in zip(axes.flat, chosen):
        ax.imshow(frames[k], interpolation="nearest")
        ax.set_title(f"t = {times_s[k]:.1f} s", fontsize=8)
    if title:
        fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return Path(path)
