"""The paper's figures (Fig. 6, 7, 8) drawn headless from small hand-made
episodes, with what each must show checked against the hand-made input;
the names of tracked objects; benchmarks/paper_figures.py's files and its
refusal of bad input."""

import importlib.util
from pathlib import Path

import matplotlib
from matplotlib.colors import LogNorm, to_rgba
import numpy as np
import pytest

from tbas_drake.action.planner.status import ActionKind, ActionRecord
from tbas_drake.core.messages import (
    Contingency,
    Likelihood,
    Observations,
    ObservedObject,
)
from tbas_drake.experiments import figures
from tbas_drake.experiments.episode_monitor import (
    BEFORE_CONTACT,
    FIRST_CONTACT,
    EpisodeLog,
    LikelihoodMoment,
)
from tbas_drake.experiments.figure_data import (
    EpisodeFigureData,
    action_pose_times,
    name_objects,
)
from tbas_drake.experiments.figures_common import KIND_COLORS
from tbas_drake.experiments.figures_likelihood import (
    PROBABILITY_FLOOR,
    draw_likelihood_grid,
)
from tbas_drake.experiments.figures_paths import FACE_WIDTH, draw_tool_paths
from tbas_drake.experiments.figures_perception import draw_contingency_cases
from tbas_drake.perception.frame_segmentation import SELF_ID_BASE

SCRIPT = (Path(__file__).resolve().parent.parent / "benchmarks"
          / "paper_figures.py")
SCREEN_W = ((-0.35, 0.35), (0.55, 0.95))
# A 4 × 5 map of 0.1 m cells from (-0.25, 0.5): zeros but for a peak.
GRID_ORIGIN_W = np.array([-0.25, 0.5])
GRID_CELL_M = 0.1
PEAK = 0.5
SQUARE_G = np.array([[0.0, -0.01], [0.2, -0.01], [0.2, 0.1], [0.0, 0.1]])


def _likelihood(peak: float) -> Likelihood:
    p = np.zeros((4, 5))
    p[2, 3] = peak
    p[0, 0] = 1.0 - peak
    return Likelihood(time_s=0.0, origin_W=GRID_ORIGIN_W,
                      cell_m=GRID_CELL_M, probability=p)


def _moment(t, label, index, peak=PEAK):
    return LikelihoodMoment(t_s=t, label=label, action_index=index,
                            likelihood=_likelihood(peak),
                            truth_W=np.array([0.1, 0.75]),
                            hand_pose_W=np.array([0.0, 0.3, np.pi / 2]))


def _episode(tool="T", moments=(), actions=(), pose_s=()) -> EpisodeFigureData:
    times = np.round(np.arange(0.0, 4.01, 0.1), 1)
    hands = np.column_stack([0.1 * np.ones_like(times), 0.2 + 0.1 * times,
                             np.full_like(times, np.pi / 2)])
    target = np.column_stack([np.full_like(times, 0.1),
                              0.8 - 0.05 * times])
    return EpisodeFigureData(
        tool=tool, outcome="retrieved", tool_polygon_G=SQUARE_G,
        times_s=times, hand_poses_W=hands, target_path_W=target,
        actions=list(actions), action_pose_s=list(pose_s),
        screen_W=SCREEN_W, likelihood_moments=list(moments))


def test_figures_draw_on_the_headless_backend():
    assert matplotlib.get_backend().lower() == "agg"


# Fig. 8.

def test_fig8_has_a_row_per_tool_a_column_per_moment_and_one_log_scale():
    long_row = _episode("T", [_moment(1.0, FIRST_CONTACT, None),
                              _moment(2.0, "sweep", 0),
                              _moment(3.5, "retrieve", 1, peak=0.8)])
    short_row = _episode("F", [_moment(1.5, "sweep", 0)])
    fig = draw_likelihood_grid([long_row, short_row])
    colorbars = [ax for ax in fig.axes if ax.get_label() == "<colorbar>"]
    cells = [ax for ax in fig.axes if ax not in colorbars]
    assert len(colorbars) == 1
    assert len(cells) == 2 * 3  # rows × the longest row's moments
    drawn = [ax for ax in cells if ax.images]
    assert len(drawn) == 3 + 1
    assert sum(not ax.axison for ax in cells) == 2  # the short row's blanks
    norms = {id(ax.images[0].norm) for ax in drawn}
    assert len(norms) == 1  # one colour scale for every cell
    norm = drawn[0].images[0].norm
    assert isinstance(norm, LogNorm)
    assert norm.vmin == PROBABILITY_FLOOR
    assert norm.vmax == 0.8  # the largest probability of any moment
    # A cell of probability 0 is drawn at the floor, not left out.
    assert drawn[0].images[0].get_array().min() == PROBABILITY_FLOOR
    # The map's extent, in metres, is the grid's.
    assert drawn[0].images[0].get_extent() == pytest.approx(
        [-0.25, 0.25, 0.5, 0.9])
    titles = [ax.get_title() for ax in drawn]
    assert titles[:3] == ["first contact, t = 1.0 s",
                          "after 1: sweep, t = 2.0 s",
                          "after 2: retrieve, t = 3.5 s"]
    assert cells[0].get_ylabel().startswith("T")
    assert cells[3].get_ylabel().startswith("F")
    # The tool's outline at the moment's hand pose (0, 0.3, π/2): the
    # polygon's corner (0.2, 0.1) in G is at (-0.1, 0.5) in W.
    outlines = [line.get_xydata() for line in drawn[0].lines
                if len(line.get_xydata()) == len(SQUARE_G) + 1]
    assert any(np.allclose(xy[2], [-0.1, 0.5]) for xy in outlines)
    matplotlib.pyplot.close(fig)


def test_fig8_row_without_a_moment_is_blank_and_said():
    fig = draw_likelihood_grid([_episode("I"),
                                _episode("T", [_moment(1.0, "look", 0)])])
    cells = [ax for ax in fig.axes if ax.get_label() != "<colorbar>"]
    assert len(cells) == 2 and not cells[0].axison and cells[1].images
    assert [t.get_text() for t in cells[0].texts] == [
        "I: no contact, no action"]
    matplotlib.pyplot.close(fig)


def test_fig8_of_one_episode_for_tbas_run(tmp_path):
    log = EpisodeLog()
    assert figures.likelihood_snapshots(log, _Scenario(), tmp_path / "a.png"
                                        ) is None
    log.likelihood_moments = [_moment(1.0, FIRST_CONTACT, None)]
    path = figures.likelihood_snapshots(log, _Scenario(), tmp_path / "b.png")
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


class _Blinder:
    present = True
    x_range, y_range = SCREEN_W


class _Scenario:
    tool = "T"
    blinder = _Blinder()


# Fig. 7.

def _all_kinds():
    face = ((0.2, 0.0), (0.2, 0.1))
    kinds = [ActionKind.SWEEP, ActionKind.STRIKE, ActionKind.RETRIEVE,
             ActionKind.DRAG, ActionKind.LOOK]
    starts = [0.2, 0.7, 1.2, 1.7, 2.2]
    return [ActionRecord(kind, t_start_s=t, t_end_s=t + 0.5,
                         face_G=None if kind in (ActionKind.SWEEP,
                                                 ActionKind.LOOK) else face)
            for t, kind in zip(starts, kinds)]


def test_fig7_draws_each_kind_in_its_colour_with_the_face_used():
    actions = _all_kinds()
    pose_s = [a.t_start_s for a in actions]
    fig = draw_tool_paths(_episode(actions=actions, pose_s=pose_s))
    (ax,) = fig.axes
    legend = [t.get_text() for t in ax.get_legend().get_texts()]
    # Every kind in ActionKind's order, whatever the order taken.
    assert legend == ["sweep", "retrieve", "drag", "strike", "look",
                      "face used", "target (true)", "screen"]
    for kind in ActionKind:
        k = [a.kind for a in actions].index(kind)
        start = np.array([0.1, 0.2 + 0.1 * actions[k].t_start_s])
        if actions[k].face_G is not None:
            # The face's midpoint (0.2, 0.05) in G, the hand turned π/2:
            # (−0.05, 0.2) from G in W.
            start = start + [-0.05, 0.2]
        paths = [line for line in ax.lines
                 if len(line.get_xydata()) > 1
                 and np.allclose(line.get_xydata()[0], start)
                 and line.get_linewidth() > 1]
        assert paths, kind
        assert to_rgba(paths[0].get_color()) == to_rgba(KIND_COLORS[kind])
    # The strike (2nd action) starts at t = 0.7 s, the hand at
    # (0.1, 0.27, π/2): its face (0.2, 0) – (0.2, 0.1) in G lies from
    # (0.1, 0.47) to (0.0, 0.47) in W.
    faces = [line.get_xydata() for line in ax.lines
             if line.get_linewidth() == FACE_WIDTH]
    assert len(faces) == 3  # strike, retrieve and drag have a face
    assert np.allclose(faces[0], [[0.1, 0.47], [0.0, 0.47]])
    assert ax.get_xlabel() == "x (m)" and ax.get_ylabel() == "y (m)"
    matplotlib.pyplot.close(fig)


def test_fig7_legend_names_only_the_kinds_taken():
    sweep = ActionRecord(ActionKind.SWEEP, 0.2, 1.0)
    pull = ActionRecord(ActionKind.RETRIEVE, 1.0, None,
                        face_G=((0.2, 0.0), (0.2, 0.1)))
    fig = draw_tool_paths(_episode(actions=[sweep, pull], pose_s=[0.2, 1.0]))
    legend = [t.get_text() for t in fig.axes[0].get_legend().get_texts()]
    assert legend == ["sweep", "retrieve", "face used", "target (true)",
                      "screen"]
    matplotlib.pyplot.close(fig)


def test_an_action_is_drawn_at_its_first_true_contact_or_its_start():
    actions = [ActionRecord(ActionKind.SWEEP, 0.0, 1.0),
               ActionRecord(ActionKind.RETRIEVE, 1.0, 2.0),
               ActionRecord(ActionKind.STRIKE, 2.0, None)]
    contacts = [(1.4, np.zeros(3), 2.0), (1.2, np.zeros(3), 1.0),
                (2.5, np.zeros(3), 1.0)]
    assert action_pose_times(actions, contacts, end_s=3.0) == [0.0, 1.2, 2.5]
    assert action_pose_times(actions, [], end_s=3.0) == [0.0, 1.0, 2.0]


# Fig. 6.

def _contingency_samples():
    samples = []
    for k in range(10):
        t = 0.1 * k
        samples.append(Contingency(
            time_s=t, object_ids=[0, 2, SELF_ID_BASE],
            correlations=[0.9 - 0.08 * k, 0.5 + 0.05 * k, 0.7],
            tool_id=2 if t >= 0.6 else -1,
            detected_at_s=0.6 if t >= 0.6 else None))
    return samples


def test_fig6_names_every_object_draws_the_threshold_and_the_detection():
    data = _episode()
    data.contingency = _contingency_samples()
    data.object_names = {0: "distractor", 2: "tool"}
    data.threshold = 0.9
    data.swing_start_s, data.swing_end_s = 0.0, 0.9
    data.in_step_until_s = 0.3
    fig = draw_contingency_cases([("in step", data)])
    ax = fig.axes[0]
    legend = [t.get_text() for t in ax.get_legend().get_texts()]
    assert legend == ["distractor", "tool = detected as the tool",
                      "arm link 1", "threshold 0.9",
                      "distractor in step with the hand"]
    (threshold,) = [line for line in ax.lines
                    if line.get_label() == "threshold 0.9"]
    assert np.allclose(threshold.get_ydata(), 0.9)
    # The star sits on the tool's curve at the detection (t = 0.6 s).
    (star,) = [line for line in ax.lines if line.get_marker() == "*"]
    assert np.allclose(star.get_xydata(), [[0.6, 0.5 + 0.05 * 6]])
    assert any("ground truth" in t.get_text() for t in fig.texts)
    matplotlib.pyplot.close(fig)


# Object names.

def _seen(obj_id, color, centre, is_self=False):
    return ObservedObject(id=obj_id, color=color,
                          center_W=np.asarray(centre, float),
                          axis_angle_rad=0.0, contour_W=np.zeros((0, 2)),
                          is_self=is_self)


def test_objects_are_named_after_the_nearest_body_of_their_colour():
    grey, red, yellow = (0.6, 0.6, 0.6), (0.9, 0.1, 0.1), (0.95, 0.85, 0.1)
    colors = {"screen": np.array(grey), "target": np.array(red),
              "tool": np.array(yellow)}
    # The screen's top seen 5 cm off its centre, nearer the hidden
    # target's centre than its own: its colour names it.
    truth = {"screen": np.array([0.0, 0.75]),
             "target": np.array([0.05, 0.78]),
             "tool": np.array([0.4, 0.2])}
    frame = Observations(objects=[
        _seen(0, (0.6, 0.6, 0.6), [0.0, 0.804]),
        _seen(1, (0.87, 0.78, 0.1), [0.43, 0.22]),
        _seen(2, (0.87, 0.78, 0.1), [-0.6, 0.2]),  # like the tool, far
        _seen(SELF_ID_BASE + 1, (0.5, 0.5, 0.5), [0.1, 0.3], is_self=True),
    ])
    names = name_objects([frame, frame], [truth, truth], colors)
    assert names == {0: "screen", 1: "tool", 2: "object 2",
                     SELF_ID_BASE + 1: "arm link 2"}


# The script.

def _script():
    spec = importlib.util.spec_from_file_location("paper_figures", SCRIPT)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_the_script_writes_every_figure(tmp_path):
    episodes = [_episode(tool, [_moment(1.0, FIRST_CONTACT, None)],
                         actions=[ActionRecord(ActionKind.SWEEP, 0.2, 1.0)],
                         pose_s=[0.2])
                for tool in ("T", "F")]
    for data in episodes:
        data.contingency = _contingency_samples()
    in_step = _episode("T")
    in_step.contingency = _contingency_samples()
    in_step.in_step_until_s = 0.3
    written = _script().write_figures(episodes, in_step, tmp_path)
    names = ["fig6.png", "fig6_F.png", "fig6_T.png", "fig7_F.png",
             "fig7_T.png", "fig8.png"]
    assert [p.name for p in written] == names
    assert sorted(p.name for p in tmp_path.iterdir()) == names


@pytest.mark.parametrize("args", [["--tools", "spoon"], ["--jobs", "0"],
                                  ["--frobnicate"]])
def test_the_script_refuses_bad_input_in_one_line(args, tmp_path, capsys):
    out = tmp_path / "out"
    with pytest.raises(SystemExit) as exit_:
        raise SystemExit(_script().main(args + ["--out", str(out)]))
    assert exit_.value.code == 2
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("paper_figures:")
    assert not out.exists()


# The monitor's moments.

def _moment_monitor():
    from pydrake.common.value import AbstractValue
    from pydrake.multibody.plant import ContactResults
    from pydrake.systems.sensors import ImageRgba8U

    from tbas_drake.action.planner.status import PlannerStatus
    from tbas_drake.core.messages import ContactEstimate
    from tbas_drake.experiments.episode_monitor import EpisodeMonitor

    dut = EpisodeMonitor(num_positions=6, frame_rate_hz=0.0,
                         target_position_slice=slice(4, 6),
                         tbas_ports={"contact": ContactEstimate(),
                                     "likelihood": Likelihood(),
                                     "phase": PlannerStatus()})
    context = dut.CreateDefaultContext()
    dut.GetInputPort("plant_state").FixValue(
        context, np.array([0, 0, 0, 0, 0.1, 0.8]))
    for name, value in (("contact_results", ContactResults()),
                        ("color_image", ImageRgba8U())):
        dut.GetInputPort(name).FixValue(context, AbstractValue.Make(value))
    dut.GetInputPort("wrist_wrench").FixValue(context, np.zeros(6))
    return dut, context


def _at(dut, context, t, *, hand_x=0.0, contact=None, map_s=None,
        actions=None):
    """Sets the monitor's inputs at time t and samples."""
    from pydrake.common.value import AbstractValue

    from tbas_drake.action.planner.status import PlannerStatus
    from tbas_drake.core.messages import ContactEstimate

    context.SetTime(t)
    dut.GetInputPort("hand_state").FixValue(
        context, np.array([hand_x, 0.3, 0.0, 0, 0, 0, 0, 0, 0]))
    dut.GetInputPort("contact").FixValue(context, AbstractValue.Make(
        contact or ContactEstimate(time_s=t)))
    likelihood = _likelihood(PEAK)
    likelihood.time_s = t if map_s is None else map_s
    dut.GetInputPort("likelihood").FixValue(
        context, AbstractValue.Make(likelihood))
    dut.GetInputPort("phase").FixValue(context, AbstractValue.Make(
        PlannerStatus(action_log=list(actions or []))))
    dut.sample_now(context)


def test_the_monitor_logs_the_map_after_the_first_contact_and_each_action():
    from tbas_drake.core.messages import ContactEstimate

    dut, context = _moment_monitor()
    sweep_open = ActionRecord(ActionKind.SWEEP, 0.0)
    sweep = ActionRecord(ActionKind.SWEEP, 0.0, 0.3)
    pull_open = ActionRecord(ActionKind.RETRIEVE, 0.3)
    pull = ActionRecord(ActionKind.RETRIEVE, 0.3, 5.0)
    touch = ContactEstimate(time_s=0.1, in_contact=True, onset_s=0.07)
    # The first action starts: the map before any contact.
    _at(dut, context, 0.0, hand_x=0.01, actions=[sweep_open])
    # The contact is reported at 0.1 s; the map updated then has not yet
    # taken it in (it read the solver's state before the report).
    _at(dut, context, 0.1, contact=touch, actions=[sweep_open])
    assert len(dut.log(context).likelihood_moments) == 1
    _at(dut, context, 0.15, hand_x=0.05, contact=touch, actions=[sweep_open])
    _at(dut, context, 0.2, contact=touch, actions=[sweep_open])
    _at(dut, context, 0.3, hand_x=0.1, actions=[sweep, pull_open])
    # During the pull: 1.5 s and 3 s into it, and no more.
    for t, x in ((1.7, 0.0), (1.8, 0.12), (3.3, 0.14), (4.8, 0.0)):
        _at(dut, context, t, hand_x=x, actions=[sweep, pull_open])
    _at(dut, context, 5.0, hand_x=0.2, actions=[sweep, pull])
    _at(dut, context, 5.1, actions=[sweep, pull])
    moments = dut.log(context).likelihood_moments
    assert [(m.t_s, m.label, m.action_index) for m in moments] == [
        (0.0, BEFORE_CONTACT, None), (0.15, FIRST_CONTACT, None),
        (0.3, "sweep", 0), (1.8, "during retrieve", 1),
        (3.3, "during retrieve", 1), (5.0, "retrieve", 1)]
    assert [m.hand_pose_W[0] for m in moments] == [
        0.01, 0.05, 0.1, 0.12, 0.14, 0.2]
    assert all(np.array_equal(m.truth_W, [0.1, 0.8]) for m in moments)
    assert moments[0].likelihood.probability[2, 3] == PEAK
    # A copy: the map the port held is not the one logged.
    value = dut.GetInputPort("likelihood").Eval(context)
    assert moments[-1].likelihood is not value
    assert moments[-1].likelihood.probability is not value.probability


def test_rack_figure_draws_every_object_and_marks_the_chosen(tmp_path):
    from matplotlib.colors import to_rgba

    from tbas_drake.experiments.figures_common import plt
    from tbas_drake.experiments.figures_rack import (
        CHOSEN_COLOR,
        OTHER_COLOR,
        draw_rack,
        rack_figure,
    )

    def box(x, y):
        return [[x - 0.1, y - 0.02], [x + 0.1, y - 0.02], [x + 0.1, y + 0.02],
                [x - 0.1, y + 0.02]]

    choice = {"chosen": 1, "objects": [
        {"id": 3, "center_W": [-0.4, 0.2], "outline_W": box(-0.4, 0.2),
         "grip_W": [-0.3, 0.2, np.pi], "pull_reach_m": 0.8, "score": 0.5},
        {"id": 5, "center_W": [0.4, 0.1], "outline_W": box(0.4, 0.1),
         "grip_W": [0.3, 0.1, 0.0], "pull_reach_m": 0.9, "score": 0.7}]}
    fig, ax = plt.subplots()
    draw_rack(ax, choice, ((-0.35, 0.35), (0.55, 0.95)))
    fills = [p for p in ax.patches if p.get_fill() and len(p.get_xy()) == 5]
    colours = [p.get_facecolor()[:3] for p in fills]
    assert colours == [to_rgba(OTHER_COLOR)[:3], to_rgba(CHOSEN_COLOR)[:3]]
    texts = [t.get_text() for t in ax.texts]
    assert "3: p 0.50\nreach 0.80 m" in texts
    assert "5: p 0.70\nreach 0.90 m" in texts
    plt.close(fig)
    assert rack_figure(choice, None, tmp_path / "rack.png").stat().st_size


def test_fig8_titles_name_the_moment():
    from tbas_drake.experiments.figures_likelihood import moment_title

    assert moment_title(_moment(0.0, BEFORE_CONTACT, None)) == (
        "before contact, t = 0.0 s")
    assert moment_title(_moment(1.8, "during retrieve", 1)) == (
        "during 2: retrieve, t = 1.8 s")
    assert moment_title(_moment(5.0, "retrieve", 1)) == (
        "after 2: retrieve, t = 5.0 s")
