"""A whole episode that swaps tools once: the hand starts with the T (a rack
object, held from the start), the branch lies on the table and the target
lies beyond the T's pull reach. The robot learns the T, looks at the
table, predicts the branch does better, puts the T down at a free place,
checks with a bare swing that its hand is empty, takes the branch, learns
it and brings the target out. Each step is checked against ground truth:
the plant's poses, the gripper's state, the tools' files."""

import math

from grasp_checks import (
    assert_brought_out,
    assert_learned_where_held,
    swap_scenario,
)
import numpy as np
from pydrake.math import RigidTransform
import pytest
from shapely.geometry import Polygon, box

from tbas_drake.core.arm_model import WORKING_PLANE_Z
from tbas_drake.experiments.episode import run_episode, swing_tracking_rms
from tbas_drake.experiments.scenario import load_scenario
from tbas_drake.world.rack import outline_W
from tbas_drake.world.scenario import TABLE_X_RANGE, TABLE_Y_RANGE
from tbas_drake.world.tools import load_tool

# The bound on the bare hand's estimate after a release: 2 % of
# the hand's mass.
RELEASE_MASS_ERROR = 0.02
# Where the body schema had not reverted, the controller would carry the
# T's load on an empty hand: as far off as the swing with the T in the
# hand and the bare model was (the first swing, before assimilation),
# 16 mrad rms on joint 3; a reverted schema tracks this many times better
# at least.
UNMODELLED_LOAD_FACTOR = 3.0
# The check swing against a bare-armed identify swing, per joint: both are
# the same swing on the same model (measured equal to the microradian).
BARE_TRACKING_RTOL = 0.05


@pytest.fixture(scope="module")
def swap_episode():
    scenario = swap_scenario(time_limit_s=90.0)
    return scenario, run_episode(scenario, tool=None, empty_hand=True,
                                 frame_rate_hz=0.0)


def _body_pose(result, name) -> RigidTransform:
    world = result.handles.world
    item = next(o for o in world.rack if o.name == name)
    context = world.plant.GetMyContextFromRoot(result.simulator.get_context())
    return world.plant.EvalBodyPoseInWorld(context, item.body)


def test_it_puts_the_t_down_takes_the_branch_and_retrieves(swap_episode):
    scenario, result = swap_episode
    record = result.record
    assert_brought_out(scenario, record)
    first, second = record["tools"]
    assert (first["object"], second["object"]) == ("T", "branch")
    # The T was handed (no choice took it), held at its file's G.
    assert first["t_grasp_s"] == 0.0
    assert first["choice"]["chosen"] is None
    np.testing.assert_allclose(first["grasp_G"], [0.0, 0.0, 0.0], atol=1e-3)
    assert first["t_release_s"] < second["t_grasp_s"]
    # Both learned against the object in the frame it was held at.
    for grasp in (first, second):
        assert_learned_where_held(grasp, grasp["object"])
    # The swap's choice took the object the hand then closed on: the
    # branch's true outline holds the chosen outline's centre.
    choice = second["choice"]
    chosen = choice["objects"][choice["chosen"]]
    branch = next(e for e in scenario.rack if e.tool == "branch")
    assert outline_W(load_tool("branch"), branch.pose_W).buffer(0.01).contains(
        Polygon(chosen["outline_W"]).centroid)


def test_the_t_stands_where_it_was_put_down_out_of_the_way(swap_episode):
    scenario, result = swap_episode
    X_WO = _body_pose(result, "T")
    # On its feet in the working plane, flat.
    assert X_WO.translation()[2] == pytest.approx(WORKING_PLANE_Z, abs=1e-3)
    assert X_WO.rotation().col(2)[2] > math.cos(math.radians(1.0))
    x, y, _ = X_WO.translation()
    theta = math.atan2(X_WO.rotation().matrix()[1, 0],
                       X_WO.rotation().matrix()[0, 0])
    lying = outline_W(load_tool("T"), [x, y, theta])
    (x0, x1), (y0, y1) = scenario.blinder.x_range, scenario.blinder.y_range
    assert not lying.intersects(box(x0, y0, x1, y1))
    assert box(TABLE_X_RANGE[0], TABLE_Y_RANGE[0], TABLE_X_RANGE[1],
               TABLE_Y_RANGE[1]).contains(lying)
    branch = next(e for e in scenario.rack if e.tool == "branch")
    assert not lying.intersects(outline_W(load_tool("branch"), branch.pose_W))
    # Where the robot said it put it down (its learned outline's centre)
    # is where the true T lies, to within a camera pixel or two.
    said = next(e["event"] for e in result.record["events"]
                if e["event"].startswith("put it down at"))
    px, py = (float(v) for v in said.split("(")[1].rstrip(")").split(","))
    assert math.hypot(px - lying.centroid.x, py - lying.centroid.y) < 0.025


def test_after_the_release_the_hand_is_bare_again(swap_episode):
    scenario, result = swap_episode
    (check,) = result.record["release_checks"]
    first, second = result.record["tools"]
    assert first["t_release_s"] < check["swing_start_s"]
    assert check["swing_end_s"] < second["t_grasp_s"]
    assert check["release_mass_error"] < RELEASE_MASS_ERROR
    # The controller's model is the bare arm's again: the check swing
    # tracks far better than the swing that carried the T on the bare
    # model (the same swing, the same measure).
    check_rms = np.asarray(check["tracking_rms_rad"])
    held_rms = np.asarray(swing_tracking_rms(
        result.handles, result.log, result.handles.swing))
    assert held_rms.max() > UNMODELLED_LOAD_FACTOR * check_rms.max(), (
        held_rms, check_rms)


def test_the_check_swing_tracks_as_a_bare_armed_swing(swap_episode):
    """After the release the controller's tracking is the bare arm's:
    the oracle is a separate identify episode with the hand empty from the
    start, its swing measured the same way."""
    _, result = swap_episode
    (check,) = result.record["release_checks"]
    bare_scenario = load_scenario()
    bare_scenario.tool = None
    bare = run_episode(bare_scenario, empty_hand=True, mode="identify",
                       frame_rate_hz=0.0)
    bare_rms = swing_tracking_rms(bare.handles, bare.log, bare.handles.swing)
    np.testing.assert_allclose(check["tracking_rms_rad"], bare_rms,
                               rtol=BARE_TRACKING_RTOL)
