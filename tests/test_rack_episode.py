"""A whole episode with the hand empty beside three objects on the table:
the robot scores each outline it sees and takes the best. Here that is a
tool the code has never seen, lying beside a poor object and the T: it is
taken, learned and used to bring the target out, and the objects not
taken stay where they lay. (The paper's four tools on the table are
benchmarks/tool_choice.py's; the swap is tests/test_rack_swap.py's.)
Before any contact the choice weighs the whole screen: the new rake
reaches more of it than the T (by its file, 0.94 m against the
T's 0.88 m). The disc (a poor tool: nothing of it gets behind a target)
scores 0 and is never taken. Checked against ground truth: the tools'
files, the plant's poses."""

import math

from grasp_checks import assert_brought_out, assert_learned_where_held
import numpy as np
import pytest
from shapely.geometry import Point, Polygon

from tbas_drake.experiments.cli import rack_for
from tbas_drake.experiments.episode import run_episode
from tbas_drake.experiments.grasps import planar_pose
from tbas_drake.experiments.scenario import load_scenario, validate_scenario
from tbas_drake.world.rack import outline_W
from tbas_drake.world.tools import load_tool

# A rake longer than the T: a 36 cm handle, a 20 cm cross piece at its end
# (its pull reach, by tool_choice on its file's outline at its G: 0.94 m).
RAKE_YAML = """\
name: rake
color: [0.10, 0.80, 0.80]
thickness: 0.02
mass: 0.20
parts:
  - [[0.00, -0.012], [0.36, -0.012], [0.36, 0.012], [0.00, 0.012]]
  - [[0.33, -0.10], [0.36, -0.10], [0.36, 0.10], [0.33, 0.10]]
"""
DISC_RADIUS_M = 0.045
# The objects not taken may shift by this much at most (their feet's
# contact settling is micrometres).
STILL_M = 0.005


def _disc_yaml() -> str:
    # shapely's buffer rings run clockwise; a tool file's counter-clockwise.
    ring = np.asarray(Point(DISC_RADIUS_M, 0.0).buffer(
        DISC_RADIUS_M, 4).exterior.coords)[:-1][::-1]
    points = ", ".join(f"[{x:.5f}, {y:.5f}]" for x, y in ring)
    return ("name: disc\ncolor: [0.95, 0.45, 0.70]\nthickness: 0.02\n"
            f"mass: 0.15\nparts:\n  - [{points}]\n")


@pytest.fixture(scope="module")
def unseen_tool_episode(tmp_path_factory):
    folder = tmp_path_factory.mktemp("tools")
    rake, disc = folder / "rake.yaml", folder / "disc.yaml"
    rake.write_text(RAKE_YAML)
    disc.write_text(_disc_yaml())
    scenario = load_scenario()
    scenario.tool = None
    scenario.rack = rack_for(scenario, [str(disc), str(rake), "T"])
    scenario.time_limit_s = 75.0
    validate_scenario(scenario, "test")
    return scenario, run_episode(scenario, tool=None, empty_hand=True,
                                 frame_rate_hz=0.0)


def _lying(scenario, name):
    entry = next(e for e in scenario.rack if load_tool(e.tool).name == name)
    return outline_W(load_tool(entry.tool), entry.pose_W)


def test_the_new_rake_is_taken_learned_and_brings_the_target_out(
        unseen_tool_episode):
    scenario, result = unseen_tool_episode
    record = result.record
    assert_brought_out(scenario, record)
    (grasp,) = record["tools"]
    assert grasp["object"] == "rake"
    choice = grasp["choice"]
    chosen = choice["objects"][choice["chosen"]]
    assert chosen["score"] == max(o["score"] for o in choice["objects"])
    t_seen = next(o for o in choice["objects"] if _lying(scenario, "T")
                  .buffer(0.01).contains(Polygon(o["outline_W"]).centroid))
    assert chosen["pull_reach_m"] > t_seen["pull_reach_m"]
    assert _lying(scenario, "rake").buffer(0.01).contains(
        Polygon(chosen["outline_W"]).centroid)
    rake = next(e.tool for e in scenario.rack if e.tool.endswith("rake.yaml"))
    assert_learned_where_held(grasp, rake)
    assert record["release_checks"] == []


def test_the_disc_scores_nothing(unseen_tool_episode):
    scenario, result = unseen_tool_episode
    choice = result.record["tools"][0]["choice"]
    disc = _lying(scenario, "disc")
    (seen,) = [o for o in choice["objects"]
               if disc.buffer(0.01).contains(Polygon(o["outline_W"]).centroid)]
    assert seen["score"] == 0.0 and seen["pull_reach_m"] == 0.0
    assert len(choice["objects"]) == 3


def test_the_objects_not_taken_lie_where_they_lay(unseen_tool_episode):
    scenario, result = unseen_tool_episode
    world = result.handles.world
    plant = world.plant
    context = plant.GetMyContextFromRoot(result.simulator.get_context())
    for item, entry in zip(world.rack, scenario.rack):
        if item.name == "rake":
            continue
        x, y, _ = planar_pose(plant.EvalBodyPoseInWorld(context, item.body))
        assert math.hypot(x - entry.pose_W[0], y - entry.pose_W[1]) < (
            STILL_M), item.name
