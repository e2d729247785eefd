"""What `tbas run --replay` costs, and the README's picture of a replay.

    .venv/bin/python benchmarks/replay.py [--repeats 2] [--at 12.0]
        [--screenshot docs/results/replay.png] [--out out/bench_replay]

Runs the default episode with `tbas run --no-video` as a subprocess,
without and with --replay, alternately, `--repeats` times each, and prints
each run's wall time (the whole command, as a user waits for it) and the
process's CPU time, the simulation's own wall time (episode.json's
wall_time_s) and the size of replay.html. Then it opens the last
replay.html in headless Chromium (tbas_drake.experiments.replay_browser)
and saves the page `--at` seconds into its animation as the screenshot
(900 × 600). The last line is a JSON object of the medians.
"""

import argparse
import json
from pathlib import Path
import resource
import statistics
import subprocess
import sys
import time

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from tbas_drake.experiments.replay_browser import view_page  # noqa: E402

SCREENSHOT_SIZE = (900, 600)


def _children_cpu_s() -> float:
    usage = resource.getrusage(resource.RUSAGE_CHILDREN)
    return usage.ru_utime + usage.ru_stime


def run_once(out: Path, replay: bool) -> dict:
    """One `tbas run` of the default episode, timed."""
    command = [sys.executable, "-m", "tbas_drake.experiments.cli", "run",
               "--no-video", "--quiet", "--out", str(out)]
    if replay:
        command.append("--replay")
    cpu = _children_cpu_s()
    start = time.perf_counter()
    subprocess.run(command, check=True, cwd=ROOT)
    wall = time.perf_counter() - start
    record = json.loads((out / "episode.json").read_text())
    page = out / "replay.html"
    return {"replay": replay, "wall_s": wall,
            "cpu_s": _children_cpu_s() - cpu,
            "sim_wall_s": record["wall_time_s"],
            "sim_time_s": record["sim_time_s"],
            "html_bytes": page.stat().st_size if replay else None}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=2)
    parser.add_argument("--at", type=float, default=12.0,
                        help="seconds into the replay for the screenshot")
    parser.add_argument("--screenshot", default="docs/results/replay.png")
    parser.add_argument("--out", default="out/bench_replay")
    args = parser.parse_args(argv)
    runs = []
    for k in range(args.repeats):
        for replay in (False, True):
            out = ROOT / args.out / ("replay" if replay else "plain")
            runs.append(run_once(out, replay))
            r = runs[-1]
            print(f"{'--replay' if replay else 'plain   '} #{k}: "
                  f"{r['wall_s']:.1f} s wall, {r['cpu_s']:.1f} s CPU, "
                  f"simulation {r['sim_wall_s']:.1f} s wall for "
                  f"{r['sim_time_s']:.1f} s simulated"
                  + (f", replay.html {r['html_bytes'] / 1e6:.2f} MB"
                     if replay else ""), flush=True)
    shot = ROOT / args.screenshot
    view = view_page(ROOT / args.out / "replay" / "replay.html", shot,
                     size=SCREENSHOT_SIZE,
                     virtual_time_ms=int(args.at * 1000))
    print(f"screenshot {args.at:.1f} s into the replay: {shot} (the page "
          f"requested {len(view.page_requests)} URLs)")

    def median(key, replay):
        return statistics.median(r[key] for r in runs
                                 if r["replay"] == replay)

    summary = {f"{key}_{'replay' if replay else 'plain'}":
               round(median(key, replay), 2)
               for key in ("wall_s", "cpu_s", "sim_wall_s")
               for replay in (False, True)}
    summary["html_bytes"] = median("html_bytes", True)
    summary["wall_ratio"] = round(summary["wall_s_replay"]
                                  / summary["wall_s_plain"], 3)
    print(json.dumps(summary))
    return 0


if __name__ == "__main__":
    sys.exit(main())
