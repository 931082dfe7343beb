"""Where a top view's grasps go wrong on an object family (issue 17; written for the val bowls):
the pose the object rests in, the true mesh or the completed one.

For each val object whose name starts with ``--prefix``, resting on the table as the single
protocol places it (its most probable stable pose, yaw 0, settled):

1. which way up it rests: the world z component of the object's own z axis (1: as modelled,
   a bowl rim up; -1: upside down);
2. its true mesh alone, as placed and standing as modelled, each rendered as STG renders the
   completed scene (views.render_views, the top view with the paper's noise): the `top`
   policy's 30 candidates, and how many are collision-free on that mesh (analytic.collision_free);
3. the real camera at ``--angle`` (default straight above, Kinect model), the object segmented
   and completed by the shipped completion network: the completed mesh's extents, its height seen
   from above along a line through the object's middle (every 2 cm), and the same policy's
   candidates on its top view, with how many are collision-free on the completed mesh.

Run: ``python research/top_view_probe.py --prefix shape_bowl``.
"""

from __future__ import annotations

import argparse

import numpy as np

from scenegrasp.core.grasping.analytic import SceneGeometry, collision_free
from scenegrasp.core.perception import locate, segment
from scenegrasp.core.pipeline import GraspPipeline
from scenegrasp.core.views import render_views
from scenegrasp.sim.camera import DepthRenderer, real_camera_pose
from scenegrasp.sim.cell import SIM_CELL
from scenegrasp.sim.objects import load_objects
from scenegrasp.sim.scenes import CAMERAS, capture, place_single
from scenegrasp.sim.world import World

PROFILE_STEP, PROFILE_HALF = 0.02, 0.10  # m: the height profile's spacing and half length


def top_view_grasps(pipeline: GraspPipeline, mesh) -> tuple[int, int]:
    """(candidates, collision-free ones) of the `top` policy on ``mesh``'s STG top view."""
    scene = SceneGeometry([mesh], cast_table=True)
    view = render_views(scene, "stg", np.random.default_rng(0))[0]
    grasps = pipeline.policies["top"].plan(view.depth, view.intrinsics, view.camera_pose, view.mask, top_k=30, view="top", geometry=view.geometry).grasps
    return len(grasps), int(collision_free(scene, np.array([g.pose for g in grasps])).sum()) if grasps else 0


def height_profile(mesh, centre: np.ndarray) -> list[float]:
    """The height (m) of ``mesh`` seen straight down at points along x through ``centre`` (NaN: nothing)."""
    xs = np.arange(-PROFILE_HALF, PROFILE_HALF + 1e-9, PROFILE_STEP)
    origins = np.stack([centre[0] + xs, np.full_like(xs, centre[1]), np.full_like(xs, 1.0)], axis=1)
    hits, rays, _ = mesh.ray.intersects_location(origins, np.tile([0.0, 0.0, -1.0], (len(xs), 1)), multiple_hits=False)
    heights = np.full(len(xs), np.nan)
    heights[rays] = hits[:, 2]
    return heights.tolist()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--prefix", default="shape_bowl")
    parser.add_argument("--angle", type=float, default=90.0)
    args = parser.parse_args()
    pipeline = GraspPipeline("cpu", cell=SIM_CELL)
    intrinsics, sensor = CAMERAS["kinect"]
    for k, obj in enumerate(o for o in load_objects("val") if o.name.startswith(args.prefix)):
        world = World.build([obj])
        with DepthRenderer(world) as renderer:
            world.reset()
            world.park_hand()
            place_single(world, 0, 0.0)
            frame = capture(world, renderer, real_camera_pose(args.angle), intrinsics, np.random.default_rng([0, k]), sensor)
        true_mesh = obj.mesh.copy().apply_transform(world.object_pose(0))
        upright = obj.mesh.copy()
        upright.apply_translation(-np.r_[upright.bounds.mean(axis=0)[:2], upright.bounds[0, 2]])  # standing on the table at the origin
        located = locate(frame, SIM_CELL)
        regions = segment(located.points, frame.camera_pose[:3, 3])
        print(
            f"{obj.name}: {np.round(obj.mesh.extents * 100, 1)} cm, its z axis up {world.object_pose(0)[2, 2]:+.2f}; true mesh "
            f"as placed {'%d candidates, %d collision-free' % top_view_grasps(pipeline, true_mesh)}, "
            f"upright {'%d, %d' % top_view_grasps(pipeline, upright)}"
        )
        if not regions:
            print("  nothing segmented")
            continue
        completed = pipeline.completer.complete([located.points[regions[0]]], frame.camera_pose)[0].mesh
        profile = " ".join("-" if np.isnan(h) else f"{100 * h:.1f}" for h in height_profile(completed, world.object_pose(0)[:3, 3]))
        print(
            f"  completed: {np.round(completed.extents * 100, 1)} cm, {'%d candidates, %d collision-free' % top_view_grasps(pipeline, completed)}; "
            f"height across its middle (cm): {profile}"
        )


if __name__ == "__main__":
    main()
