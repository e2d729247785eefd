"""A whole episode with the heavy cloud and a target near the screen's
edge: the planner weighs a strike against a pull, strikes, and the record's
action_log holds the strike with its felt impulse and the memory's recall,
and the target comes out (against ground truth)."""

import numpy as np

from tbas_drake.experiments.episode import run_episode
from tbas_drake.experiments.scenario import load_scenario
from tbas_drake.world.tools import load_tool

# 4 cm from under the screen's near edge (y 0.55).
TARGET_W = (0.1, 0.59)


def test_the_cloud_strikes_a_target_near_the_screens_edge():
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
    strike = strikes[-1]
    assert len(strike["face_G"]) == 2 and len(strike["face_G"][0]) == 2
    # The choice weighed the strike against a pull, and took the likelier
    # per second.
    options = strike["expected"]["options"]
    assert {o["kind"] for o in options} >= {"strike"}
    rates = {o["kind"]: o["probability"] / o["duration_s"] for o in options}
    assert rates["strike"] == max(rates.values())
    # The memory felt the blow and saw where it left the target.
    assert strike["contacts"] >= 1 and strike["impulse_Ns"] > 0.05
    assert strike["predicted_displacement_m"] > 0.0
    assert strike["predicted_sigma_m"] > 0.0
    assert strike["observed_displacement_m"] is not None
