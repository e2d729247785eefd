"""A whole episode with the heavy cloud: the planner weighs a strike
against a pull, strikes, and the record's action_log holds the strike with
its felt impulse and the memory's recall, and the target comes out
(against ground truth)."""

import numpy as np

from tbas_drake.experiments.episode import run_episode
from tbas_drake.experiments.scenario import load_scenario
from tbas_drake.world.tools import load_tool

# Near the screen's left edge, 2 cm further in than the screen's edge in
# the camera's view reaches (at (-0.33, 0.60) the robot sees the target
# after the sweep's touch and pulls it), and beyond the bare hand's reach
# (0.70 m from the base).
TARGET_W = (-0.33, 0.62)


def test_the_cloud_strikes_a_target_out_from_under_the_screen():
    scenario = load_scenario()
    scenario.target.position_W = list(TARGET_W)
    scenario.time_limit_s = 60.0
    result = run_episode(scenario, tool=load_tool("cloud"), frame_rate_hz=0.0)
    record = result.record
    assert record["outcome"] == "retrieved", record["events"]
    x, y = record["target"]["final_W"]
    assert y < scenario.blinder.y_range[0] and np.hypot(x, y) <= 0.65
    strikes = [a for a in record["action_log"] if a["kind"] == "strike"]
    assert strikes, [a["kind"] for a in record["action_log"]]
    assert record["action_log"][-1]["kind"] == "strike"
    strike = strikes[0]
    assert len(strike["face_G"]) == 2 and len(strike["face_G"][0]) == 2
    # The choice weighed the strike against a pull, and took the likelier
    # per second.
    options = strike["expected"]["options"]
    assert {o["kind"] for o in options} == {"strike", "retrieve"}
    rates = {o["kind"]: o["probability"] / o["duration_s"] for o in options}
    assert rates["strike"] == max(rates.values())
    # The memory felt the blow as one contact and recalled its slide.
    assert strike["contacts"] == 1 and strike["impulse_Ns"] > 0.05
    assert strike["predicted_displacement_m"] > 0.05
    assert strike["predicted_sigma_m"] > 0.0
    # Drake's ContactResults (the monitor's): the felt contact was the
    # tool on the target, where the robot said.
    assert record["contact_scoring"]["false_contacts"] == 0
    assert record["contact_scoring"]["missed_contacts"] == 0
    assert record["target_tipped"] is False
