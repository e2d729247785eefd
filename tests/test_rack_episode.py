"""A whole episode with the paper's four tools lying on the table and the
hand empty: the robot scores each outline it sees, takes the best (one it
cannot carry out from between the others it lets go, and takes the next
best), learns it (polygon and inertia, against the object in the frame it
was grasped at), and brings the target out; the objects it did not use
stay where they lay (all against ground truth)."""

import math

from grasp_checks import assert_learned_where_held
import numpy as np
import pytest

from tbas_drake.experiments.cli import rack_for
from tbas_drake.experiments.episode import run_episode
from tbas_drake.experiments.grasps import planar_pose
from tbas_drake.experiments.scenario import load_scenario, validate_scenario
from tbas_drake.experiments.scoring.outcome import target_retrieved
from tbas_drake.world.tools import load_tool

PAPER_TOOLS = ["T", "F", "branch", "cloud"]
# The objects not taken may shift by this much at most (the feet's contact
# settling is micrometres).
STILL_M = 0.005


@pytest.fixture(scope="module")
def rack_episode():
    scenario = load_scenario()
    scenario.tool = None
    scenario.rack = rack_for(scenario, PAPER_TOOLS)
    scenario.time_limit_s = 60.0
    validate_scenario(scenario, "test")
    return scenario, run_episode(scenario, tool=None, empty_hand=True,
                                 frame_rate_hz=0.0)


def _true_centre(scenario, name):
    entry = next(item for item in scenario.rack if item.tool == name)
    tool = load_tool(entry.tool)
    x, y, theta = entry.pose_W
    c, s = math.cos(theta), math.sin(theta)
    centroid = np.array(tool.shape_G.centroid.coords[0])
    return np.array([x, y]) + np.array([[c, -s], [s, c]]) @ centroid


def test_the_robot_takes_the_best_scored_object_and_retrieves(rack_episode):
    scenario, result = rack_episode
    record = result.record
    assert record["outcome"] == "retrieved", record["events"]
    blinder = scenario.blinder
    assert target_retrieved(record["target"]["final_W"], blinder.x_range,
                            blinder.y_range)
    # Any object it could not carry out it let go (then took the next).
    *let_go, used = record["tools"]
    assert all(g["t_release_s"] is not None for g in let_go)
    assert used["t_release_s"] is None
    tried = []
    for grasp in record["tools"]:
        choice = grasp["choice"]
        seen = choice["objects"]
        assert len(seen) == len(PAPER_TOOLS)
        best = max(seen[k]["score"] for k in range(len(seen))
                   if k not in tried)
        assert seen[choice["chosen"]]["score"] == best
        tried.append(choice["chosen"])
        # What the hand closed on (ground truth) is the object it chose:
        # the grasped tool's true centroid is the chosen outline's centre.
        assert np.linalg.norm(
            np.asarray(seen[choice["chosen"]]["center_W"])
            - _true_centre(scenario, grasp["object"])) < 0.02
    # It learned the one it used, in the frame it held it at.
    assert_learned_where_held(used, used["object"])
    assert record["contact_scoring"]["false_contacts"] == 0
    assert record["contact_scoring"]["missed_contacts"] == 0
    assert record["release_checks"] == []


def test_the_objects_not_taken_lie_where_they_lay(rack_episode):
    scenario, result = rack_episode
    used = result.record["tools"][-1]
    world = result.handles.world
    plant = world.plant
    context = plant.GetMyContextFromRoot(result.simulator.get_context())
    for item, entry in zip(world.rack, scenario.rack):
        if item.name == used["object"]:
            continue  # (one let go lies where it lay)
        x, y, _ = planar_pose(plant.EvalBodyPoseInWorld(context, item.body))
        assert math.hypot(x - entry.pose_W[0], y - entry.pose_W[1]) < (
            STILL_M), item.name
