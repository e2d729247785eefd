"""The contingency check over time (the paper's Fig. 6) as a PNG: the
canonical correlation of every tracked object with the hand's motion, each
object named, the threshold, the detection."""

import numpy as np

from tbas_drake.core.messages import Contingency
from tbas_drake.experiments.figure_data import (
    DISTRACTOR,
    SCREEN,
    TARGET,
    TOOL,
    EpisodeFigureData,
    link_name,
)
from tbas_drake.experiments.figures_common import TARGET_COLOR, plt, save
from tbas_drake.perception.cca_contingency import CcaContingencyConfig
from tbas_drake.perception.frame_segmentation import SELF_ID_BASE, SELF_TOOL_ID

# The contingency check's default detection threshold, drawn as a line.
DETECTION_THRESHOLD = CcaContingencyConfig().threshold
# The figure shows the swing and this much after it.
AFTER_SWING_S = 0.5
# Colours by what an object is (its name's first word); arm links grey.
IDENTITY_COLORS = {TOOL: "tab:red", DISTRACTOR: "tab:blue",
                   TARGET: TARGET_COLOR, SCREEN: "0.55"}
LINK_COLORS = ("0.15", "0.4", "0.65")
DETECTED_WIDTH = 2.4
# The caption is wrapped at this many characters per inch of width.
CAPTION_CHARS_PER_IN = 16
CAPTION = ("Correlations over the check's sliding window; the arm's own "
           "links (dotted) are known from the encoders and never candidates. "
           "Objects named by the experimenter from ground truth (the body of "
           "the object's colour nearest its image centre), not by the robot.")


def _series(samples: list[Contingency]) -> dict:
    """{object id: (times, correlations)} over the samples."""
    series: dict[int, tuple[list[float], list[float]]] = {}
    for c in samples:
        for obj_id, rho in zip(c.object_ids, c.correlations):
            times, values = series.setdefault(obj_id, ([], []))
            times.append(c.time_s)
            values.append(rho)
    return series


def _style(obj_id: int, name: str) -> dict:
    if obj_id == SELF_TOOL_ID:
        return {"color": IDENTITY_COLORS[TOOL], "linestyle": ":",
                "linewidth": 1.2}
    if obj_id >= SELF_ID_BASE:
        shade = LINK_COLORS[(obj_id - SELF_ID_BASE) % len(LINK_COLORS)]
        return {"color": shade, "linestyle": ":", "linewidth": 1.2}
    color = IDENTITY_COLORS.get(name.split()[0])
    return {"linestyle": "-", "linewidth": 1.2,
            **({} if color is None else {"color": color})}


def draw_contingency(ax, samples: list[Contingency], *,
                     names: dict | None = None,
                     threshold: float | None = DETECTION_THRESHOLD,
                     swing_start_s: float | None = None,
                     in_step_until_s: float = 0.0, title: str = ""):
    """Draws on `ax` the first canonical correlation of every tracked
    object against time (the samples' time_s), each labelled by `names`
    (object id -> what it is; the arm's links by id, others "object k"
    where unnamed); the threshold; the object detected as the tool (the
    last sample's tool_id) drawn thick, with a star where it was detected;
    the swing's start, and the end of a distractor's in-step phase."""
    names = dict(names or {})
    final = samples[-1] if samples else Contingency()
    series = _series(samples)
    for obj_id in sorted(series):
        times, values = series[obj_id]
        name = names.get(obj_id) or link_name(obj_id) or f"object {obj_id}"
        style = _style(obj_id, name)
        if obj_id == final.tool_id:
            name += " = detected as the tool"
            style["linewidth"] = DETECTED_WIDTH
        (line,) = ax.plot(times, values, label=name, **style)
        if obj_id == final.tool_id and final.detected_at_s is not None:
            k = int(np.argmin(np.abs(np.asarray(times) - final.detected_at_s)))
            ax.plot(times[k], values[k], "*", ms=12, color=line.get_color(),
                    mec="k", zorder=5)
    if threshold is not None:
        ax.axhline(threshold, color="0.3", linestyle="--", linewidth=0.9,
                   label=f"threshold {threshold:g}")
    if swing_start_s is not None:
        ax.axvline(swing_start_s, color="0.7", linewidth=0.8)
        ax.annotate("swing starts", (swing_start_s, 0.02), fontsize=6,
                    color="0.4", xytext=(2, 0), textcoords="offset points")
    if final.detected_at_s is not None:
        ax.axvline(final.detected_at_s, color="k", linewidth=1.0)
        ax.annotate(f"detected, t = {final.detected_at_s:.2f} s",
                    (final.detected_at_s, 1.01),
                    xycoords=("data", "axes fraction"), ha="center",
                    fontsize=7)
    if in_step_until_s > 0:
        ax.axvspan(0.0, in_step_until_s, color="tab:blue", alpha=0.08,
                   label="distractor in step with the hand")
    ax.set_xlabel("time (s)")
    ax.set_ylabel("first canonical correlation")
    ax.set_ylim(-0.02, 1.05)
    ax.set_title(title, fontsize=9, pad=14)
    ax.legend(fontsize=6, loc="upper left", bbox_to_anchor=(1.01, 1.0),
              borderaxespad=0.0)


def _caption(fig, text: str):
    """The caption under the panels, wrapped to the figure's width."""
    import textwrap

    width_in = fig.get_size_inches()[0]
    lines = textwrap.wrap(text, int(CAPTION_CHARS_PER_IN * width_in))
    if lines:
        fig.text(0.01, 0.01, "\n".join(lines), fontsize=7, color="0.3")
    fig.tight_layout(rect=(0, 0.035 * len(lines), 1, 1))


def swing_samples(data: EpisodeFigureData) -> list[Contingency]:
    """The episode's contingency samples up to AFTER_SWING_S past the
    swing's end."""
    return [c for c in data.contingency
            if c.time_s <= data.swing_end_s + AFTER_SWING_S]


def draw_contingency_cases(cases: list[tuple[str, EpisodeFigureData]]):
    """The figure (matplotlib Figure): one panel per (title, episode),
    side by side, with the caption saying where the names come from."""
    fig, axes = plt.subplots(1, max(1, len(cases)), squeeze=False,
                             figsize=(7.6 * max(1, len(cases)), 4.0))
    for ax, (title, data) in zip(axes[0], cases):
        draw_contingency(ax, swing_samples(data), names=data.object_names,
                         threshold=data.threshold,
                         swing_start_s=data.swing_start_s,
                         in_step_until_s=data.in_step_until_s, title=title)
    _caption(fig, CAPTION)
    return fig


def contingency_cases_figure(cases, path):
    """draw_contingency_cases, saved to `path` (PNG)."""
    return save(draw_contingency_cases(cases), path)


def plot_contingency(
    samples: list[Contingency],
    path,
    *,
    threshold: float | None = DETECTION_THRESHOLD,
    swing_start_s: float | None = None,
    labels: dict[int, str] | None = None,
    in_step_until_s: float = 0.0,
    title: str = "Fig. 6: the contingency check (canonical correlation)",
):
    """One panel of draw_contingency, saved to `path` (PNG). `labels`
    names objects by id (default: "object k", and "arm link i" for the
    arm's own links)."""
    fig, ax = plt.subplots(figsize=(7.6, 3.8))
    draw_contingency(ax, samples, names=labels, threshold=threshold,
                     swing_start_s=swing_start_s,
                     in_step_until_s=in_step_until_s, title=title)
    _caption(fig, CAPTION if labels else "")
    return save(fig, path)
