"""A whole episode with the heavy cloud: the planner weighs a chain of
strikes against a pull, strikes, and the record's action_log holds the
strikes with their felt impulses and the memory's recall, and the target
comes out (against ground truth)."""

import numpy as np

from tbas_drake.experiments.episode import run_episode
from tbas_drake.experiments.scenario import load_scenario
from tbas_drake.world.tools import load_tool

# 0.22 m from clear of the screen and the bare hand's reach along the
# line to the base: more than one of the cloud's strikes slides it.
TARGET_W = (-0.214, 0.691)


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
    assert len(strikes) >= 2, [a["kind"] for a in record["action_log"]]
    assert record["action_log"][-1]["kind"] == "strike"
    strike = strikes[0]
    # The first was chosen as the first of a chain: alone, it could not
    # clear the screen.
    assert strike["expected"]["strikes"] >= 2
    assert len(strike["face_G"]) == 2 and len(strike["face_G"][0]) == 2
    # The choice weighed the strike against a pull, and took the likelier
    # per second.
    options = strike["expected"]["options"]
    assert {o["kind"] for o in options} == {"strike", "retrieve"}
    rates = {o["kind"]: o["probability"] / o["duration_s"] for o in options}
    assert rates["strike"] == max(rates.values())
    # The memory felt the blow and saw where it left the target.
    assert strike["contacts"] >= 1 and strike["impulse_Ns"] > 0.05
    assert strike["predicted_displacement_m"] > 0.0
    assert strike["predicted_sigma_m"] > 0.0
    # Where the robot found the target after the first strike is where the
    # memory said the felt impulse would take it (within 3 σ).
    observed = strike["observed_displacement_m"]
    assert observed is not None
    assert abs(observed - strike["predicted_displacement_m"]) <= (
        3.0 * strike["predicted_sigma_m"])
