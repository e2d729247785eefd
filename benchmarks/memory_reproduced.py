"""Is the committed default memory what `tbas learn` makes at this code?

Runs `make memory`'s command (`tbas learn --tool T --pokes 24 --out
models/memory/default_memory.json`, read from the Makefile) with a temporary
file as --out, and compares its fit with models/memory/default_memory.json:
the gain a (s = a·|J|²) must agree within 5 %. A learning run that cannot
fit counts as a mismatch. After a change to the sensors, the contact solver,
the pokes or the physics, regenerate the memory with `make memory` and
commit it.

    .venv/bin/python benchmarks/memory_reproduced.py [--memory FILE]

Prints one line per memory and a JSON summary as the last line; exits 0 if
they match, 1 if not (or if `tbas learn` failed), 2 if the Makefile names no
such command.
"""

import argparse
import json
from pathlib import Path
import re
import shlex
import subprocess
import sys
import tempfile
import time

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
from tbas_drake.sensation.associative_memory import load_memory  # noqa: E402

DEFAULT_MEMORY = "models/memory/default_memory.json"
GAIN_TOLERANCE = 0.05  # relative


def make_memory_arguments(memory: str = DEFAULT_MEMORY) -> list[str]:
    """The arguments of `make memory`'s `tbas learn ... --out <memory>`
    line (the Makefile's), without its --out."""
    text = (ROOT / "Makefile").read_text()
    pattern = (r"^\s*\S*tbas learn (.*?)\s*--out\s+" + re.escape(memory)
               + r"\s*$")
    found = re.search(pattern, text, flags=re.MULTILINE)
    if found is None:
        raise LookupError(f"Makefile has no `tbas learn ... --out {memory}`")
    return ["learn", *shlex.split(found.group(1))]


def describe(name, memory) -> str:
    return (f"{name}: a = {memory.a_m_per_N2s2:.4f} m/(N·s)² from "
            f"{memory.num_pokes} pokes (R² {memory.r_squared:.3f}), tool "
            f"{memory.tool}, code {memory.code_version}")


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--memory", default=DEFAULT_MEMORY,
                   help="the committed memory (relative to the repository)")
    args = p.parse_args()
    try:
        learn = make_memory_arguments(args.memory)
    except LookupError as e:
        print(f"memory_reproduced: {e}", file=sys.stderr)
        return 2
    committed = load_memory(ROOT / args.memory)
    print(describe(f"committed {args.memory}", committed))
    with tempfile.TemporaryDirectory(prefix="memory_reproduced_") as tmp:
        out = Path(tmp) / "memory.json"
        command = [sys.executable, "-m", "tbas_drake.experiments.cli",
               *learn, "--quiet",
                   "--out", str(out)]
        print("running: tbas " + " ".join(learn + ["--out", str(out)]),
              flush=True)
        start = time.perf_counter()
        done = subprocess.run(command, cwd=ROOT, capture_output=True,
                              text=True)
        wall = time.perf_counter() - start
        summary = {"memory": args.memory, "command": ["tbas", *learn],
                   "a_committed": committed.a_m_per_N2s2,
                   "code_committed": committed.code_version,
                   "returncode": done.returncode, "wall_s": round(wall, 1),
                   "tolerance": GAIN_TOLERANCE}
        if done.returncode != 0 or not out.is_file():
            lines = done.stderr.strip().splitlines()
            summary.update(match=False,
                           error=lines[-1] if lines else "no memory written")
            print(f"tbas learn failed: {summary['error']}")
            print(json.dumps(summary))
            return 1
        fresh = load_memory(out)
    print(describe("now", fresh))
    relative = (fresh.a_m_per_N2s2 - committed.a_m_per_N2s2) / (
        committed.a_m_per_N2s2)
    match = abs(relative) <= GAIN_TOLERANCE
    summary.update(a_now=fresh.a_m_per_N2s2, relative_difference=relative,
                   num_pokes_committed=committed.num_pokes,
                   num_pokes_now=fresh.num_pokes, code_now=fresh.code_version,
                   match=match)
    print(f"gain {100 * relative:+.1f} % ({'within' if match else 'beyond'} "
          f"{100 * GAIN_TOLERANCE:.0f} %)"
          + ("" if match else "; regenerate it: make memory"))
    print(json.dumps(summary))
    return 0 if match else 1


if __name__ == "__main__":
    sys.exit(main())
