"""Speed figures of the simulated world (medians over repeats; this machine is noisy):
ms per rendered 640x480 depth + mask frame (MuJoCo, and open3d ray casting for comparison),
ms of the Kinect sensor model, analytic-quality grasps scored per second, wall s per trial."""

from __future__ import annotations

import time

import numpy as np
import open3d as o3d

from scenegrasp.bench.planners import OraclePlanner
from scenegrasp.grasping.analytic import plan_on_meshes
from scenegrasp.objects import load_objects
from scenegrasp.sim.camera import KINECT, DepthRenderer, real_camera_pose
from scenegrasp.sim.scenes import capture, single_object_scene
from scenegrasp.sim.sensor import kinect_depth
from scenegrasp.sim.trial import run_trial


def _median_ms(fn, repeats: int) -> float:
    times = []
    for _ in range(repeats):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return 1000 * float(np.median(times))


def _open3d_depth_ms(mesh, pose, repeats: int) -> float:
    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(o3d.t.geometry.TriangleMesh.from_legacy(o3d.geometry.TriangleMesh(
        o3d.utility.Vector3dVector(mesh.vertices), o3d.utility.Vector3iVector(mesh.faces))))
    extrinsic = o3d.core.Tensor(np.linalg.inv(pose))
    K = o3d.core.Tensor(KINECT.K)

    def cast():
        rays = scene.create_rays_pinhole(K, extrinsic, KINECT.width, KINECT.height)
        ans = scene.cast_rays(rays)
        ans["t_hit"].numpy(), ans["geometry_ids"].numpy()

    return _median_ms(cast, repeats)


def run_speed(spec: str, repeats: int) -> dict:
    objects = load_objects(spec)
    render_ms, o3d_ms, sensor_ms, rates, trial_s, plan_s = [], [], [], [], [], []
    rng = np.random.default_rng(0)
    oracle = OraclePlanner(objects)
    for obj in objects:
        world = single_object_scene(obj, 0)
        pose = real_camera_pose(45)
        with DepthRenderer(world) as renderer:
            renderer.render(pose, KINECT)  # warm-up
            render_ms.append(_median_ms(lambda: renderer.render(pose, KINECT), repeats))
            depth, _ = renderer.render(pose, KINECT)
            frame = capture(world, renderer, pose, KINECT, rng)
        mesh = obj.mesh.copy()
        mesh.apply_transform(world.object_pose(0))
        o3d_ms.append(_open3d_depth_ms(mesh, pose, repeats))
        sensor_ms.append(_median_ms(lambda: kinect_depth(depth, KINECT, rng), max(3, repeats // 4)))
        t = time.perf_counter()
        grasps = plan_on_meshes([mesh], rng)
        rates.append(len(grasps) / (time.perf_counter() - t))
        t = time.perf_counter()
        best = oracle.plan(frame)
        plan_s.append(time.perf_counter() - t)
        if best:
            t = time.perf_counter()
            run_trial(world, best[0].pose, best[0].width)
            trial_s.append(time.perf_counter() - t)
    return {"objects": len(objects),
            "mujoco_depth_and_mask_ms_per_frame": float(np.median(render_ms)),
            "open3d_raycast_depth_ms_per_frame": float(np.median(o3d_ms)),
            "kinect_sensor_model_ms_per_frame": float(np.median(sensor_ms)),
            "analytic_quality_grasps_per_s": float(np.median(rates)),
            "oracle_planning_s": float(np.median(plan_s)),
            "trial_wall_s": float(np.median(trial_s)) if trial_s else None}
