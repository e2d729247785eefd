"""Figures of an episode, drawn headless with matplotlib's Agg backend."""

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from tbas_drake.core.arm_model import BARE_REACH_M  # noqa: E402

CONTACT_SHEET_DPI = 100
FIGURE_DPI = 120
# The scene's view (m): the table in front of the base, at the origin.
SCENE_X_LIM_M = (-0.8, 0.8)
SCENE_Y_LIM_M = (-0.1, 1.05)
# The likelihood's view (m): the region under and around the blinder.
LIKELIHOOD_X_LIM_M = (-0.5, 0.5)
LIKELIHOOD_Y_LIM_M = (0.3, 1.05)
# The tool's outline is drawn at every OUTLINE_EVERY-th logged hand pose.
OUTLINE_EVERY = 5
# The actions' colours run along viridis up to here (past it, yellow).
ACTION_COLOR_SPAN = 0.9
# The video's frames are enlarged this many times, pixels kept sharp.
VIDEO_SCALE = 4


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
    fig.savefig(path, dpi=CONTACT_SHEET_DPI)
    plt.close(fig)
    return Path(path)


def _scene(ax, scenario, *, reach_m: float | None = None):
    from matplotlib.patches import Circle, Rectangle
    b = scenario.blinder
    if b.present:
        ax.add_patch(Rectangle((b.x_range[0], b.y_range[0]),
                               b.x_range[1] - b.x_range[0],
                               b.y_range[1] - b.y_range[0],
                               color="0.75", alpha=0.6, zorder=0,
                               label="blinder"))
    ax.add_patch(Circle((0, 0), BARE_REACH_M, fill=False, ls=":", color="0.4",
                        label="bare-hand reach"))
    if reach_m:
        ax.add_patch(Circle((0, 0), reach_m, fill=False, ls="--",
                            color="0.6", label="tool reach"))
    ax.plot([0], [0], "ks", ms=6)
    ax.set_aspect("equal")
    ax.set_xlim(*SCENE_X_LIM_M)
    ax.set_ylim(*SCENE_Y_LIM_M)
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")


def tool_paths(record: dict, log, handles, scenario, path: Path) -> Path:
    """The paper's Fig. 7: the tool's path over the scene for each action
    (the tool polygon drawn along it), the target's true path, the blinder."""
    from shapely import affinity
    from shapely.geometry import Polygon

    status = log.planner_status
    tool = handles.world.tool
    fig, ax = plt.subplots(figsize=(6.4, 5.0))
    polygon = None
    schema = record.get("body_schema", {}).get("polygon_G")
    if schema:
        polygon = Polygon(schema)
    elif tool is not None:
        polygon = tool.shape_G
    reach = None
    if polygon is not None:
        reach = BARE_REACH_M + max(
            np.hypot(*p) for p in polygon.exterior.coords)
    _scene(ax, scenario, reach_m=reach)
    times = np.array(log.times_s)
    hands = np.array(log.hand_states)[:, :3] if log.hand_states else None
    actions = [] if status is None else list(status.action_log)
    ends = [times[-1] if a.t_end_s is None else a.t_end_s
            for a in actions] if len(times) else [0] * len(actions)
    colors = plt.cm.viridis(np.linspace(0, ACTION_COLOR_SPAN,
                                         max(1, len(actions))))
    for k, (action, t1) in enumerate(zip(actions, ends)):
        t0, kind = action.t_start_s, action.kind.value
        if hands is None:
            break
        sel = (times >= t0) & (times <= t1)
        if not np.any(sel):
            continue
        ax.plot(hands[sel, 0], hands[sel, 1], "-", color=colors[k], lw=1,
                label=f"{k + 1}: {kind}")
        if polygon is not None:
            for x, y, phi in hands[sel][::OUTLINE_EVERY]:
                shape = affinity.translate(affinity.rotate(
                    polygon, phi, origin=(0, 0), use_radians=True), x, y)
                xs, ys = shape.exterior.xy
                ax.plot(xs, ys, "-", color=colors[k], lw=0.5, alpha=0.5)
    slice_ = handles.monitor._target_slice
    if slice_ is not None and log.plant_positions:
        target = np.array([p[slice_] for p in log.plant_positions])
        ax.plot(target[:, 0], target[:, 1], "r-", lw=2, label="target")
        ax.plot(*target[0], "ro", ms=6, mfc="none")
        ax.plot(*target[-1], "ro", ms=6)
    ax.set_title(f"Tool paths per action: tool {record['tool']}, "
                 f"outcome {record['outcome']}", fontsize=9)
    ax.legend(fontsize=6, loc="upper left", ncol=2)
    fig.tight_layout()
    fig.savefig(path, dpi=FIGURE_DPI)
    plt.close(fig)
    return Path(path)


def likelihood_snapshots(log, scenario, path: Path, *,
                         max_snapshots: int = 8) -> Path | None:
    """The paper's Fig. 8: the likelihood of the target's position over
    time, with the true target marked."""
    snapshots = log.likelihood_snapshots
    if not snapshots:
        return None
    step = max(1, int(np.ceil(len(snapshots) / max_snapshots)))
    chosen = snapshots[::step][:max_snapshots]
    fig, axes = plt.subplots(1, len(chosen),
                             figsize=(2.2 * len(chosen), 2.4), squeeze=False)
    for ax, (t, likelihood, truth) in zip(axes[0], chosen):
        P = likelihood.probability
        ny, nx = P.shape
        x0, y0 = likelihood.origin_W
        c = likelihood.cell_m
        ax.imshow(P, origin="lower", cmap="inferno",
                  extent=(x0, x0 + nx * c, y0, y0 + ny * c),
                  interpolation="nearest")
        if truth is not None:
            ax.plot(*truth, "c+", ms=8, mew=1.5)
        ax.set_xlim(*LIKELIHOOD_X_LIM_M)
        ax.set_ylim(*LIKELIHOOD_Y_LIM_M)
        ax.set_title(f"t = {t:.0f} s, H = {likelihood.entropy_bits:.1f} b",
                     fontsize=7)
        ax.set_xticks([])
        ax.set_yticks([])
    fig.suptitle("Likelihood of the target's position (+: truth)",
                 fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=FIGURE_DPI)
    plt.close(fig)
    return Path(path)


def camera_video(frames, times_s, path: Path, *, fps: float) -> Path | None:
    """The camera's view as a video (MP4, 4× enlarged), with OpenCV."""
    import cv2

    if not frames:
        return None
    height, width = frames[0].shape[:2]
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"mp4v"),
                             fps, (VIDEO_SCALE * width, VIDEO_SCALE * height))
    if not writer.isOpened():
        return None
    for frame in frames:
        big = cv2.resize(frame, (VIDEO_SCALE * width, VIDEO_SCALE * height),
                         interpolation=cv2.INTER_NEAREST)
        writer.write(cv2.cvtColor(big, cv2.COLOR_RGB2BGR))
    writer.release()
    return Path(path)
