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

    .venv/bin/python benchmarks/contact.py [--tools I T] [--jobs 2]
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
from tbas_drake.world.tools import load_tool  # noqa: E402

# σ per wrist report (force N, torque N·m): none, the default's, twice it.
_DEFAULT_SIGMA = (0.015811388300841896, 0.0015811388300841897)
NOISE_LEVELS = {"0": (0.0, 0.0), "default": _DEFAULT_SIGMA,
                "2x": tuple(2 * s for s in _DEFAULT_SIGMA)}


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


def _run(job):
    name, face, label, sigma, polygon, object_radius_m = job
    tool = load_tool(name)
    plan = contact_pokes.plan_poke(tool, face)
    schema = contact_pokes.true_schema(tool)
    if polygon is not None:
        schema.tool_polygon_G = polygon
    result = contact_pokes.run_poke(
        tool,
        plan,
        schema=schema,
        force_sigma_N=sigma[0],
        torque_sigma_Nm=sigma[1],
        seed=face,
        config=ContactLineSolverConfig(
            pruning=PruningConfig(object_radius_m=object_radius_m)
        ),
    )
    errors = result.errors_m(min_force_N=0.5)
    in_contact = result.estimate_in_contact()
    candidates = np.array(result.num_candidates)[in_contact]
    survivors = np.array(result.num_survivors)[in_contact]
    truth = result.truth_in_contact(min_force_N=0.5)
    return dict(
        tool=name,
        face=face,
        label=label,
        error=float(np.median(errors)) if len(errors) else np.nan,
        candidates=float(candidates.mean()) if len(candidates) else np.nan,
        survivors=float(survivors.mean()) if len(survivors) else np.nan,
        detected=float(in_contact[truth].mean()) if truth.any() else np.nan,
    )


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--tools", nargs="*", default=["I", "T", "F", "branch", "cloud"]
    )
    parser.add_argument("--jobs", type=int, default=2)
    parser.add_argument("--max-faces", type=int, default=12)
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
    jobs = []
    for name in args.tools:
        tool = load_tool(name)
        learned = learned_polygon(tool)
        iou = (
            Polygon(learned).intersection(tool.shape_G).area
            / Polygon(learned).union(tool.shape_G).area
        )
        plans = contact_pokes.feasible_faces(tool)[: args.max_faces]
        print(
            f"{name}: {len(plans)} pokeable faces "
            f"{[p.face_index for p in plans]}, learned polygon "
            f"{len(learned)} vertices, IoU {iou:.3f}",
            flush=True,
        )
        for plan in plans:
            for label, sigma in NOISE_LEVELS.items():
                jobs.append(
                    (
                        name,
                        plan.face_index,
                        f"true σ={label}",
                        sigma,
                        None,
                        object_radius_m,
                    )
                )
            jobs.append(
                (
                    name,
                    plan.face_index,
                    "learned σ=default",
                    NOISE_LEVELS["default"],
                    learned,
                    object_radius_m,
                )
            )
    with ProcessPoolExecutor(args.jobs) as pool:
        rows = list(
            tqdm(
                pool.map(_run, jobs),
                total=len(jobs),
                desc="pokes",
                file=sys.stderr,
            )
        )
    print()
    print(
        f"{'tool':7s} {'polygon, noise':20s} {'pokes':>5s} "
        f"{'median mm':>9s} {'p90 mm':>7s} {'max mm':>7s} {'cand':>5s} "
        f"{'kept':>5s} "
        f"{'detected':>8s}"
    )
    labels = [f"true σ={k}" for k in NOISE_LEVELS] + ["learned σ=default"]
    for name in args.tools + ["all"]:
        for label in labels:
            sel = [
                r
                for r in rows
                if r["label"] == label and (name == "all" or r["tool"] == name)
            ]
            if not sel:
                continue
            e = np.array([r["error"] for r in sel]) * 1e3
            print(
                f"{name:7s} {label:20s} {len(sel):5d} "
                f"{np.nanmedian(e):9.2f} {np.nanpercentile(e, 90):7.2f} "
                f"{np.nanmax(e):7.1f} "
                f"{np.nanmean([r['candidates'] for r in sel]):5.2f} "
                f"{np.nanmean([r['survivors'] for r in sel]):5.2f} "
                f"{np.nanmean([r['detected'] for r in sel]):8.3f}"
            )
    true_default = np.array(
        [r["error"] for r in rows if r["label"] == "true σ=default"]
    )
    learned = np.array(
        [r["error"] for r in rows if r["label"] == "learned σ=default"]
    )
    print()
    print(
        f"target true polygon, default noise: median "
        f"{np.nanmedian(true_default) * 1e3:.2f} mm (≤ 3 mm)"
    )
    print(
        f"target learned polygon, default noise: median "
        f"{np.nanmedian(learned) * 1e3:.2f} mm (≤ 10 mm)"
    )
    print(f"wall time {time.time() - start:.0f} s")


if __name__ == "__main__":
    main()
