"""What each Python LeafSystem costs in a full default episode.

    .venv/bin/python benchmarks/system_costs.py [--tool T] [--scenario F]
        [--json PATH]

Before the diagram is built, LeafSystem's Declare*Event and
Declare*OutputPort are wrapped (in this process only) so that every bound
method a Python system hands Drake as a callback (an update, a publish, an
output calc) is timed with time.process_time. The table gives, per system
and callback, the number of calls, the CPU µs per call and the total CPU
seconds: "self" excludes the nested callbacks of other Python systems
(e.g. the ContactLineSolver's update evaluating the TactileSkin's output),
"incl." includes them. C++ work a callback triggers by evaluating an input
port (the plant's contact results, the camera's rendering) counts in its
own self time. Drake's copies of abstract state around unrestricted
updates (each state's __deepcopy__, twice per update) run outside the
callbacks and are not in the table. The last lines give the episode's
wall, CPU and simulated time and its outcome.

The timer adds about a microsecond per call; compare figures taken with
this script only with each other.
"""

import argparse
import collections
import functools
import inspect
import json
from pathlib import Path
import sys
import time

from pydrake.systems.framework import LeafSystem

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from tbas_drake.experiments.episode import run_episode  # noqa: E402
from tbas_drake.experiments.scenario import load_scenario  # noqa: E402
from tbas_drake.world.tools import load_tool  # noqa: E402

_DECLARATIONS = (
    "DeclareAbstractOutputPort",
    "DeclareVectorOutputPort",
    "DeclarePeriodicUnrestrictedUpdateEvent",
    "DeclarePeriodicDiscreteUpdateEvent",
    "DeclarePeriodicPublishEvent",
    "DeclarePerStepUnrestrictedUpdateEvent",
    "DeclarePerStepDiscreteUpdateEvent",
    "DeclarePerStepPublishEvent",
    "DeclareInitializationUnrestrictedUpdateEvent",
    "DeclareInitializationDiscreteUpdateEvent",
    "DeclareInitializationPublishEvent",
    "DeclareForcedPublishEvent",
    "DeclareForcedDiscreteUpdateEvent",
    "DeclareForcedUnrestrictedUpdateEvent",
)


class CallbackTimer:
    """Per-callback call counts and CPU times (self and inclusive)."""

    def __init__(self):
        self.calls = collections.Counter()
        self.self_s = collections.Counter()
        self.inclusive_s = collections.Counter()
        self._child_s = [0.0]  # stack of nested callbacks' time
        self._saved = {}

    def wrap(self, method):
        key = method.__qualname__
        clock = time.process_time

        @functools.wraps(method)
        def timed(*args, **kwargs):
            self._child_s.append(0.0)
            start = clock()
            try:
                return method(*args, **kwargs)
            finally:
                elapsed = clock() - start
                children = self._child_s.pop()
                self._child_s[-1] += elapsed
                self.calls[key] += 1
                self.inclusive_s[key] += elapsed
                self.self_s[key] += elapsed - children

        return timed

    def install(self):
        """Wraps LeafSystem's declarations so that they time callbacks."""
        for name in _DECLARATIONS:
            original = getattr(LeafSystem, name)
            self._saved[name] = original
            setattr(LeafSystem, name, self._declaration(original))

    def uninstall(self):
        for name, original in self._saved.items():
            setattr(LeafSystem, name, original)
        self._saved.clear()

    def _declaration(self, original):
        def declare(system, *args, **kwargs):
            args = [self._maybe_wrap(a) for a in args]
            kwargs = {k: self._maybe_wrap(v) for k, v in kwargs.items()}
            return original(system, *args, **kwargs)

        return declare

    def _maybe_wrap(self, value):
        # Bound methods are the systems' callbacks; lambdas (allocators)
        # and everything else pass through.
        if inspect.ismethod(value):
            return self.wrap(value)
        return value

    def rows(self):
        """(system, callback, calls, µs/call, self s, inclusive s), the
        most expensive first."""
        out = []
        for key, calls in self.calls.items():
            system, _, callback = key.rpartition(".")
            out.append(
                (
                    system,
                    callback,
                    calls,
                    1e6 * self.self_s[key] / calls,
                    self.self_s[key],
                    self.inclusive_s[key],
                )
            )
        return sorted(out, key=lambda r: -r[4])


def print_table(rows, systems_total_s):
    header = (
        f"{'system':<22} {'callback':<26} {'calls':>8} "
        f"{'µs/call':>9} {'self s':>8} {'incl. s':>8}"
    )
    print(header)
    print("-" * len(header))
    for system, callback, calls, per_call, self_s, inclusive_s in rows:
        print(
            f"{system:<22} {callback:<26} {calls:>8d} {per_call:>9.1f} "
            f"{self_s:>8.3f} {inclusive_s:>8.3f}"
        )
    print("-" * len(header))
    print(f"{'all Python callbacks':<49} {'':>17} {systems_total_s:>8.3f}")
    by_system = collections.defaultdict(float)
    for system, _, _, _, self_s, _ in rows:
        by_system[system] += self_s
    print()
    print(f"{'system (self CPU s)':<28} {'total':>8}")
    for system, total in sorted(by_system.items(), key=lambda kv: -kv[1]):
        print(f"{system:<28} {total:>8.3f}")


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--tool", default="T")
    parser.add_argument("--scenario", default=None,
                        help="a scenario file (default: the default's)")
    parser.add_argument(
        "--json", type=Path, default=None, help="also write the figures here"
    )
    args = parser.parse_args(argv)

    timer = CallbackTimer()
    timer.install()
    try:
        scenario = load_scenario(args.scenario)
        tool = load_tool(args.tool)
        cpu_start, wall_start = time.process_time(), time.perf_counter()
        result = run_episode(scenario, tool=tool)
        cpu_s = time.process_time() - cpu_start
        wall_s = time.perf_counter() - wall_start
    finally:
        timer.uninstall()
    record = result.record
    rows = timer.rows()
    systems_s = sum(r[4] for r in rows)
    print_table(rows, systems_s)
    sim_s = float(record["sim_time_s"])
    print()
    print(
        f"episode: tool {args.tool}, outcome {record.get('outcome')}, "
        f"actions {record.get('actions')}, sim {sim_s:.2f} s, "
        f"wall {wall_s:.2f} s, CPU {cpu_s:.2f} s "
        f"(Python callbacks {systems_s:.2f} s), "
        f"real-time factor {sim_s / wall_s:.2f}"
    )
    if args.json is not None:
        args.json.write_text(
            json.dumps(
                {
                    "tool": args.tool,
                    "outcome": record.get("outcome"),
                    "actions": record.get("actions"),
                    "sim_time_s": sim_s,
                    "wall_s": wall_s,
                    "cpu_s": cpu_s,
                    "callbacks": [
                        {
                            "system": s,
                            "callback": c,
                            "calls": n,
                            "us_per_call": u,
                            "self_cpu_s": a,
                            "inclusive_cpu_s": b,
                        }
                        for s, c, n, u, a, b in rows
                    ],
                },
                indent=1,
            )
        )


if __name__ == "__main__":
    main()
