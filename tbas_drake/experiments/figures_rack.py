"""The objects on the table as the robot saw them when it chose: each
outline (the camera's, in W), its grip and the pull reach it predicted, its
score, and the one it took; the screen, and the bare hand's reach."""

import numpy as np

from tbas_drake.core.arm_model import BARE_REACH_M
from tbas_drake.experiments.figures_common import draw_screen, plt, save
from tbas_drake.experiments.figures_paths import SCENE_X_LIM_M, SCENE_Y_LIM_M

CHOSEN_COLOR = "tab:green"
OTHER_COLOR = "0.45"
VIEW_MARGIN_M = 0.05
# The grip's arrow (G's x axis, into the object), in m.
GRIP_ARROW_M = 0.06


def _draw_object(ax, obj: dict, chosen: bool):
    color = CHOSEN_COLOR if chosen else OTHER_COLOR
    outline = np.asarray(obj["outline_W"], float)
    closed = np.vstack([outline, outline[:1]])
    ax.fill(closed[:, 0], closed[:, 1], color=color,
            alpha=0.35 if chosen else 0.2)
    ax.plot(closed[:, 0], closed[:, 1], color=color,
            linewidth=2.0 if chosen else 1.0)
    x, y, angle = obj["grip_W"]
    ax.annotate("", xy=(x + GRIP_ARROW_M * np.cos(angle),
                        y + GRIP_ARROW_M * np.sin(angle)),
                xytext=(x, y),
                arrowprops={"arrowstyle": "->", "color": "k", "lw": 1.2})
    cx, cy = obj["center_W"]
    ax.text(cx, cy, f"{obj['id']}: p {obj['score']:.2f}\n"
            f"reach {obj['pull_reach_m']:.2f} m", fontsize=7,
            ha="center", va="center",
            fontweight="bold" if chosen else "normal")


def draw_rack(ax, choice: dict, screen_W, *, title: str = ""):
    """Draws `choice` (a record's tools[k]["choice"]: the objects, their
    scores and `chosen`) over the scene on `ax`."""
    draw_screen(ax, screen_W)
    theta = np.linspace(0.0, np.pi, 181)
    ax.plot(BARE_REACH_M * np.cos(theta), BARE_REACH_M * np.sin(theta),
            color="0.7", linewidth=0.8, linestyle=":",
            label="bare hand's reach")
    ax.plot([0.0], [0.0], "ks", markersize=5)
    for k, obj in enumerate(choice.get("objects", [])):
        _draw_object(ax, obj, k == choice.get("chosen"))
    # The scene's view, down to the lowest object (the rack lies beside
    # and behind the base).
    lowest = min([SCENE_Y_LIM_M[0] + VIEW_MARGIN_M] + [
        min(y for _, y in obj["outline_W"])
        for obj in choice.get("objects", [])])
    ax.set_xlim(*SCENE_X_LIM_M)
    ax.set_ylim(lowest - VIEW_MARGIN_M, SCENE_Y_LIM_M[1])
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_title(title or "the objects on the table as the robot saw them: "
                 "predicted pull probability (p) and reach", fontsize=9)
    ax.legend(loc="lower right", fontsize=7)


def rack_figure(choice: dict, screen_W, path, *, title: str = ""):
    """draw_rack in a figure of its own, written to `path`."""
    fig, ax = plt.subplots(figsize=(6.4, 4.8))
    draw_rack(ax, choice, screen_W, title=title)
    return save(fig, path)


__all__ = ["draw_rack", "rack_figure"]
