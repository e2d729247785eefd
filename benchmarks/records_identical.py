"""Same seeds, same records: runs a fixed set of episodes with the code in
this checkout, or compares two sets of records key by key.

    python benchmarks/records_identical.py run DIR [--workers 2]
    python benchmarks/records_identical.py compare BEFORE AFTER

`run` writes one record per case under DIR: `tbas run` episodes of every
built-in tool at targets inside and beyond reach, the baseline, no target,
`tbas identify` and a short `tbas learn`. `compare` reads every *.json
below BEFORE and the file of the same name below AFTER (so it compares the
episodes of two `tbas evaluate --out` directories too) and reports any
value that differs, wall-clock and provenance fields excepted. Numbers
must agree to the bit. The last line is one JSON object: `identical`,
`records`, `differing`.
"""

import argparse
from concurrent.futures import ProcessPoolExecutor
import json
from pathlib import Path
import subprocess
import sys

# What the clock, the host or the checkout decide, not the code's physics.
VOLATILE = {"wall_time_s", "worker", "date", "machine", "throughput",
            "created_utc", "code_version", "wall_s", "episodes_per_minute"}

RUN = ["run", "--no-video", "--quiet"]
CASES = {
    "T_default": RUN,
    "T_no_target": [*RUN, "--no-target"],
    "T_baseline": [*RUN, "--baseline"],
    "T_beyond_reach": [*RUN, "--target", "0.02", "0.89"],
    "F_far": [*RUN, "--tool", "F", "--target", "0.02", "0.89"],
    "branch_left": [*RUN, "--tool", "branch", "--target", "-0.2", "0.7"],
    "cloud_right": [*RUN, "--tool", "cloud", "--target", "0.25", "0.8",
                    "--seed", "1"],
    "F_identify": ["identify", "--tool", "F", "--quiet"],
    "T_learn": ["learn", "--tool", "T", "--pokes", "4", "--quiet"],
}


def _cli_module() -> str:
    # Before the subpackages (issue 18) the command lived at tbas_drake.cli.
    import tbas_drake
    package = Path(next(iter(tbas_drake.__path__)))
    if (package / "experiments").is_dir():
        return "tbas_drake.experiments.cli"
    return "tbas_drake.cli"


def _run_case(item) -> str:
    name, args, out = item
    target = out / "memory.json" if args[0] == "learn" else out
    command = [sys.executable, "-m", _cli_module(), *args,
               "--out", str(target)]
    result = subprocess.run(command, capture_output=True, text=True)
    if result.returncode != 0:
        raise SystemExit(f"{name}: exit {result.returncode}: "
                         f"{result.stderr.strip()[-300:]}")
    return name


def _differences(a, b, where=""):
    if isinstance(a, dict) and isinstance(b, dict):
        for key in sorted(set(a) | set(b)):
            if key in VOLATILE:
                continue
            if key not in a or key not in b:
                side = 'after' if key in b else 'before'
                yield f"{where}{key}: only {side}"
            else:
                yield from _differences(a[key], b[key], f"{where}{key}.")
    elif isinstance(a, list) and isinstance(b, list):
        if len(a) != len(b):
            yield f"{where[:-1]}: {len(a)} items before, {len(b)} after"
        for i, (x, y) in enumerate(zip(a, b)):
            yield from _differences(x, y, f"{where}{i}.")
    elif a != b and not (a != a and b != b):  # NaN equals NaN here
        yield f"{where[:-1]}: {a!r} before, {b!r} after"


def compare(before: Path, after: Path) -> int:
    names = sorted(p.relative_to(before) for p in before.rglob("*.json"))
    differing = []
    for name in names:
        other = after / name
        if not other.exists():
            print(f"{name}: missing after")
            differing.append(str(name))
            continue
        found = list(_differences(json.loads((before / name).read_text()),
                                  json.loads(other.read_text())))
        if found:
            differing.append(str(name))
            print(f"{name}: {len(found)} differences, first: {found[0]}")
    identical = bool(names) and not differing
    print(json.dumps({"identical": identical, "records": len(names),
                      "differing": differing}))
    return 0 if identical else 1


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    commands = parser.add_subparsers(dest="command", required=True)
    run = commands.add_parser("run")
    run.add_argument("out")
    run.add_argument("--workers", type=int, default=2)
    both = commands.add_parser("compare")
    both.add_argument("before")
    both.add_argument("after")
    args = parser.parse_args()
    if args.command == "compare":
        return compare(Path(args.before), Path(args.after))
    with ProcessPoolExecutor(args.workers) as pool:
        for name in pool.map(_run_case, [
                (name, case, Path(args.out) / name)
                for name, case in CASES.items()]):
            print(f"{name}: done", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
