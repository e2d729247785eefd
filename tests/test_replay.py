"""`tbas run --replay`: replay.html, the episode in 3-D. Its parts against
hand computations; then one default episode through the command, its page
read back (Meshcat's messages, decoded) against the episode's record and
the scene's geometry. tests/test_replay_browser.py looks at it."""

import json
import re

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.geometry import MeshcatVisualizer
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder, LeafSystem
import pytest
import replay_pages
from replay_pages import (
    LINKS,
    TARGET,
    TOOL,
    animation_tracks,
    last_transform,
    value_at,
)

from tbas_drake.core.arm_model import WORKING_PLANE_Z
from tbas_drake.core.messages import Likelihood
from tbas_drake.experiments import cli
from tbas_drake.experiments.diagram import build_tbas_diagram
from tbas_drake.experiments.episode import run_episode
from tbas_drake.experiments.replay import (
    HIDDEN_SCALE,
    REPLAY_FPS,
    SCREEN_OPACITY,
    SCREEN_PATH,
    ColumnBlock,
    LikelihoodRecorder,
    column_masses,
    height_levels,
    level_keys,
    merge_columns,
)
from tbas_drake.experiments.scenario import load_scenario

# --- the parts, by hand ---------------------------------------------------

def test_column_masses_sum_squares_of_cells_padding_with_zeros():
    p = np.arange(15.0).reshape(3, 5)
    # Rows {0,1},{2}; columns {0,1},{2,3},{4}.
    expected = np.array([[0 + 1 + 5 + 6, 2 + 3 + 7 + 8, 4 + 9],
                         [10 + 11, 12 + 13, 14]])
    np.testing.assert_array_equal(column_masses(p, 2), expected)


def test_height_levels_are_log_steps_above_the_floor():
    # floor 1e-2, 10 levels: log(m/floor)/log(100) of 10.
    levels = height_levels(np.array([0.005, 0.01, 0.1, 1.0, 0.0101]),
                           floor=1e-2, levels=10)
    # Below the floor undrawn; at it the lowest drawn level, not 0.
    np.testing.assert_array_equal(levels, [0, 1, 5, 10, 1])


def test_level_keys_hold_the_old_level_until_the_frame_before_a_change():
    assert level_keys([0, 4, 8, 12], np.array([0, 3, 3, 5])) == [
        (0, 0), (3, 0), (4, 3), (11, 3), (12, 5)]
    # A change on the next frame needs no hold.
    assert level_keys([0, 1], np.array([2, 7])) == [(0, 2), (1, 7)]


def test_columns_with_the_same_keys_merge_into_rectangles():
    a, b = ((0, 1),), ((0, 2),)
    keys_at = {(0, 0): a, (0, 1): a, (0, 2): b,
               (1, 0): a, (1, 1): a, (1, 2): a,
               (2, 0): a, (2, 1): a}
    # Row 1's run of a is three columns wide, not row 0's two: a block of
    # its own; row 2's two-column run is not next to row 0's: another.
    assert merge_columns(keys_at) == [
        ColumnBlock(0, 1, 0, 2, a), ColumnBlock(0, 1, 2, 3, b),
        ColumnBlock(1, 2, 0, 3, a), ColumnBlock(2, 3, 0, 2, a)]
    square = {(r, c): a for r in (3, 4) for c in (5, 6)}
    assert merge_columns(square) == [ColumnBlock(3, 5, 5, 7, a)]


class _SteppedLikelihood(LeafSystem):
    """A likelihood map that changes once, at CHANGE_S."""

    CHANGE_S = 0.3

    def __init__(self):
        super().__init__()
        self.DeclareAbstractOutputPort(
            "likelihood", lambda: _model_value(), self._calc)

    def _calc(self, context, output):
        after = context.get_time() >= self.CHANGE_S
        p = np.zeros((4, 4))
        p[3 if after else 0, 3 if after else 0] = 1.0
        output.set_value(Likelihood(
            time_s=self.CHANGE_S if after else 0.0,
            origin_W=np.array([-0.2, 0.5]), cell_m=0.01, probability=p))


def _model_value():
    return AbstractValue.Make(Likelihood())


def test_the_recorder_logs_the_map_in_columns_when_it_changes():
    builder = DiagramBuilder()
    source = builder.AddSystem(_SteppedLikelihood())
    recorder = builder.AddSystem(LikelihoodRecorder(rate_hz=8.0,
                                                    column_m=0.02))
    builder.Connect(source.get_output_port(), recorder.get_input_port())
    simulator = Simulator(builder.Build())
    simulator.AdvanceTo(1.0)
    track = recorder.track(recorder.GetMyContextFromRoot(
        simulator.get_context()))
    # Samples every 1/8 s; the map changed once (at 0.3 s, seen at 0.375).
    assert track.times_s == [0.0, 0.375]
    assert track.column_m == pytest.approx(0.02)
    np.testing.assert_array_equal(track.origin_W, [-0.2, 0.5])
    np.testing.assert_array_equal(track.masses[0], [[1, 0], [0, 0]])
    np.testing.assert_array_equal(track.masses[1], [[0, 0], [0, 1]])


def test_without_replay_the_diagram_has_nothing_of_it():
    handles = build_tbas_diagram(load_scenario())
    names = [s.get_name() for s in handles.diagram.GetSystems()]
    assert not [n for n in names if n.startswith("replay")]
    assert not [s for s in handles.diagram.GetSystems()
                if isinstance(s, MeshcatVisualizer)]


def test_bad_input_with_replay_is_one_line_exit_2_and_writes_nothing(
        tmp_path, capsys, no_episodes):
    out = tmp_path / "out"
    for args, named in ((["run", "--replay", "--tool", "nope"], "nope"),
                        (["identify", "--replay"], "--replay")):
        assert cli.main([*args, "--out", str(out)]) == 2
        (line,) = capsys.readouterr().err.strip().splitlines()
        assert named in line
        assert not out.exists()


# --- one episode through `tbas run --replay` ------------------------------


@pytest.fixture(scope="module")
def replay_run(tmp_path_factory):
    return replay_pages.replay_run(tmp_path_factory)

def test_the_page_holds_the_whole_episode_for_every_body(replay_run):
    tracks = animation_tracks(replay_run["messages"])
    record = replay_run["record"]
    last_frame = int(np.floor(record["sim_time_s"] * REPLAY_FPS))
    for path in LINKS + [TOOL, TARGET]:
        frames = [f for f, _ in tracks[path][".position"]]
        # One key per visualizer publish, 1/32 s apart, from 0 to the end.
        assert frames == list(range(last_frame + 1)), path
        assert [f for f, _ in tracks[path][".quaternion"]] == frames
    target = tracks[TARGET][".position"]
    # Ground truth: the record's target from the plant's state. The
    # visualizer's last publish precedes the end by < 1/32 s.
    np.testing.assert_allclose(target[0][1][:2],
                               record["target"]["initial_W"], atol=1e-9)
    np.testing.assert_allclose(target[-1][1][:2],
                               record["target"]["final_W"], atol=0.01)
    # The arm moved: link 3 is not where it started.
    link3 = tracks[LINKS[2]][".position"]
    assert np.linalg.norm(np.subtract(link3[-1][1], link3[0][1])) > 0.05


def test_each_contact_appears_at_its_time_with_its_true_point(replay_run):
    messages, record = replay_run["messages"], replay_run["record"]
    tracks = animation_tracks(messages)
    contacts = record["contacts"]
    assert contacts, "the default episode feels the target"
    for k, contact in enumerate(contacts):
        frame = round(contact["t_s"] * REPLAY_FPS)
        for kind, point in (("estimate", contact["estimate_W"]),
                            ("truth", contact["truth_W"])):
            path = f"/replay/contacts/{k}/{kind}"
            X = last_transform(messages, path)
            np.testing.assert_allclose(X[:3, 3], [*point, WORKING_PLANE_Z])
            visible = tracks[path][".visible"]
            assert value_at(visible, 0) is False
            assert value_at(visible, frame - 1) is False
            assert value_at(visible, frame) is True


def _drawn_blocks(messages, tracks, frame):
    """The likelihood boxes drawn at `frame`: (centre x, y, width, depth,
    height above the table)."""
    boxes = {m["path"]: m["object"]["geometries"][0] for m in messages
             if m["type"] == "set_object"
             and m["path"].startswith("/replay/likelihood/")}
    drawn = []
    for path, geometry in boxes.items():
        scale = value_at(tracks[path][".scale"], frame)
        if scale[2] > HIDDEN_SCALE:
            x, y = last_transform(messages, path)[:2, 3]
            # The unit box stands half in the table.
            drawn.append((x, y, geometry["width"], geometry["height"],
                          scale[2] / 2))
    return drawn


# A point on a box's edge is in it, whatever the rounding.
EDGE_M = 1e-9


def _covers(blocks, x, y) -> bool:
    return any(abs(x - bx) <= w / 2 + EDGE_M and abs(y - by) <= d / 2 + EDGE_M
               for bx, by, w, d, _ in blocks)


def test_the_likelihood_covers_the_screen_then_gathers_on_the_target(
        replay_run):
    messages, record = replay_run["messages"], replay_run["record"]
    tracks = animation_tracks(messages)
    screen = load_scenario(replay_run["scenario"]).blinder
    first_contact_s = record["contacts"][0]["t_s"]
    # Before any contact the target may be anywhere under the screen:
    # every point of its footprint is under a drawn column.
    before = _drawn_blocks(messages, tracks,
                           round((first_contact_s - 2.0) * REPLAY_FPS))
    xs = np.linspace(*screen.x_range, 15)[1:-1]
    ys = np.linspace(*screen.y_range, 9)[1:-1]
    assert all(_covers(before, x, y) for x in xs for y in ys)
    # A second after the first contact the map has gathered where the
    # target truly was: a few columns, the tallest within its radius and
    # a column of its true place.
    after = _drawn_blocks(messages, tracks,
                          round((first_contact_s + 1.0) * REPLAY_FPS))
    area = sum(w * d for _, _, w, d, _ in after)
    screen_area = np.ptp(screen.x_range) * np.ptp(screen.y_range)
    assert area < 0.05 * screen_area
    x, y, *_ = max(after, key=lambda b: b[4])
    initial = record["target"]["initial_W"]
    assert np.hypot(x - initial[0], y - initial[1]) < 0.03 + 0.02


def test_the_screen_is_drawn_see_through(replay_run):
    opacities = [m["value"] for m in replay_run["messages"]
                 if m["type"] == "set_property" and m["path"] == SCREEN_PATH
                 and m["property"] == "modulated_opacity"]
    assert opacities[-1] == SCREEN_OPACITY


# Every http(s) URL in the page is in Meshcat's own code and inert
# offline: the WebXR button's link, the WebXR controller models (fetched
# only when a VR controller connects), the XHTML namespace, and two in
# comments or console messages.
INERT_URLS = {
    "https://immersiveweb.dev/",
    "https://cdn.jsdelivr.net/npm/@webxr-input-profiles/assets@1.0/dist/"
    "profiles",
    "http://www.w3.org/1999/xhtml",
    "https://developer.mozilla.org/en-US/docs/Web/Security/Secure_Contexts",
    "https://beej.us/blog/data/javascript-gamepad/",
}


def test_the_page_names_no_script_or_asset_on_the_network(replay_run):
    html = replay_run["html"]
    urls = set(re.findall(r"https?://[^\s\"'`)<>\\]*", html))
    assert urls == INERT_URLS
    # No element loads anything: no script, stylesheet, image or frame
    # with a source, and every fetch is of the page's own data: URLs.
    assert not re.findall(
        r"<(?:script|link|img|iframe)\b[^>]*\b(?:src|href)\s*=", html)
    # (Meshcat's messages, and a WebAssembly decoder of its own.)
    schemes = re.findall(r'fetch\("([a-z]+):', html)
    assert schemes and set(schemes) == {"data"}


def test_the_replay_does_not_change_the_episode(replay_run):
    plain = run_episode(load_scenario(replay_run["scenario"])).record
    replayed = dict(replay_run["record"])
    plain = json.loads(json.dumps(plain))
    for record in (plain, replayed):
        record.pop("wall_time_s")
    assert replayed == plain
