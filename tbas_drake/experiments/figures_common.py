"""What the paper's figures share: the headless backend, the colour of
each kind of action, the screen's outline, the tool's outline at a pose,
saving."""

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from tbas_drake.action.planner.status import ActionKind  # noqa: E402
from tbas_drake.sensation.likelihood.sweep import transform_polygon  # noqa: E402,E501

FIGURE_DPI = 120
# One fixed colour per kind of action, the same in every figure.
KIND_COLORS = {
    ActionKind.SWEEP: "tab:blue",
    ActionKind.STRIKE: "tab:red",
    ActionKind.RETRIEVE: "tab:green",
    ActionKind.DRAG: "tab:orange",
    ActionKind.LOOK: "tab:purple",
}
SCREEN_COLOR = "0.35"
TARGET_COLOR = "crimson"


def polygon_at(polygon_G, pose_W) -> np.ndarray:
    """The (n, 2) polygon in G placed at the hand pose X_WG = (x, y, φ),
    closed (its first vertex repeated)."""
    points = transform_polygon(polygon_G, pose_W)
    return np.vstack([points, points[:1]])


def draw_screen(ax, screen_W, **style):
    """The screen's outline ((x0, x1), (y0, y1)); nothing without one."""
    if screen_W is None:
        return
    from matplotlib.patches import Rectangle

    (x0, x1), (y0, y1) = screen_W
    ax.add_patch(Rectangle((x0, y0), x1 - x0, y1 - y0, fill=False,
                           **{"edgecolor": SCREEN_COLOR, "linestyle": "--",
                              "linewidth": 1.0, "label": "screen", **style}))


def pose_at(times_s: np.ndarray, poses_W: np.ndarray, t: float):
    """The logged pose nearest in time to t (ties: the earlier sample)."""
    if not len(times_s):
        return None
    return poses_W[int(np.argmin(np.abs(np.asarray(times_s) - t)))]


def save(fig, path) -> Path:
    """Writes the figure (PNG, whole or not at all) and closes it."""
    from tbas_drake.experiments.files import save_figure_atomic

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    try:
        save_figure_atomic(fig, path, dpi=FIGURE_DPI, format="png")
    finally:
        plt.close(fig)
    return path
