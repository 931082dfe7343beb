"""Why clutter grasps fail (issue 17, item 4): a ``bench clutter`` run made again, with every
executed grasp that did not hold checked against the true scene as it was when it was planned
(the frame's ground truth: the objects' true meshes at their poses when the frame was taken).

For each such grasp:
- merged: the segmented region the grasp was planned on (its object_id, segmented again from the
  frame as the pipeline does) has points of two or more true objects, the second holding at least
  MERGED_SHARE of them. Each point belongs to the true object whose surface is nearest;
- cause, for grasps that closed on nothing: closes_on_nothing.cause on the true meshes of every
  object present (finger on the object / nothing between the pads / no force closure / force
  closure);
- rating: whether the grasp was rated MIN_QUALITY or more, since the paper's protocol executes
  the best grasp whatever its rating.

The rounds are the benchmark's (harness.run_clutter, same seeds), so the same command gives the
same attempts as ``bench clutter``. Prints the counts and writes every failed grasp to ``--out``.
Run: ``python scripts/clutter_failures.py --planner stg --objects val --scenes 30 --out F.json``.
"""

from __future__ import annotations

import argparse
import collections
import json

import numpy as np
import trimesh
from closes_on_nothing import CLOSED_ON_NOTHING, SURFACE_SAMPLES, cause  # the script beside this one
from scipy.spatial import cKDTree

from scenegrasp.bench.harness import run_clutter
from scenegrasp.bench.planners import make_planner
from scenegrasp.core.geometry import invert, transform_points
from scenegrasp.core.perception import locate, segment
from scenegrasp.sim.cell import SIM_CELL
from scenegrasp.sim.objects import load_objects
from scenegrasp_client.motion import MIN_QUALITY

MERGED_SHARE = 0.1  # of a region's points: a second true object holding this many makes the region a merge


def true_meshes(frame, models: dict) -> list[trimesh.Trimesh]:
    """The true meshes (world frame) of the objects present when ``frame`` was taken."""
    return [models[str(n)].mesh.copy().apply_transform(p) for n, p in zip(frame.gt["object_names"], frame.gt["object_poses"])]


def region_shares(frame, object_id: int, meshes: list[trimesh.Trimesh]) -> np.ndarray:
    """The share of the region ``object_id`` (1-based, as the pipeline numbers them) nearest each
    true mesh, largest first; empty when the region cannot be found again."""
    located = locate(frame, SIM_CELL)
    regions = segment(located.points, (invert(located.cell_pose) @ frame.camera_pose)[:3, 3])
    if not 1 <= object_id <= len(regions):
        return np.zeros(0)
    points = transform_points(located.cell_pose, located.points[regions[object_id - 1]])
    distances = np.stack([cKDTree(m.sample(SURFACE_SAMPLES, seed=0)).query(points)[0] for m in meshes])
    counts = np.bincount(distances.argmin(axis=0), minlength=len(meshes))
    return np.sort(counts)[::-1] / len(points)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--planner", default="stg", help="stg, sag or fcgqcnn (a pipeline planner)")
    parser.add_argument("--objects", default="val")
    parser.add_argument("--scenes", type=int, default=30)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", required=True)
    args = parser.parse_args()
    objects = load_objects(args.objects)
    models = {o.name: o for o in objects}
    rows = []

    def check(trial, frame, grasp):
        if grasp is None or trial.success:
            return
        meshes = true_meshes(frame, models)
        shares = region_shares(frame, grasp.object_id, meshes)
        row = {"scene": trial.scene, "attempt": trial.attempt, "reason": trial.reason, "aimed_at": trial.aimed_at,
               "quality": grasp.quality, "rating": "rated >= MIN_QUALITY" if grasp.quality >= MIN_QUALITY else "rated < MIN_QUALITY",
               "merged": bool(len(shares) > 1 and shares[1] >= MERGED_SHARE), "shares": shares[:3].round(3).tolist(),
               "pose": grasp.pose.tolist(), "width_m": grasp.width}
        if trial.reason == CLOSED_ON_NOTHING:
            row["cause"] = cause(trimesh.util.concatenate(meshes), grasp.pose)
        rows.append(row)

    trials = run_clutter(make_planner(args.planner, objects, args.seed), objects, args.scenes, args.seed, on_view=check)
    print(f"{args.planner}: {len(trials)} attempts, {len(rows)} executed grasps that did not hold")
    counts = collections.Counter((r["reason"], r["rating"], r["merged"], r.get("cause", "")) for r in rows)
    for (reason, rating, merged, why), n in sorted(counts.items()):
        print(f"  {n:4d}  {reason:45s} {rating:22s} {'merged' if merged else 'one object':10s} {why}")
    with open(args.out, "w") as f:
        json.dump({"planner": args.planner, "objects": args.objects, "scenes": args.scenes, "seed": args.seed,
                   "min_quality": MIN_QUALITY, "merged_share": MERGED_SHARE,
                   "counts": [{"reason": r, "rating": q, "merged": m, "cause": c, "grasps": n} for (r, q, m, c), n in sorted(counts.items())],
                   "grasps": rows}, f, indent=1)


if __name__ == "__main__":
    main()
