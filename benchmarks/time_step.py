"""Every fidelity figure at each plant step (1, 2, 2.5 and 5 ms): whether
the plant's step can be lengthened for speed.

The wrist sensor reports at 100 Hz, the mean of a whole number of plant
steps, so the scenario's validation refuses a 3 ms step (3.33 steps a
report): 2.5 ms (4 steps) stands in for it. The wrist noise is stated per
report, so every step here sees the same noise per report.

Per step, from the benchmarks that measure each figure:
- contact (contact.py: pokes against a post, scored against Drake's
  ContactResults): median and p90 of the per-poke error, true polygon at
  the default noise, pooled over `--noise-draws` draws of the wrist noise
  (one draw's p90 rests on its 4 worst pokes of 38, and moved by 1.28-1.83
  mm between draws at one step), each draw's p90, and the fraction of
  true-contact samples detected; the learned polygon's median and p90;
- memory (memory_physics.py): k_fit/theory, R² and the held-out median
  error, pushed at the centre of mass and at the tool plane;
- identification (inertia.py: the 5 s swing at the default noise, as the
  tests run it): relative errors of mass, COG and Izz, median and max over
  tools and seeds;
- implicit PD (implicit_pd.py): the bare hand's rms tracking per joint
  with SAP's implicit joint PD;
- the CPU seconds of each part (this process and its workers).

The rule, per step: the true polygon's contact median and p90 within 10 %
of 1 ms's (1 ms is always measured, as the reference); k_fit/theory within
2 % of 1 in both cases; the identification's largest errors within the
tests' targets (mass ≤ 1 %, COG ≤ 1 %, Izz ≤ 2 %, no run rejected). The
learned polygon's figures and the implicit PD's are printed, not judged.

    .venv/bin/python benchmarks/time_step.py [--steps 1 2 2.5 5] \\
        [--jobs 2] [--tools I T] [--max-faces 12] [--pokes 40] [--seeds 3]

Prints a line per part and step as it finishes, then the table and the
checks; the last line is one JSON object keyed by step ("1ms", ...).
"""

import argparse
import json
import math
from multiprocessing import Pool
from pathlib import Path
import sys
import time

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

import contact  # noqa: E402
import implicit_pd  # noqa: E402
import inertia  # noqa: E402
import memory_physics  # noqa: E402

from tbas_drake.experiments.scenario import (  # noqa: E402
    load_scenario,
    validate_scenario,
)
from tbas_drake.world.scenario import ScenarioError  # noqa: E402
from tbas_drake.world.tools import builtin_tool_names  # noqa: E402

STEPS_MS = (1.0, 2.0, 2.5, 5.0)
PARTS = ("contact", "memory", "identification", "implicit_pd")
CONTACT_TOLERANCE = 0.10  # of 1 ms's median and p90
K_FIT_TOLERANCE = 0.02  # of k_fit/theory = 1
ID_TARGETS = {"mass": 0.01, "com": 0.01, "izz": 0.02}
TRUE = "true σ=default"
LEARNED = "learned σ=default"
MEMORY_CASES = ("com", "tool_plane")


def _key(ms: float) -> str:
    return f"{ms:g}ms"


def _memory(args: tuple) -> dict:
    pokes, seed, time_step_s = args
    summary, _ = memory_physics.measure(pokes, seed, time_step_s)
    return summary


def _contact_part(steps_ms, args, log) -> dict:
    out = {}
    for ms in steps_ms:
        f = contact.contact_figures(
            args.tools,
            max_faces=args.max_faces,
            processes=args.jobs,
            time_step_s=ms / 1e3,
            noise_levels=("default",),
            learned=True,
            noise_draws=args.noise_draws,
            progress=False,
            log=lambda line: None,
        )
        true, learned = f[TRUE], f[LEARNED]
        draws_p90 = [d[TRUE]["p90_mm"] for d in f["draws"]]
        out[_key(ms)] = dict(
            pokes=true["pokes"],
            true_median_mm=true["median_mm"],
            true_p90_mm=true["p90_mm"],
            # One draw's p90 of each noise draw: its spread is the noise's.
            true_p90_mm_per_draw=draws_p90,
            true_detected=true["detected"],
            learned_median_mm=learned["median_mm"],
            learned_p90_mm=learned["p90_mm"],
            learned_detected=learned["detected"],
            cpu_s=f["cpu_s"],
        )
        log(f"contact {_key(ms)}: {true['pokes']} pokes, true median "
            f"{true['median_mm']:.2f} mm, p90 {true['p90_mm']:.2f} mm, "
            f"detected {true['detected']:.3f}; learned median "
            f"{learned['median_mm']:.2f} mm, p90 {learned['p90_mm']:.2f} "
            f"mm; {f['cpu_s']:.0f} s CPU")
    return out


def _memory_part(steps_ms, args, log) -> dict:
    work = [(args.pokes, args.memory_seed, ms / 1e3) for ms in steps_ms]
    with Pool(min(args.jobs, len(work))) as pool:
        summaries = pool.map(_memory, work, chunksize=1)
    out = {}
    for ms, summary in zip(steps_ms, summaries):
        figures = {}
        for case in MEMORY_CASES:
            r = summary[case]
            figures[case] = dict(
                k_fit_over_theory=r["k_fit_over_theory"],
                r_squared=r["r_squared"],
                held_out_median_error_mm=1e3 * r["held_out_median_error_m"],
            )
        figures["cpu_s"] = summary["cpu_s"]
        out[_key(ms)] = figures
        log(f"memory {_key(ms)}: " + "; ".join(
            f"{case} k_fit/theory {figures[case]['k_fit_over_theory']:.4f}"
            f" R² {figures[case]['r_squared']:.4f}"
            for case in MEMORY_CASES) + f"; {summary['cpu_s']:.0f} s CPU")
    return out


def _identification_part(steps_ms, args, log) -> dict:
    out = {}
    for ms in steps_ms:
        f = inertia.identification_figures(
            args.tools, seeds=args.seeds, processes=args.jobs,
            time_step_s=ms / 1e3)
        out[_key(ms)] = f
        log(f"identification {_key(ms)}: max mass "
            f"{_percent(f['mass_max'])}, com {_percent(f['com_max'])}, izz "
            f"{_percent(f['izz_max'])} over {f['runs']} runs "
            f"({len(f['rejected'])} rejected); {f['cpu_s']:.0f} s CPU")
    return out


def _implicit_part(steps_ms, args, log) -> dict:
    out = {}
    for ms in steps_ms:
        cpu_start = time.process_time()
        r = implicit_pd.track_swing(ms / 1e3, implicit=True, lead=True)
        cpu_s = time.process_time() - cpu_start
        out[_key(ms)] = dict(rms_mrad=r["rms_mrad"], max_mrad=r["max_mrad"],
                             cpu_s=cpu_s)
        log(f"implicit PD {_key(ms)}: rms {r['rms_mrad']} mrad, max "
            f"{r['max_mrad']} mrad; {cpu_s:.1f} s CPU")
    return out


def _percent(x) -> str:
    return "—" if x is None else f"{100 * x:.3f} %"


def _checks(figures: dict, steps_ms) -> dict:
    """Per step: each part's check, True/False (None: not measured)."""
    reference = figures.get("contact", {}).get(_key(1.0))
    checks = {}
    for ms in steps_ms:
        key = _key(ms)
        c = {}
        if "contact" in figures:
            f = figures["contact"][key]
            c["contact"] = all(
                abs(f[name] / reference[name] - 1) <= CONTACT_TOLERANCE
                for name in ("true_median_mm", "true_p90_mm"))
        if "memory" in figures:
            f = figures["memory"][key]
            c["memory"] = all(
                abs(f[case]["k_fit_over_theory"] - 1) <= K_FIT_TOLERANCE
                for case in MEMORY_CASES)
        if "identification" in figures:
            f = figures["identification"][key]
            c["identification"] = not f["rejected"] and all(
                f[f"{k}_max"] is not None and f[f"{k}_max"] <= target
                for k, target in ID_TARGETS.items())
        c["pass"] = all(c.values())
        checks[key] = c
    return checks


def _rows(figures: dict):
    """(label, part, getter, format) for the table."""
    rows = []
    if "contact" in figures:
        for name, label, fmt in (
            ("pokes", "pokes", "{:.0f}"),
            ("true_median_mm", "true polygon median mm", "{:.2f}"),
            ("true_p90_mm", "true polygon p90 mm", "{:.2f}"),
            ("true_detected", "true polygon detected", "{:.3f}"),
            ("learned_median_mm", "learned polygon median mm", "{:.2f}"),
            ("learned_p90_mm", "learned polygon p90 mm", "{:.2f}"),
            ("learned_detected", "learned polygon detected", "{:.3f}"),
        ):
            rows.append((f"contact: {label}", "contact",
                         lambda f, n=name: f[n], fmt))
    if "memory" in figures:
        for case in MEMORY_CASES:
            for name, label, fmt in (
                ("k_fit_over_theory", "k_fit/theory", "{:.4f}"),
                ("r_squared", "R²", "{:.5f}"),
                ("held_out_median_error_mm", "held-out median mm", "{:.2f}"),
            ):
                rows.append((f"memory {case}: {label}", "memory",
                             lambda f, c=case, n=name: f[c][n], fmt))
    if "identification" in figures:
        for k in ID_TARGETS:
            for stat in ("median", "max"):
                rows.append((f"identification: {k} {stat} %",
                             "identification",
                             lambda f, n=f"{k}_{stat}": (
                                 None if f[n] is None else 100 * f[n]),
                             "{:.3f}"))
        rows.append(("identification: rejected runs", "identification",
                     lambda f: len(f["rejected"]), "{:.0f}"))
    if "implicit_pd" in figures:
        for j in range(3):
            rows.append((f"implicit PD: rms joint {j + 1} mrad",
                         "implicit_pd",
                         lambda f, j=j: f["rms_mrad"][j], "{:.3f}"))
    for part in PARTS:
        if part in figures:
            rows.append((f"CPU s: {part}", part, lambda f: f["cpu_s"],
                         "{:.0f}"))
    return rows


def _print_table(figures: dict, checks: dict, steps_ms):
    keys = [_key(ms) for ms in steps_ms]
    width = 38
    print(f"{'figure':{width}s}" + "".join(f"{k:>10s}" for k in keys))
    for label, part, get, fmt in _rows(figures):
        cells = []
        for k in keys:
            value = get(figures[part][k])
            cells.append("—" if value is None else fmt.format(value))
        print(f"{label:{width}s}" + "".join(f"{c:>10s}" for c in cells))
    total = [
        sum(figures[p][k]["cpu_s"] for p in PARTS if p in figures)
        for k in keys
    ]
    print(f"{'CPU s: total':{width}s}"
          + "".join(f"{t:10.0f}" for t in total))
    print()
    for name, rule in (
        ("contact", "true median, p90 ±10 % of 1ms"),
        ("memory", "k_fit/theory within 2 % of 1"),
        ("identification", "max ≤ 1 %, 1 %, 2 %"),
        ("pass", "all"),
    ):
        if name not in checks[keys[0]]:
            continue
        print(f"{'check ' + rule:{width}s}" + "".join(
            f"{'PASS' if checks[k][name] else 'FAIL':>10s}" for k in keys))


def _clean(value):
    """NaN as null, for strict JSON."""
    if isinstance(value, float) and math.isnan(value):
        return None
    if isinstance(value, dict):
        return {k: _clean(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_clean(v) for v in value]
    return value


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=float, nargs="+",
                        default=list(STEPS_MS), help="plant steps in ms")
    parser.add_argument("--jobs", type=int, default=2)
    parser.add_argument("--tools", nargs="+", default=builtin_tool_names(),
                        help="tools poked and identified")
    parser.add_argument("--max-faces", type=int, default=12,
                        help="pokeable faces per tool (contact)")
    parser.add_argument("--pokes", type=int, default=40,
                        help="pulses per case (memory)")
    parser.add_argument("--memory-seed", type=int, default=0)
    parser.add_argument("--noise-draws", type=int, default=3,
                        help="draws of the wrist noise per poke (contact); "
                        "the figures pool them")
    parser.add_argument("--seeds", type=int, default=3,
                        help="seeds per tool (identification)")
    parser.add_argument("--parts", nargs="+", choices=PARTS,
                        default=list(PARTS))
    args = parser.parse_args(argv)
    if args.pokes < 6:
        parser.error("--pokes must be at least 6 (the memory's fit needs 3 "
                     "training pulses per case)")
    steps_ms = sorted(set(args.steps) | {1.0})
    for ms in steps_ms:
        scenario = load_scenario()
        scenario.plant.time_step = ms / 1e3
        try:
            validate_scenario(scenario, f"--steps {ms:g}")
        except ScenarioError as e:
            parser.error(str(e))

    def log(line):
        print(line, flush=True)

    log(f"steps {[_key(ms) for ms in steps_ms]}, tools {args.tools}, "
        f"{args.max_faces} faces, {args.pokes} pulses, {args.seeds} seeds, "
        f"{args.jobs} jobs")
    start = time.time()
    run = {"contact": _contact_part, "memory": _memory_part,
           "identification": _identification_part,
           "implicit_pd": _implicit_part}
    figures = {}
    for part in PARTS:
        if part in args.parts:
            figures[part] = run[part](steps_ms, args, log)
    checks = _checks(figures, steps_ms)
    print()
    _print_table(figures, checks, steps_ms)
    print(f"wall {time.time() - start:.0f} s")
    result = {
        _key(ms): dict(
            {part: figures[part][_key(ms)] for part in figures},
            checks=checks[_key(ms)],
        )
        for ms in steps_ms
    }
    print(json.dumps(_clean(result)))


if __name__ == "__main__":
    main()
