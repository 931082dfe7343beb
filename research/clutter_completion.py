"""How much worse is the completion in clutter than alone? (issue 17, item 5.)

The completion network was trained on single, unoccluded objects (training/completion_data.py),
but in clutter each object is partly hidden by its neighbours. For each val clutter scene (the
benchmark's: ``bench clutter --objects val``, its scenes and seeds), the scene is seen from the
paper's clutter camera (45 deg, the Kinect model), and each object's located points are taken
from the simulator's true mask (perception.mask_regions), so segmentation plays no part. Points
farther than STRAY_M from the object's true mesh are dropped (and counted): the sensor model
reads depth at jittered pixels, so at an edge a pixel under the object's label may carry a
neighbour's depth. Each object is then seen again from the same camera with every other object
moved out of view, at the same pose (``alone``). Both point sets are completed by the shipped
network, or ``--model`` (the pipeline's ShapeCompleter, seed 0), and compared with one sample of the object's
true surface: the Chamfer distance (completion_train.chamfer_mm, 2,000 surface samples each,
completion_train.surface_samples),
beside the extruded convex hull of the same points (the issue's baseline), and the share of
the true surface outside the completion's grid. Objects with fewer
than MIN_REGION_POINTS points in either view are left out, as the pipeline leaves them.

Printed: the mean Chamfer in clutter and alone, network and hull, overall and by the share of
the object's points that clutter still shows (clutter points / alone points). Every object's row
goes to ``--out``. Run: ``python research/clutter_completion.py --scenes 30 --out F.json``.
"""

from __future__ import annotations

import argparse
import json
from itertools import pairwise

import numpy as np
import trimesh
from tqdm import tqdm

from scenegrasp.bench.harness import clutter_sets
from scenegrasp.core.camera import KINECT
from scenegrasp.core.completion.complete import ShapeCompleter
from scenegrasp.core.geometry import invert, is_identity, make_pose, transform_points
from scenegrasp.core.perception import MIN_REGION_POINTS, locate, mask_labels, mask_regions
from scenegrasp.sim.camera import DepthRenderer, real_camera_pose
from scenegrasp.sim.objects import load_objects
from scenegrasp.sim.scenes import PAPER_CLUTTER_ANGLE_DEG, capture, clutter_scene
from scenegrasp.training.completion_train import chamfer_mm, finite_mean, hull_to_table, surface_samples

SHOWN_BINS = (0.0, 0.5, 0.8, np.inf)  # share of the object's alone points that clutter shows
STRAY_M = 0.005  # m: located points farther than this from their object's true mesh are dropped (on_surface)


def object_points(frame) -> dict[int, np.ndarray]:
    """Located points (N, 3, world) of each object with enough of them, by mask label (object index + 1)."""
    located = locate(frame, frame.cell)
    if not is_identity(located.cell_pose):
        raise ValueError("the true meshes and the completion's camera are in the simulator's frame: use its own cell")
    regions = mask_regions(frame.segmask, located.pixels)
    return {label: located.points[r] for label, r in zip(mask_labels(frame.segmask, located.pixels, regions), regions, strict=True)}


def on_surface(points: np.ndarray, mesh: trimesh.Trimesh) -> np.ndarray:
    """The ``points`` within STRAY_M of ``mesh``: the sensor model reads depth at jittered pixels,
    so at an object's edge a pixel under its label may carry a neighbour's depth."""
    return points[np.abs(trimesh.proximity.signed_distance(mesh, points)) <= STRAY_M]


def distances(
    points: np.ndarray, truth: np.ndarray, completer: ShapeCompleter, camera_pose: np.ndarray, rng: np.random.Generator
) -> tuple[float, float, float]:
    """Chamfer (mm) of the network's completion and of the extruded hull of ``points`` to the true
    surface samples ``truth`` (M, 3, world), and the share of ``truth`` outside the completion's
    grid (framed on ``points``: no network can complete what lies there)."""
    completion = completer.complete([points], camera_pose, seed=0)[0]
    outside = 1.0 - completion.framing.to_index(transform_points(invert(camera_pose), truth))[1].mean()
    return (chamfer_mm(surface_samples(completion.mesh, rng), truth), chamfer_mm(surface_samples(hull_to_table(points), rng), truth), float(outside))


def scene_rows(world, renderer: DepthRenderer, camera: np.ndarray, completer: ShapeCompleter, rng: np.random.Generator, seeds: tuple[int, int]) -> list[dict]:
    """One row per object of ``world`` that both views show enough of (after stray points are
    dropped); ``seeds`` (run seed, scene) seed the sensor noise. The objects are put back where
    they were found."""
    poses = {i: world.object_pose(i) for i in world.present()}
    in_clutter = object_points(capture(world, renderer, camera, KINECT, np.random.default_rng([*seeds, 0])))
    rows = []
    for i in poses:
        if i + 1 not in in_clutter:
            continue
        try:
            for j in poses:  # every other object out of view, none moved by physics
                world.set_object_pose(j, poses[j] if j == i else make_pose(np.eye(3), [0.0, 0.0, -10.0 - j]))
            alone = object_points(capture(world, renderer, camera, KINECT, np.random.default_rng([*seeds, 1, i])))
        finally:
            for j in poses:
                world.set_object_pose(j, poses[j])
        if i + 1 not in alone:
            continue
        mesh = world.objects[i].mesh.copy().apply_transform(poses[i])
        clutter, by_itself = on_surface(in_clutter[i + 1], mesh), on_surface(alone[i + 1], mesh)
        if min(len(clutter), len(by_itself)) < MIN_REGION_POINTS:
            continue
        truth = surface_samples(mesh, rng)  # one sample for both views
        clutter_net, clutter_hull, clutter_outside = distances(clutter, truth, completer, camera, rng)
        alone_net, alone_hull, alone_outside = distances(by_itself, truth, completer, camera, rng)
        rows.append(
            {
                "scene": seeds[1],
                "object": world.objects[i].name,
                "points_clutter": len(clutter),
                "points_alone": len(by_itself),
                "stray_clutter": len(in_clutter[i + 1]) - len(clutter),
                "stray_alone": len(alone[i + 1]) - len(by_itself),
                "network_clutter_mm": clutter_net,
                "hull_clutter_mm": clutter_hull,
                "network_alone_mm": alone_net,
                "hull_alone_mm": alone_hull,
                "outside_grid_clutter": clutter_outside,
                "outside_grid_alone": alone_outside,
            }
        )
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--objects", default="val")
    parser.add_argument("--scenes", type=int, default=30)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--model", default="completion", help="completion network: shipped name or .pt path")
    parser.add_argument("--out", required=True)
    args = parser.parse_args()
    completer, rng, rows = ShapeCompleter(args.model), np.random.default_rng(args.seed), []
    camera = real_camera_pose(PAPER_CLUTTER_ANGLE_DEG)
    for s, objects in enumerate(tqdm(clutter_sets(load_objects(args.objects), args.scenes, args.seed, "box"), desc="clutter completion", unit="scene")):
        world = clutter_scene(objects, args.seed + s, "box")
        with DepthRenderer(world) as renderer:
            rows += scene_rows(world, renderer, camera, completer, rng, (args.seed, s))
    summary = summarise(rows)
    for line in summary["lines"]:
        print(line)
    with open(args.out, "w") as f:
        json.dump(
            {
                "objects": args.objects,
                "scenes": args.scenes,
                "seed": args.seed,
                "model": args.model,
                "min_points": MIN_REGION_POINTS,
                "summary": summary,
                "rows": rows,
            },
            f,
            indent=1,
        )


def summarise(rows: list[dict]) -> dict:
    """Mean distances over all rows and by the shown share (SHOWN_BINS), with printable lines."""
    groups = {"all": rows}
    shown = np.array([r["points_clutter"] / r["points_alone"] for r in rows])
    for lo, hi in pairwise(SHOWN_BINS):
        groups[f"shown {lo:.1f}-{hi:.1f}" if np.isfinite(hi) else f"shown {lo:.1f}+"] = [r for r, v in zip(rows, shown, strict=True) if lo <= v < hi]
    keys = ("network_clutter_mm", "network_alone_mm", "hull_clutter_mm", "hull_alone_mm", "outside_grid_clutter", "outside_grid_alone")
    table = {g: {"objects": len(sel), **{k: finite_mean([r[k] for r in sel]) for k in keys}} for g, sel in groups.items() if sel}
    lines = [
        f"{g:16s} {t['objects']:4d} objects: network {t['network_clutter_mm']:.2f} mm in clutter, {t['network_alone_mm']:.2f} alone; "
        f"hull {t['hull_clutter_mm']:.2f} / {t['hull_alone_mm']:.2f}; true surface outside the grid "
        f"{100 * t['outside_grid_clutter']:.1f} / {100 * t['outside_grid_alone']:.1f} %"
        for g, t in table.items()
    ]
    return {"groups": table, "lines": lines}


if __name__ == "__main__":
    main()
