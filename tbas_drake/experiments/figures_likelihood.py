"""The paper's Fig. 8: the likelihood of the target's position, one row
per tool: before any contact, at the first felt contact, during each pull
and after each action."""

from matplotlib.colors import LogNorm
import numpy as np

from tbas_drake.experiments.episode_monitor import (
    BEFORE_CONTACT,
    DURING,
    FIRST_CONTACT,
)
from tbas_drake.experiments.figure_data import EpisodeFigureData
from tbas_drake.experiments.figures_common import (  # plt: pyplot on Agg
    TARGET_COLOR,
    draw_screen,
    plt,
    polygon_at,
    save,
)

# The colour scale's floor: a cell's probability below it is drawn at it.
# The map's own floor (evidence.floor, 1e-12) is where the cells a sweep or
# a look ruled out sit; the uniform map is about 5e-5 a cell of 1 cm, and
# cells not yet ruled out after a sweep about 1e-7: a floor of 1e-9 keeps
# the scale for the decades that tell places apart.
PROBABILITY_FLOOR = 1e-9
# The scale spans at least this many decades (a map all at the floor).
MIN_DECADES = 1
# The view (m): the region under and around the screen, and the path in.
VIEW_X_LIM_M = (-0.5, 0.5)
VIEW_Y_LIM_M = (0.25, 1.05)
COLOR_MAP = "viridis"
TOOL_POSE_COLOR = "white"
CELL_SIZE_IN = (2.3, 2.0)


def moment_title(moment) -> str:
    """The column's title: which moment, and when."""
    if moment.label in (FIRST_CONTACT, BEFORE_CONTACT):
        what = moment.label
    elif moment.label.startswith(DURING):
        what = (f"during {moment.action_index + 1}: "
                f"{moment.label[len(DURING):]}")
    else:
        what = f"after {moment.action_index + 1}: {moment.label}"
    return f"{what}, t = {moment.t_s:.1f} s"


def _draw_cell(ax, data: EpisodeFigureData, moment, norm):
    likelihood = moment.likelihood
    P = np.maximum(np.asarray(likelihood.probability), norm.vmin)
    ny, nx = P.shape
    x0, y0 = likelihood.origin_W
    c = likelihood.cell_m
    image = ax.imshow(P, origin="lower", cmap=COLOR_MAP, norm=norm,
                      extent=(x0, x0 + nx * c, y0, y0 + ny * c),
                      interpolation="nearest")
    draw_screen(ax, data.screen_W, edgecolor="w")
    if data.tool_polygon_G is not None:
        outline = polygon_at(data.tool_polygon_G, moment.hand_pose_W)
        ax.plot(outline[:, 0], outline[:, 1], "-", color=TOOL_POSE_COLOR,
                lw=1.0)
    if moment.truth_W is not None:
        ax.plot(*moment.truth_W, "+", color=TARGET_COLOR, ms=7, mew=1.2)
    ax.set_xlim(*VIEW_X_LIM_M)
    ax.set_ylim(*VIEW_Y_LIM_M)
    ax.set_aspect("equal")
    ax.set_title(moment_title(moment), fontsize=7)
    ax.tick_params(labelsize=6)
    return image


def draw_likelihood_grid(rows: list[EpisodeFigureData], *,
                         floor: float = PROBABILITY_FLOOR):
    """The figure (matplotlib Figure): one row per episode (its tool), one
    column per moment of its likelihood_moments, as many columns as the
    longest row (the rest of a shorter row blank), on one logarithmic
    colour scale from `floor` to the largest probability shown, with one
    colour bar; the screen's outline, the tool (its learned polygon) at
    the hand's pose then, the true target (+). Axes in metres."""
    columns = max([1] + [len(r.likelihood_moments) for r in rows])
    peak = max([floor * 10**MIN_DECADES]
               + [float(np.max(m.likelihood.probability))
                  for r in rows for m in r.likelihood_moments])
    norm = LogNorm(vmin=floor, vmax=peak)
    fig, axes = plt.subplots(
        max(1, len(rows)), columns, squeeze=False, layout="constrained",
        figsize=(CELL_SIZE_IN[0] * columns + 1.0,
                 CELL_SIZE_IN[1] * max(1, len(rows)) + 0.8))
    image = None
    for r, data in enumerate(rows):
        for k in range(columns):
            ax = axes[r, k]
            if k >= len(data.likelihood_moments):
                ax.axis("off")
                continue
            image = _draw_cell(ax, data, data.likelihood_moments[k], norm)
            if k == 0:
                ax.set_ylabel(f"{data.tool}\ny (m)", fontsize=8)
            if r == len(rows) - 1 or k >= len(rows[r + 1].likelihood_moments):
                ax.set_xlabel("x (m)", fontsize=7)
        if not data.likelihood_moments:
            axes[r, 0].text(0.5, 0.5, f"{data.tool}: no contact, no action",
                            ha="center", fontsize=7,
                            transform=axes[r, 0].transAxes)
    if image is not None:
        bar = fig.colorbar(image, ax=axes, extend="min", shrink=0.8)
        c = next(r.likelihood_moments[0].likelihood.cell_m for r in rows
                 if r.likelihood_moments)
        bar.set_label(f"probability per {c * 100:.0f} cm cell "
                      f"(log; floor {floor:.0e})", fontsize=8)
    fig.suptitle("Fig. 8: the likelihood of the target's position "
                 "(+: the true target; white: the tool; dashed: the screen)",
                 fontsize=9)
    return fig


def likelihood_grid_figure(rows: list[EpisodeFigureData], path, *,
                           floor: float = PROBABILITY_FLOOR):
    """draw_likelihood_grid, saved to `path` (PNG)."""
    return save(draw_likelihood_grid(rows, floor=floor), path)
