"""Contact-point error of the ContactLineSolver, per tool × noise level, on
pokes against a fixed post scored against Drake's ContactResults.

For every tool, every face at least 1.5 cm long that a straight approach
can poke is driven into the post; the solver runs with the true polygon at
each noise level and, at the default noise, with a learned polygon. The
learned polygon is a stand-in for the BodySchema's: the tool's true shape
seen through the default camera's pixels (about 13 mm) over 20 frames at
random poses, accumulated in G and outlined with
tbas_drake.perception.body_schema.polygon_from_occupancy.

Prints, per tool and polygon/noise: pokes, median and p90 of the per-poke
median error (samples with a true contact force ≥ 0.5 N), and the mean
number of candidates before and after pruning while in contact; then the
totals against the targets (median ≤ 3 mm true, ≤ 10 mm learned).

    .venv/bin/python benchmarks/contact.py [--tools I T] [--jobs 2] \
        [--time-step 0.002]

`contact_figures()` returns the totals at one plant step (for
benchmarks/time_step.py).
"""

import argparse
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
import sys
import time

import numpy as np
import shapely
from shapely.geometry import Polygon
from tqdm import tqdm

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

import contact_pokes  # noqa: E402

from tbas_drake.core.camera_model import CameraModel  # noqa: E402
from tbas_drake.experiments.scenario import default_scenario  # noqa: E402
from tbas_drake.perception.body_schema import (  # noqa: E402
    OccupancyGridSpec,
    polygon_from_occupancy,
)
from tbas_drake.sensation.contact.config import (  # noqa: E402
    ContactLineSolverConfig,
    PruningConfig,
)
from tbas_drake.world.scenario import WristSensorConfig  # noqa: E402
from tbas_drake.world.tools import load_tool  # noqa: E402

# σ per wrist report (force N, torque N·m): none, the default's, twice it.
_DEFAULT_SIGMA = WristSensorConfig().report_sigma()
NOISE_LEVELS = {"0": (0.0, 0.0), "default": _DEFAULT_SIGMA,
                "2x": tuple(2 * s for s in _DEFAULT_SIGMA)}


# A noise draw's seeds: each poke's own (its face index) plus draw × this.
NOISE_DRAW_SEED_OFFSET = 1000


def learned_polygon(tool, *, frames: int = 20, seed: int = 0) -> np.ndarray:
    """The tool's outline as a camera of the default resolution would learn
    it (see the module docstring)."""
    camera = CameraModel.from_config(default_scenario().camera)
    grid = OccupancyGridSpec()
    shape = tool.shape_G
    rng = np.random.default_rng(seed)
    n = grid.cells
    cols, rows = np.meshgrid(np.arange(n), np.arange(n))
    cells_G = grid.to_G(np.column_stack([cols.ravel(), rows.ravel()]))
    occupancy = np.zeros(n * n)
    z = 0.04  # the tool's top face
    for _ in range(frames):
        x, y, phi = (
            rng.uniform(-0.2, 0.2),
            rng.uniform(0.2, 0.45),
            rng.uniform(-np.pi, np.pi),
        )
        c, s = np.cos(phi), np.sin(phi)
        R = np.array([[c, -s], [s, c]])
        # What each pixel sees: its centre on the tool or not.
        uv = np.column_stack(
            [
                u.ravel()
                for u in np.meshgrid(
                    np.arange(camera.width) + 0.5,
                    np.arange(camera.height) + 0.5,
                )
            ]
        )
        centres_W = camera.pixel_to_plane(uv, z)
        centres_G = (centres_W - [x, y]) @ R
        mask = shapely.contains_xy(shape, centres_G[:, 0], centres_G[:, 1])
        mask = mask.reshape(camera.height, camera.width)
        # Back into G: the pixel each cell falls in.
        cells_W = cells_G @ R.T + [x, y]
        pixel = np.floor(camera.plane_to_pixel(cells_W, z)).astype(int)
        inside = (
            (pixel[:, 0] >= 0)
            & (pixel[:, 0] < camera.width)
            & (pixel[:, 1] >= 0)
            & (pixel[:, 1] < camera.height)
        )
        seen = np.zeros(n * n, bool)
        seen[inside] = mask[pixel[inside, 1], pixel[inside, 0]]
        occupancy += seen
    occupancy = (occupancy / frames).reshape(n, n)
    return polygon_from_occupancy(occupancy, grid)


def _run(job: dict) -> dict:
    cpu_start = time.process_time()
    tool = load_tool(job["tool"])
    plan = contact_pokes.plan_poke(tool, job["face"])
    schema = contact_pokes.true_schema(tool)
    if job["polygon"] is not None:
        schema.tool_polygon_G = job["polygon"]
    result = contact_pokes.run_poke(
        tool,
        plan,
        schema=schema,
        force_sigma_N=job["sigma"][0],
        torque_sigma_Nm=job["sigma"][1],
        seed=job["face"] + job.get("seed_offset", 0),
        config=ContactLineSolverConfig(
            pruning=PruningConfig(object_radius_m=job["object_radius_m"])
        ),
        time_step_s=job["time_step_s"],
    )
    errors = result.errors_m(min_force_N=0.5)
    in_contact = result.estimate_in_contact()
    candidates = np.array(result.num_candidates)[in_contact]
    survivors = np.array(result.num_survivors)[in_contact]
    truth = result.truth_in_contact(min_force_N=0.5)
    return dict(
        tool=job["tool"],
        face=job["face"],
        label=job["label"],
        error=float(np.median(errors)) if len(errors) else np.nan,
        candidates=float(candidates.mean()) if len(candidates) else np.nan,
        survivors=float(survivors.mean()) if len(survivors) else np.nan,
        detected=float(in_contact[truth].mean()) if truth.any() else np.nan,
        cpu_s=time.process_time() - cpu_start,
    )


def build_jobs(
    tools,
    *,
    max_faces: int = 12,
    noise_levels=tuple(NOISE_LEVELS),
    learned: bool = True,
    object_radius_m: float | None = contact_pokes.POST_RADIUS_M,
    time_step_s: float | None = None,
    log=print,
) -> list[dict]:
    """One job per tool × pokeable face × variant: the true polygon at
    each of `noise_levels` (keys of NOISE_LEVELS) and, if `learned`, the
    learned polygon at the default noise."""
    jobs = []
    for name in tools:
        tool = load_tool(name)
        polygon = learned_polygon(tool)
        iou = (
            Polygon(polygon).intersection(tool.shape_G).area
            / Polygon(polygon).union(tool.shape_G).area
        )
        plans = contact_pokes.feasible_faces(tool)[:max_faces]
        log(
            f"{name}: {len(plans)} pokeable faces "
            f"{[p.face_index for p in plans]}, learned polygon "
            f"{len(polygon)} vertices, IoU {iou:.3f}"
        )
        common = dict(
            tool=name, object_radius_m=object_radius_m,
            time_step_s=time_step_s)
        for plan in plans:
            for key in noise_levels:
                jobs.append(dict(
                    common, face=plan.face_index, label=f"true σ={key}",
                    sigma=NOISE_LEVELS[key], polygon=None))
            if learned:
                jobs.append(dict(
                    common, face=plan.face_index,
                    label="learned σ=default",
                    sigma=NOISE_LEVELS["default"], polygon=polygon))
    return jobs


def run_jobs(
    jobs: list[dict], processes: int = 2, progress: bool = True
) -> list[dict]:
    """The pokes' rows, in the order of `jobs`."""
    with ProcessPoolExecutor(processes) as pool:
        return list(
            tqdm(
                pool.map(_run, jobs),
                total=len(jobs),
                desc="pokes",
                file=sys.stderr,
                disable=not progress,
            )
        )


def summarize(rows: list[dict], tool: str | None = None) -> dict:
    """Per variant (label): pokes, median, p90 and max of the per-poke
    error (mm), mean candidates and survivors in contact, and the mean
    fraction of true-contact samples detected; over all tools, or `tool`'s
    pokes only."""
    summary = {}
    for label in dict.fromkeys(r["label"] for r in rows):
        sel = [
            r
            for r in rows
            if r["label"] == label and (tool is None or r["tool"] == tool)
        ]
        if not sel:
            continue
        e = np.array([r["error"] for r in sel]) * 1e3
        summary[label] = dict(
            pokes=len(sel),
            median_mm=float(np.nanmedian(e)),
            p90_mm=float(np.nanpercentile(e, 90)),
            max_mm=float(np.nanmax(e)),
            candidates=float(np.nanmean([r["candidates"] for r in sel])),
            survivors=float(np.nanmean([r["survivors"] for r in sel])),
            detected=float(np.nanmean([r["detected"] for r in sel])),
        )
    return summary


def contact_figures(
    tools=("I", "T", "F", "branch", "cloud"),
    *,
    max_faces: int = 12,
    processes: int = 2,
    time_step_s: float | None = None,
    noise_levels=("default",),
    learned: bool = True,
    noise_draws: int = 1,
    progress: bool = True,
    log=print,
) -> dict:
    """The figures at one plant step (None: the scenario's): `summarize`
    over all tools and `noise_draws` draws of the sensor's noise (each poke
    again with its seed offset by NOISE_DRAW_SEED_OFFSET; the p90 of one
    draw's 38 pokes rests on its 4 worst), each draw's median and p90, and
    the CPU seconds of this process and of the pokes' workers."""
    cpu_start = time.process_time()
    jobs = build_jobs(
        tools, max_faces=max_faces, noise_levels=noise_levels,
        learned=learned, time_step_s=time_step_s, log=log)
    jobs = [dict(job, seed_offset=draw * NOISE_DRAW_SEED_OFFSET)
            for draw in range(noise_draws) for job in jobs]
    rows = run_jobs(jobs, processes, progress)
    cpu_s = time.process_time() - cpu_start + sum(r["cpu_s"] for r in rows)
    per_draw = [summarize([r for r, job in zip(rows, jobs)
                           if job["seed_offset"] == draw
                           * NOISE_DRAW_SEED_OFFSET])
                for draw in range(noise_draws)]
    return dict(summarize(rows), cpu_s=cpu_s, draws=per_draw)


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--tools", nargs="*", default=["I", "T", "F", "branch", "cloud"]
    )
    parser.add_argument("--jobs", type=int, default=2)
    parser.add_argument("--max-faces", type=int, default=12)
    parser.add_argument(
        "--time-step",
        type=float,
        default=None,
        help="the plant's step in s (default: the scenario's)",
    )
    parser.add_argument(
        "--no-object-radius",
        action="store_true",
        help="the solver does not know the poked post's radius (in an "
        "episode it knows the target's, from tbas learn)",
    )
    args = parser.parse_args()
    object_radius_m = (
        None if args.no_object_radius else contact_pokes.POST_RADIUS_M
    )
    start = time.time()
    jobs = build_jobs(
        args.tools,
        max_faces=args.max_faces,
        object_radius_m=object_radius_m,
        time_step_s=args.time_step,
        log=lambda line: print(line, flush=True),
    )
    rows = run_jobs(jobs, args.jobs)
    print()
    print(
        f"{'tool':7s} {'polygon, noise':20s} {'pokes':>5s} "
        f"{'median mm':>9s} {'p90 mm':>7s} {'max mm':>7s} {'cand':>5s} "
        f"{'kept':>5s} "
        f"{'detected':>8s}"
    )
    for name in args.tools + ["all"]:
        summary = summarize(rows, None if name == "all" else name)
        for label, f in summary.items():
            print(
                f"{name:7s} {label:20s} {f['pokes']:5d} "
                f"{f['median_mm']:9.2f} {f['p90_mm']:7.2f} "
                f"{f['max_mm']:7.1f} "
                f"{f['candidates']:5.2f} "
                f"{f['survivors']:5.2f} "
                f"{f['detected']:8.3f}"
            )
    total = summarize(rows)
    print()
    print(
        f"target true polygon, default noise: median "
        f"{total['true σ=default']['median_mm']:.2f} mm (≤ 3 mm)"
    )
    print(
        f"target learned polygon, default noise: median "
        f"{total['learned σ=default']['median_mm']:.2f} mm (≤ 10 mm)"
    )
    print(f"wall time {time.time() - start:.0f} s")


if __name__ == "__main__":
    main()
