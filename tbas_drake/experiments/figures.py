"""Figures of an episode, drawn headless with matplotlib's Agg backend:
the camera's contact sheet and video here; the paper's Fig. 6, 7 and 8 in
figures_perception, figures_paths and figures_likelihood (tool_paths and
likelihood_snapshots draw one episode's Fig. 7 and 8 for `tbas run`)."""

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

CONTACT_SHEET_DPI = 100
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


def tool_paths(record: dict, log, handles, scenario, path: Path) -> Path:
    """The paper's Fig. 7 of one episode (figures_paths.draw_tool_paths)."""
    from tbas_drake.experiments.figure_data import figure_data
    from tbas_drake.experiments.figures_paths import tool_paths_figure

    return tool_paths_figure(figure_data(record, log, handles, scenario),
                             path)


def likelihood_snapshots(log, scenario, path: Path) -> Path | None:
    """The paper's Fig. 8 of one episode, one row
    (figures_likelihood.draw_likelihood_grid); None when the log holds no
    moment (no contact, no action)."""
    from tbas_drake.experiments.figure_data import (
        EpisodeFigureData,
        learned_polygon,
        screen_of,
    )
    from tbas_drake.experiments.figures_likelihood import (
        likelihood_grid_figure,
    )

    if not log.likelihood_moments:
        return None
    row = EpisodeFigureData(
        tool=scenario.tool, outcome=None, tool_polygon_G=learned_polygon(log),
        times_s=np.array(log.times_s), hand_poses_W=np.zeros((0, 3)),
        target_path_W=None, screen_W=screen_of(scenario),
        likelihood_moments=list(log.likelihood_moments))
    return likelihood_grid_figure([row], path)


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
