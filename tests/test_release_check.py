"""The release check checks: the swap episode of test_rack_swap with a
gripper whose first opening jams (GripperConfig.stuck_opens 1). The check
swing finds the T still in the hand, the robot closes on it again, puts
it down again (the fingers open this time), and goes on as in the
working-hand episode. The oracles are the gripper's ground truth and the
tool files' masses."""

from grasp_checks import swap_scenario
import pytest

from tbas_drake.experiments.episode import run_episode
from tbas_drake.world.tools import load_tool

# The check's estimate of what the hand holds, against the true mass:
# the identification's own targets are 1 % (issue 34); 2 % here.
HELD_MASS_RTOL = 0.02
BARE_HAND_KG = 0.1  # models/arm.sdf's hand
RELEASE_MASS_ERROR = 0.02  # test_rack_swap's bound on an empty hand


@pytest.fixture(scope="module")
def jammed_episode():
    scenario = swap_scenario(time_limit_s=150.0, stuck_opens=1)
    return run_episode(scenario, tool=None, empty_hand=True,
                       frame_rate_hz=0.0)


def test_a_release_that_failed_is_found_and_the_tool_kept(jammed_episode):
    record = jammed_episode.record
    first, second = record["release_checks"]
    assert first["released"] is False
    assert first["held_mass_kg"] == pytest.approx(
        load_tool("T").mass_kg, rel=HELD_MASS_RTOL)
    events = [e["event"] for e in record["events"]]
    assert any("did not let go" in e for e in events)
    # The second opening works: the hand is bare at its check, as in the
    # working hand's episode.
    assert second["released"] is True
    assert abs(second["held_mass_kg"]) / BARE_HAND_KG < RELEASE_MASS_ERROR


def test_after_the_jam_it_takes_the_branch_and_retrieves(jammed_episode):
    record = jammed_episode.record
    assert record["outcome"] == "retrieved", record.get("message")
    # The T, the T closed on again, the branch.
    objects = [grasp["object"] for grasp in record["tools"]]
    assert len(objects) == 3 and objects[0] == objects[1]
    assert "branch" in objects[-1]
    world = jammed_episode.handles.world
    context = world.plant.GetMyContextFromRoot(
        jammed_episode.simulator.get_context())
    name = world.gripper.held(context)
    assert name is not None and "branch" in name
