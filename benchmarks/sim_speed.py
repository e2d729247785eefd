"""Real-time factor of the swing episode, with the camera rendering at its
frame rate and with no camera frames taken at all.

    .venv/bin/python benchmarks/sim_speed.py [--repeats N]
"""

import argparse
import json
import statistics

from tbas_drake.episode import run_episode
from tbas_drake.scenario import load_scenario


def measure(frame_rate_hz: float, repeats: int) -> dict:
    factors = []
    for seed in range(repeats):
        scenario = load_scenario()
        scenario.seed = seed
        result = run_episode(scenario, frame_rate_hz=frame_rate_hz)
        record = result.record
        factors.append(record["sim_time_s"] / record["wall_time_s"])
    return {"frame_rate_hz": frame_rate_hz,
            "real_time_factor_median": statistics.median(factors),
            "runs": repeats}


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    camera_rate = load_scenario().camera.fps
    on = measure(camera_rate, args.repeats)
    off = measure(0.0, args.repeats)
    print(f"swing episode, tool T, {args.repeats} runs each")
    print(f"  camera on  ({camera_rate:.0f} Hz): real-time factor "
          f"{on['real_time_factor_median']:.2f}")
    print(f"  camera off:          real-time factor "
          f"{off['real_time_factor_median']:.2f}")
    print(json.dumps({"camera_on_rtf": on["real_time_factor_median"],
                      "camera_off_rtf": off["real_time_factor_median"]}))


if __name__ == "__main__":
    main()
