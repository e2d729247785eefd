"""What the paper's figures draw of one episode, as plain picklable data
(an episode run in a worker process returns it): taken from the episode
monitor's log and, for the experimenter's labels, from ground truth (the
plant's bodies). Nothing here flows back into the robot."""

from dataclasses import dataclass, field

import numpy as np

from tbas_drake.experiments.episode_monitor import EpisodeLog
from tbas_drake.perception.cca_contingency import CcaContingencyConfig
from tbas_drake.perception.frame_segmentation import SELF_ID_BASE, SELF_TOOL_ID

# An object is named after the ground-truth body of its colour (each
# channel of its mean colour within COLOR_TOLERANCE of the body's diffuse
# colour: shading moves the tool's by up to 0.1) whose centre lies nearest
# its image centre on average over the swing, if within
# IDENTITY_TOLERANCE_M (the screen's top, 0.25 m up, is seen about 5 cm
# off its centre in the working plane; a pixel is about 1.6 cm).
COLOR_TOLERANCE = 0.15
IDENTITY_TOLERANCE_M = 0.08
TOOL, DISTRACTOR, TARGET = "tool", "distractor", "target"
SCREEN, POST = "screen", "post"


@dataclass
class EpisodeFigureData:
    """One episode as its figures need it. `tool_polygon_G` is the body
    schema's learned outline (what the faces of the action log refer to),
    or the tool file's where none was learned; `action_pose_s` the time of
    each action's first true tool–target contact, or of its start."""

    tool: str | None
    outcome: str | None
    tool_polygon_G: np.ndarray | None
    times_s: np.ndarray
    hand_poses_W: np.ndarray  # (n, 3): X_WG as (x, y, φ) at times_s
    target_path_W: np.ndarray | None  # (n, 2) at times_s
    actions: list = field(default_factory=list)  # ActionRecords
    action_pose_s: list = field(default_factory=list)
    screen_W: tuple | None = None  # ((x0, x1), (y0, y1)), None without one
    likelihood_moments: list = field(default_factory=list)
    contingency: list = field(default_factory=list)  # Contingency samples
    object_names: dict = field(default_factory=dict)  # id -> what it is
    # The contingency check's detection threshold.
    threshold: float = CcaContingencyConfig().threshold
    swing_start_s: float = 0.0
    swing_end_s: float = 0.0
    in_step_until_s: float = 0.0  # the distractor's in-step phase, if any


def link_name(object_id: int) -> str | None:
    """The arm's own objects by their segmenter ids (None for others)."""
    if object_id == SELF_TOOL_ID:
        return "tool (assimilated)"
    if object_id >= SELF_ID_BASE:
        return f"arm link {object_id - SELF_ID_BASE + 1}"
    return None


def _visual(world, body, name_part: str | None = None):
    """(X_BV, rgb) of the body's first visual geometry (whose name holds
    `name_part`, if given), from Drake's scene graph."""
    inspector = world.scene_graph.model_inspector()
    for geometry in world.plant.GetVisualGeometriesForBody(body):
        if name_part is None or name_part in inspector.GetName(geometry):
            properties = inspector.GetIllustrationProperties(geometry)
            rgba = properties.GetProperty("phong", "diffuse")
            return (inspector.GetPoseInFrame(geometry),
                    np.array(rgba.rgba[:3], dtype=float))
    return None


def _true_bodies(world) -> dict:
    """{name: (body, p_BC the centre in the body's frame, rgb)} for what
    the camera may see besides the arm: the tool (its outline's centroid),
    the distractor, the target, the screen and the post."""
    plant = world.plant
    bodies = {}
    if world.tool_body is not None:
        centroid = world.tool.shape_G.centroid
        bodies[TOOL] = (world.tool_body, np.array([centroid.x, centroid.y,
                                                    0.0]),
                        np.asarray(world.tool.color, dtype=float))
    named = [(DISTRACTOR, None if world.distractor is None
              else plant.GetBodyByName("box", world.distractor), None),
             (TARGET, world.target_body, None),
             (POST, world.post_body, None),
             (SCREEN, plant.world_body(), "blinder")]
    for name, body, part in named:
        visual = None if body is None else _visual(world, body, part)
        if visual is not None:
            X_BV, rgb = visual
            bodies[name] = (body, X_BV.translation(), rgb)
    return bodies


def _true_centres(world, bodies: dict, plant_positions: list) -> list[dict]:
    """The bodies' true (x, y) at each logged plant state."""
    plant = world.plant
    context = plant.CreateDefaultContext()
    centres = []
    for state in plant_positions:
        plant.SetPositionsAndVelocities(context, state)
        centres.append({
            name: (plant.EvalBodyPoseInWorld(context, body) @ p_BC)[:2]
            for name, (body, p_BC, _) in bodies.items()})
    return centres


def _identity(colors: list, distances: dict, body_colors: dict) -> str | None:
    """The body of the object's colour nearest it on average (ties: the
    name first in sorted order), or None."""
    mean_color = np.mean(colors, axis=0)
    mean = {name: float(np.mean(d)) for name, d in distances.items()
            if np.max(np.abs(body_colors[name] - mean_color))
            <= COLOR_TOLERANCE}
    best = min(sorted(mean), key=mean.get, default=None)
    if best is None or mean[best] > IDENTITY_TOLERANCE_M:
        return None
    return best


def name_objects(observations: list, true_centres: list[dict],
                 body_colors: dict) -> dict:
    """{object id: what it is}: the arm's own objects by their ids, any
    other after the body of its colour nearest it (see COLOR_TOLERANCE;
    else "object k"). `observations` are Observations, `true_centres` the
    bodies' {name: (x, y)} at the same samples, `body_colors` their
    {name: rgb}. Two objects named after the same body are numbered."""
    colors: dict[int, list] = {}
    distances: dict[int, dict[str, list[float]]] = {}
    for seen, truth in zip(observations, true_centres):
        for obj in seen.objects:
            if link_name(obj.id) is not None:
                continue
            colors.setdefault(obj.id, []).append(np.asarray(obj.color))
            for name, centre in truth.items():
                distances.setdefault(obj.id, {}).setdefault(name, []).append(
                    float(np.linalg.norm(np.asarray(obj.center_W) - centre)))
    names = {obj.id: link_name(obj.id) for seen in observations
             for obj in seen.objects if link_name(obj.id) is not None}
    for obj_id in sorted(colors):
        names[obj_id] = _identity(colors[obj_id], distances.get(obj_id, {}),
                                  body_colors) or f"object {obj_id}"
    taken: dict[str, list[int]] = {}
    for obj_id in sorted(names):
        taken.setdefault(names[obj_id], []).append(obj_id)
    for name, ids in taken.items():
        if len(ids) > 1:
            for k, obj_id in enumerate(ids):
                names[obj_id] = f"{name} {k + 1}"
    return names


def _logged_names(log: EpisodeLog, world, until_s: float) -> dict:
    """name_objects over the monitor's samples up to `until_s`."""
    index = {t: k for k, t in enumerate(log.times_s)}
    kept = [(o, index[t]) for t, o in log.tbas_values.get("observations", [])
            if t <= until_s and t in index]
    bodies = _true_bodies(world)
    centres = _true_centres(world, bodies,
                            [log.plant_positions[k] for _, k in kept])
    return name_objects([o for o, _ in kept], centres,
                        {name: rgb for name, (_, _, rgb) in bodies.items()})


def action_pose_times(actions: list, target_contacts: list,
                      end_s: float) -> list[float]:
    """For each action, the time of its first true tool–target contact
    (Drake's, `target_contacts` as (t, point, force)), or its start; an
    action still running ends at `end_s`."""
    times = []
    for action in actions:
        t_end = end_s if action.t_end_s is None else action.t_end_s
        touches = [t for t, _, _ in target_contacts
                   if action.t_start_s <= t <= t_end]
        times.append(min(touches) if touches else action.t_start_s)
    return times


def learned_polygon(log: EpisodeLog, tool=None) -> np.ndarray | None:
    """The body schema's last tool polygon in G, else the tool file's
    outline (`tool`, a ToolSpec), else None."""
    schemas = log.tbas_values.get("body_schema", [])
    if schemas and schemas[-1][1].tool_polygon_G is not None:
        return np.asarray(schemas[-1][1].tool_polygon_G, dtype=float)
    if tool is not None:
        return np.array(tool.shape_G.exterior.coords)[:-1]
    return None


def screen_of(scenario) -> tuple | None:
    """The scenario's screen as ((x0, x1), (y0, y1)), None without one."""
    blinder = scenario.blinder
    if not blinder.present:
        return None
    return (tuple(blinder.x_range), tuple(blinder.y_range))


def figure_data(record: dict, log: EpisodeLog, handles,
                scenario) -> EpisodeFigureData:
    """The figures' data of an episode: its record, the monitor's log, the
    diagram's handles (TbasDiagram) and the scenario it ran."""
    world, swing = handles.world, handles.swing
    times = np.array(log.times_s, dtype=float)
    hands = (np.array(log.hand_states)[:, :3] if log.hand_states
             else np.zeros((0, 3)))
    xy = world.target_xy_slice()
    target = (None if xy is None or not log.plant_positions
              else np.array([p[xy] for p in log.plant_positions]))
    status = log.planner_status
    actions = [] if status is None else list(status.action_log)
    end_s = float(times[-1]) if len(times) else 0.0
    return EpisodeFigureData(
        tool=record["tool"], outcome=record["outcome"],
        tool_polygon_G=learned_polygon(log, world.tool), times_s=times,
        hand_poses_W=hands, target_path_W=target, actions=actions,
        action_pose_s=action_pose_times(actions, log.target_contacts, end_s),
        screen_W=screen_of(scenario),
        likelihood_moments=list(log.likelihood_moments),
        contingency=[c for _, c in log.tbas_values.get("contingency", [])],
        object_names=_logged_names(log, world, swing.end_s),
        threshold=scenario.cca_contingency.threshold,
        swing_start_s=swing.rest_s, swing_end_s=swing.end_s,
        in_step_until_s=scenario.distractor.in_step_until_s
        if scenario.distractor.present else 0.0)


def episode_figure_data(result, scenario) -> EpisodeFigureData:
    """figure_data of an EpisodeResult run from `scenario`."""
    return figure_data(result.record, result.log, result.handles, scenario)
