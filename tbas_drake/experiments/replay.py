"""The 3-D replay of an episode (`tbas run --replay`): replay.html, a
self-contained Meshcat recording that any browser plays offline.

Drake's MeshcatVisualizer (illustration role) records the bodies' poses at
REPLAY_FPS while the episode runs; a LikelihoodRecorder logs the memory's
likelihood map. After the run, the map and the contacts are added to the
same recording, and Meshcat's StaticHtml() writes the page (Meshcat's code
inlined, every message a data: URL).

Meshcat's animations hold only transforms and properties (SetObject is not
recorded: an object exists for the whole replay), so what changes is drawn
as a fixed set of objects whose properties are keyed: the likelihood as a
column over each LIKELIHOOD_COLUMN_M square, its height (the `scale`
property of its path) the probability in it on a log scale, the columns
that rise and fall together merged into one box; each contact as two
markers, the robot's estimate and Drake's true contact point (the
record's `contacts`), whose `visible` property turns true at the
contact's time.
"""

from dataclasses import dataclass, field

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.geometry import (
    Box,
    Cylinder,
    Meshcat,
    MeshcatVisualizer,
    MeshcatVisualizerParams,
    Rgba,
    Role,
    Sphere,
)
from pydrake.math import RigidTransform
from pydrake.systems.framework import LeafSystem

from tbas_drake.core.arm_model import WORKING_PLANE_Z
from tbas_drake.core.messages import Likelihood
from tbas_drake.experiments.files import write_text_atomic

# 1/32 s is exact in binary: every publish time falls on a frame.
REPLAY_FPS = 32.0
# The visualizer's paths: /drake/<prefix>/<frame>/<geometry>; the screen is
# geometry "blinder" on the world body (world/scene.py).
VISUALIZER_PREFIX = "visualizer"
SCREEN_PATH = f"/drake/{VISUALIZER_PREFIX}/blinder"
# The screen drawn see-through, so the target and the map show beneath it.
SCREEN_OPACITY = 0.3
# What the replay adds, under one path of its own.
REPLAY_PATH = "/replay"
LIKELIHOOD_PATH = f"{REPLAY_PATH}/likelihood"
CONTACTS_PATH = f"{REPLAY_PATH}/contacts"
# The map is logged this often (it updates at 20 Hz; a blow's effect shows
# within 1/8 s) and drawn in squares of this side, a whole number of the
# map's cells.
LIKELIHOOD_RATE_HZ = 8.0
LIKELIHOOD_COLUMN_M = 0.02
# A column's height: 0 at LIKELIHOOD_FLOOR of the probability in it (less
# is not drawn), LIKELIHOOD_HEIGHT_M at all of it, log scale (as Fig. 8),
# in LIKELIHOOD_LEVELS steps so that small changes add no key frames. The
# tallest stays under the screen (0.25 m high).
LIKELIHOOD_FLOOR = 3e-4
LIKELIHOOD_HEIGHT_M = 0.15
LIKELIHOOD_LEVELS = 40
# An undrawn column is scaled to nothing (three.js needs a non-zero scale).
HIDDEN_SCALE = 1e-6
# Violet: none of the bodies' colours (tool, red target, grey arm, blue
# distractor); a little transparent so the target shows through.
LIKELIHOOD_RGBA = Rgba(0.55, 0.25, 0.85, 0.6)
# The contacts: small spheres in the working plane, where tool meets
# target, each with a pin that stands above the screen.
CONTACT_RADIUS_M = 0.01
PIN_RADIUS_M = 0.002
PIN_HEIGHT_M = 0.3
ESTIMATE_RGBA = Rgba(0.0, 0.85, 0.9, 1.0)
TRUTH_RGBA = Rgba(0.1, 0.8, 0.2, 1.0)
# The view: from behind the arm's base, above, onto the screen's region.
CAMERA_W = np.array([0.0, 0.0, 0.85])
CAMERA_TARGET_W = np.array([0.0, 0.5, 0.0])
# Meshcat's own helpers that would clutter the view; without its grey
# gradient the page is white, a colour no body has.
HIDDEN_HELPERS = ("/Grid", "/Axes", "/Background")


@dataclass
class LikelihoodTrack:
    """The map as the replay draws it: at each logged time, the
    probability summed over each column's square. `origin_W` is the
    columns' corner, `column_m` their side; masses[k] is (rows, cols)."""

    column_m: float = LIKELIHOOD_COLUMN_M
    origin_W: np.ndarray | None = None
    times_s: list[float] = field(default_factory=list)
    masses: list[np.ndarray] = field(default_factory=list)
    map_times_s: list[float] = field(default_factory=list)

    def __deepcopy__(self, memo):
        # Per-simulation storage: a cloned context starts an empty track.
        return LikelihoodTrack(column_m=self.column_m)


def column_masses(probability: np.ndarray, block: int) -> np.ndarray:
    """The probability summed over block × block squares of cells, the
    grid padded with zeros to whole squares."""
    ny, nx = probability.shape
    rows, cols = -(-ny // block), -(-nx // block)
    padded = np.zeros((rows * block, cols * block))
    padded[:ny, :nx] = probability
    return padded.reshape(rows, block, cols, block).sum(axis=(1, 3))


class LikelihoodRecorder(LeafSystem):
    """Logs the `likelihood` input's map, summed into columns
    (column_masses), every 1/rate_hz when the map has changed since the
    last entry. Like the EpisodeMonitor's log, the track is per-context
    storage that a publish event appends to in place."""

    def __init__(self, *, rate_hz: float = LIKELIHOOD_RATE_HZ,
                 column_m: float = LIKELIHOOD_COLUMN_M):
        super().__init__()
        self._column_m = column_m
        self._likelihood = self.DeclareAbstractInputPort(
            "likelihood", AbstractValue.Make(Likelihood()))
        self._track_index = self.DeclareAbstractState(
            AbstractValue.Make(LikelihoodTrack(column_m=column_m)))
        self.DeclarePeriodicPublishEvent(
            period_sec=1.0 / rate_hz, offset_sec=0.0, publish=self._sample)

    def track(self, context) -> LikelihoodTrack:
        return context.get_abstract_state(self._track_index).get_value()

    def _sample(self, context):
        likelihood = self._likelihood.Eval(context)
        track = self.track(context)
        if not likelihood.probability.size or (
                track.map_times_s and track.map_times_s[-1]
                == likelihood.time_s):
            return
        block = int(round(self._column_m / likelihood.cell_m))
        track.column_m = block * likelihood.cell_m
        track.origin_W = np.array(likelihood.origin_W, float)
        track.times_s.append(context.get_time())
        track.map_times_s.append(likelihood.time_s)
        track.masses.append(column_masses(
            np.asarray(likelihood.probability), block).astype(np.float32))


def height_levels(masses: np.ndarray, *, floor: float = LIKELIHOOD_FLOOR,
                  levels: int = LIKELIHOOD_LEVELS) -> np.ndarray:
    """Each column's drawn height in steps of 1/levels of the tallest: 0
    below `floor` (not drawn), else round(levels · log(m/floor) /
    log(1/floor)), at least 1."""
    m = np.asarray(masses, float)
    level = np.zeros(m.shape, int)
    drawn = m >= floor
    fraction = np.log(m[drawn] / floor) / np.log(1.0 / floor)
    level[drawn] = np.maximum(1, np.rint(levels * fraction).astype(int))
    return level


def level_keys(frames: list[int], levels: np.ndarray) -> list[tuple]:
    """The key frames of one column whose level is levels[k] from
    frames[k] on: (frame, level) at the start and at each change, with
    the old level held at the frame before a change (Meshcat interpolates
    between keys)."""
    keys = [(frames[0], int(levels[0]))]
    for frame, level in zip(frames[1:], levels[1:]):
        held = keys[-1][1]
        if level == held:
            continue
        if frame - 1 > keys[-1][0]:
            keys.append((frame - 1, held))
        keys.append((frame, int(level)))
    return keys


def frame_of(t_s: float, fps: float = REPLAY_FPS) -> int:
    return int(round(t_s * fps))


def _column_scale(level: int) -> list[float]:
    if level == 0:
        return [HIDDEN_SCALE] * 3
    # The unit box is centred on the table top, which hides its lower half.
    return [1.0, 1.0, 2.0 * LIKELIHOOD_HEIGHT_M * level / LIKELIHOOD_LEVELS]


@dataclass(frozen=True)
class ColumnBlock:
    """Adjacent columns with the same key frames, drawn as one box: rows
    [row0, row1) and columns [col0, col1) of the track's squares."""

    row0: int
    row1: int
    col0: int
    col1: int
    keys: tuple


def merge_columns(keys_at: dict) -> list[ColumnBlock]:
    """The columns (`keys_at`: (row, col) -> their key frames) as
    rectangles of columns with the same keys: the runs of a row first,
    then a run with the same columns and keys as one in the row below
    joins it. In order of (row0, col0)."""
    cells = sorted(keys_at)
    runs = []  # (row, col0, col1, keys)
    for row, col in cells:
        keys = keys_at[(row, col)]
        last = runs[-1] if runs else None
        if last and last[0] == row and last[2] == col and last[3] == keys:
            runs[-1] = (row, last[1], col + 1, keys)
        else:
            runs.append((row, col, col + 1, keys))
    blocks = []
    reaching = {}  # (col0, col1, keys) -> index of the block up to a row
    for row, col0, col1, keys in runs:
        k = reaching.get((col0, col1, keys))
        if k is not None and blocks[k].row1 == row:
            blocks[k] = ColumnBlock(blocks[k].row0, row + 1, col0, col1, keys)
        else:
            reaching[(col0, col1, keys)] = len(blocks)
            blocks.append(ColumnBlock(row, row + 1, col0, col1, keys))
    return sorted(blocks, key=lambda b: (b.row0, b.col0))


def draw_likelihood(meshcat: Meshcat, animation, track: LikelihoodTrack,
                    fps: float = REPLAY_FPS) -> list[ColumnBlock]:
    """The columns ever drawn, as boxes of columns that rise and fall
    together (merge_columns), their heights keyed in `animation`."""
    if not track.masses:
        return []
    frames = [frame_of(t, fps) for t in track.times_s]
    levels = np.stack([height_levels(m) for m in track.masses])
    keys_at = {(int(r), int(c)): tuple(level_keys(frames, levels[:, r, c]))
               for r, c in np.argwhere(levels.max(axis=0) > 0)}
    blocks = merge_columns(keys_at)
    side = track.column_m
    for k, block in enumerate(blocks):
        path = f"{LIKELIHOOD_PATH}/{k}"
        x0, y0 = track.origin_W + side * np.array([block.col0, block.row0])
        width, depth = side * (block.col1 - block.col0), side * (
            block.row1 - block.row0)
        meshcat.SetObject(path, Box(width, depth, 1.0), LIKELIHOOD_RGBA)
        meshcat.SetTransform(path, RigidTransform(
            [x0 + width / 2, y0 + depth / 2, 0.0]))
        for frame, level in block.keys:
            animation.SetProperty(frame, path, "scale", _column_scale(level))
    return blocks


def _contact_marker(meshcat: Meshcat, animation, path: str, point_W,
                    rgba: Rgba, frame: int):
    """A sphere at the point in the working plane and a pin above it
    (the point itself may be inside the target or the map's columns),
    hidden until `frame`."""
    x, y = point_W
    meshcat.SetTransform(path, RigidTransform([x, y, WORKING_PLANE_Z]))
    meshcat.SetObject(f"{path}/point", Sphere(CONTACT_RADIUS_M), rgba)
    meshcat.SetObject(f"{path}/pin", Cylinder(PIN_RADIUS_M, PIN_HEIGHT_M),
                      rgba)
    meshcat.SetTransform(f"{path}/pin",
                         RigidTransform([0.0, 0.0, PIN_HEIGHT_M / 2]))
    if frame > 0:
        animation.SetProperty(0, path, "visible", False)
        animation.SetProperty(frame - 1, path, "visible", False)
    animation.SetProperty(frame, path, "visible", True)


def draw_contacts(meshcat: Meshcat, animation, contacts: list[dict],
                  fps: float = REPLAY_FPS):
    """For each felt contact of the record (`contacts`: t_s, estimate_W,
    truth_W), a marker at the estimate and one at Drake's true contact
    point (none for a false contact), shown from t_s on."""
    for k, contact in enumerate(contacts):
        frame = frame_of(contact["t_s"], fps)
        _contact_marker(meshcat, animation, f"{CONTACTS_PATH}/{k}/estimate",
                        contact["estimate_W"], ESTIMATE_RGBA, frame)
        if contact["truth_W"] is not None:
            _contact_marker(meshcat, animation, f"{CONTACTS_PATH}/{k}/truth",
                            contact["truth_W"], TRUTH_RGBA, frame)


class EpisodeReplay:
    """One episode's replay: pass `add_to_diagram` as build_tbas_diagram's
    (run_episode's) `observers`, run the episode, then `write_html`."""

    def __init__(self, meshcat: Meshcat | None = None):
        # Meshcat serves on a local port; nothing here waits for a browser.
        self.meshcat = meshcat or Meshcat()
        self.visualizer = None
        self.recorder = None

    def add_to_diagram(self, builder, world, systems) -> dict:
        """Adds the visualizer (recording from now on) and, when the
        diagram has a memory with a likelihood, its recorder."""
        self.visualizer = MeshcatVisualizer.AddToBuilder(
            builder, world.scene_graph, self.meshcat,
            MeshcatVisualizerParams(
                publish_period=1.0 / REPLAY_FPS, role=Role.kIllustration,
                prefix=VISUALIZER_PREFIX))
        self.visualizer.set_name("replay_visualizer")
        # The poses are also sent as they are recorded: a browser at
        # meshcat.web_url() watches the episode live.
        self.meshcat.StartRecording(REPLAY_FPS, True)
        added = {"replay_visualizer": self.visualizer}
        memory = systems.get("memory")
        if memory is not None and memory.HasOutputPort("likelihood"):
            self.recorder = builder.AddNamedSystem(
                "replay_likelihood", LikelihoodRecorder())
            builder.Connect(memory.GetOutputPort("likelihood"),
                            self.recorder.GetInputPort("likelihood"))
            added["replay_likelihood"] = self.recorder
        return added

    def html(self, result) -> str:
        """The page of the episode `result` (episode.EpisodeResult) ran."""
        meshcat = self.meshcat
        meshcat.StopRecording()
        animation = meshcat.get_mutable_recording()
        if self.recorder is not None and result.simulator is not None:
            draw_likelihood(meshcat, animation, self.recorder.track(
                self.recorder.GetMyContextFromRoot(
                    result.simulator.get_context())))
        draw_contacts(meshcat, animation, result.record["contacts"])
        if meshcat.HasPath(SCREEN_PATH):
            meshcat.SetProperty(SCREEN_PATH, "modulated_opacity",
                                SCREEN_OPACITY)
        for helper in HIDDEN_HELPERS:
            meshcat.SetProperty(helper, "visible", False)
        meshcat.SetCameraPose(CAMERA_W, CAMERA_TARGET_W)
        meshcat.PublishRecording()
        return meshcat.StaticHtml()

    def write_html(self, result, path):
        """The page, written whole or not at all."""
        write_text_atomic(path, self.html(result))
