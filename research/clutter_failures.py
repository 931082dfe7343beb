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

Every executed grasp, held or not, also gets its true label (``true_quality``: analytic.label,
the grasp network's training label, on the true meshes and the table; 0 when the hand collides
there), the same label on the scene the planner completed (``completed_quality``: the frame's
regions completed again with the plan's seed, as the pipeline did, with the true table plane
z = 0, which the estimated one is within about 1 mm of; None for ``fcgqcnn``, which completes
nothing), and its target's middle extent (the oriented bounding box's middle side: over the
stroke, only one side of the object fits between the fingers). A grasp rated high whose true
label is low was misjudged on a completed shape that holds it when its completed label is high,
and rated high against the completed shape's own label when that is low too.

The rounds are the benchmark's (harness.run_clutter, same seeds), so the same command gives the
same attempts as ``bench clutter``. Prints the counts and writes every failed grasp to ``--out``.
Run: ``python research/clutter_failures.py --planner stg --objects val --scenes 30 --out F.json``.
"""

from __future__ import annotations

import argparse
import collections
import json

import numpy as np
import trimesh
from closes_on_nothing import CLOSED_ON_NOTHING, SURFACE_SAMPLES, cause  # the script beside this one
from scipy.spatial import cKDTree

from scenegrasp.bench.harness import NEVER_REACHED, run_clutter
from scenegrasp.bench.planners import make_planner
from scenegrasp.core import hand
from scenegrasp.core.geometry import invert, transform_points
from scenegrasp.core.grasping import analytic
from scenegrasp.core.perception import locate, segment
from scenegrasp.sim.cell import SIM_CELL
from scenegrasp.sim.objects import load_objects, oriented_extents
from scenegrasp_client.motion import MIN_QUALITY

MERGED_SHARE = 0.1  # of a region's points: a second true object holding this many makes the region a merge


def true_meshes(frame, models: dict) -> list[trimesh.Trimesh]:
    """The true meshes (world frame) of the objects present when ``frame`` was taken."""
    return [models[str(n)].mesh.copy().apply_transform(p) for n, p in zip(frame.gt["object_names"], frame.gt["object_poses"], strict=True)]


def regions_of(frame):
    """The frame placed in the simulator's cell (its points in the cell frame) and its regions, as the pipeline segments them."""
    located = locate(frame, SIM_CELL)
    return located, segment(located.points, (invert(located.cell_pose) @ frame.camera_pose)[:3, 3])


def completed_meshes(planner, frame, located, regions) -> list[trimesh.Trimesh]:
    """The planner's completed meshes (world frame) of the frame's regions (regions_of), with the plan's seed."""
    camera_in_cell = invert(located.cell_pose) @ frame.camera_pose
    completed = planner.pipeline.completer.complete([located.points[r] for r in regions], camera_in_cell, seed=planner.seed)
    return [c.mesh.copy().apply_transform(located.cell_pose) for c in completed if c.mesh is not None]


def region_shares(located, regions, object_id: int, meshes: list[trimesh.Trimesh]) -> np.ndarray:
    """The share of the region ``object_id`` (1-based, as the pipeline numbers them; regions_of)
    nearest each true mesh, largest first; empty when the region cannot be found again."""
    if not 1 <= object_id <= len(regions):
        return np.zeros(0)
    points = transform_points(located.cell_pose, located.points[regions[object_id - 1]])
    distances = np.stack([cKDTree(m.sample(SURFACE_SAMPLES, seed=0)).query(points)[0] for m in meshes])
    counts = np.bincount(distances.argmin(axis=0), minlength=len(meshes))
    return np.sort(counts)[::-1] / len(points)


def label(meshes: list[trimesh.Trimesh], pose: np.ndarray, rng: np.random.Generator) -> float:
    """analytic.label of ``pose`` (4, 4) on ``meshes`` (world) and the table z = 0."""
    return float(analytic.label(analytic.SceneGeometry(meshes), pose[None], rng)[0][0])


def held_by_kind(executed: list[dict]) -> list[dict]:
    """Executed grasps and the share held, by (size: the target's middle extent over the stroke or
    not, rated >= MIN_QUALITY, true label and completed label >= analytic.POSITIVE_QUALITY, the training
    labels' threshold)."""
    groups = collections.defaultdict(list)
    for e in executed:
        size = (
            "no target"
            if not np.isfinite(e["middle_extent_m"])
            else "wider than the stroke"
            if e["middle_extent_m"] >= hand.MAX_OPENING
            else "fits across two sides"
        )
        completed = None if e["completed_quality"] is None else e["completed_quality"] >= analytic.POSITIVE_QUALITY
        groups[(size, e["quality"] >= MIN_QUALITY, e["true_quality"] >= analytic.POSITIVE_QUALITY, completed)].append(e["held"])
    return [
        {"size": k[0], "rated_ok": k[1], "true_label_ok": k[2], "completed_label_ok": k[3], "grasps": len(v), "held": float(np.mean(v))}
        for k, v in sorted(groups.items(), key=lambda item: str(item[0]))
    ]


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
    middle = {o.name: float(oriented_extents(o.mesh)[1]) for o in objects}
    rows, executed, rng = [], [], np.random.default_rng(args.seed)
    planner = make_planner(args.planner, objects, args.seed)
    completes = planner.method != "baseline"

    def check(trial, frame, grasp):
        if grasp is None:
            return
        meshes, (located, regions) = true_meshes(frame, models), regions_of(frame)
        if trial.reason not in NEVER_REACHED:  # the hand moved in
            executed.append(
                {
                    "scene": trial.scene,
                    "attempt": trial.attempt,
                    "aimed_at": trial.aimed_at,
                    "held": trial.success,
                    "quality": grasp.quality,
                    "true_quality": label(meshes, grasp.pose, rng),
                    "completed_quality": label(completed_meshes(planner, frame, located, regions), grasp.pose, rng) if completes else None,
                    "middle_extent_m": middle.get(trial.aimed_at, float("nan")),
                }
            )
        if trial.success:
            return
        shares = region_shares(located, regions, grasp.object_id, meshes)
        row = {
            "scene": trial.scene,
            "attempt": trial.attempt,
            "reason": trial.reason,
            "aimed_at": trial.aimed_at,
            "quality": grasp.quality,
            "rating": "rated >= MIN_QUALITY" if grasp.quality >= MIN_QUALITY else "rated < MIN_QUALITY",
            "merged": bool(len(shares) > 1 and shares[1] >= MERGED_SHARE),
            "shares": shares[:3].round(3).tolist(),
            "pose": grasp.pose.tolist(),
            "width_m": grasp.width,
        }
        if trial.reason == CLOSED_ON_NOTHING:
            row["cause"] = cause(trimesh.util.concatenate(meshes), grasp.pose)
        rows.append(row)

    trials = run_clutter(planner, objects, args.scenes, args.seed, on_view=check)
    print(f"{args.planner}: {len(trials)} attempts, {len(rows)} executed grasps that did not hold")
    counts = collections.Counter((r["reason"], r["rating"], r["merged"], r.get("cause", "")) for r in rows)
    for (reason, rating, merged, why), n in sorted(counts.items()):
        print(f"  {n:4d}  {reason:45s} {rating:22s} {'merged' if merged else 'one object':10s} {why}")
    kinds = held_by_kind(executed)
    print(f"{len(executed)} executed grasps, held by target size, rating (>= {MIN_QUALITY}), true and completed label (>= {analytic.POSITIVE_QUALITY}):")
    for k in kinds:
        print(
            f"  {k['grasps']:4d}  held {100 * k['held']:5.1f} %  {k['size']:22s} rated {'ok ' if k['rated_ok'] else 'low'}  "
            f"true label {'ok ' if k['true_label_ok'] else 'low'}  completed label "
            f"{'-' if k['completed_label_ok'] is None else 'ok' if k['completed_label_ok'] else 'low'}"
        )
    with open(args.out, "w") as f:
        json.dump(
            {
                "planner": args.planner,
                "objects": args.objects,
                "scenes": args.scenes,
                "seed": args.seed,
                "min_quality": MIN_QUALITY,
                "merged_share": MERGED_SHARE,
                "counts": [{"reason": r, "rating": q, "merged": m, "cause": c, "grasps": n} for (r, q, m, c), n in sorted(counts.items())],
                "grasps": rows,
                "held_by_kind": kinds,
                "executed": executed,
            },
            f,
            indent=1,
        )


if __name__ == "__main__":
    main()
