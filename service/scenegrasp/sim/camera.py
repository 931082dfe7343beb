"""Cameras and depth rendering.

Rendering uses MuJoCo's own renderer (headless: MUJOCO_GL=egl, or osmesa) through the world's
one "virtual" camera, re-posed and re-focused per frame, so any pose and any pinhole intrinsics
work. Measured by ``scenegrasp speed`` on this machine's two CPU cores (median over the 13 dev
objects, 640x480, camera at 45 deg): MuJoCo 19.9 ms for depth plus the mask (two render passes),
open3d ray casting 7.3 ms for depth plus geometry ids in one pass. open3d is the faster; moving
the renderer to it (rebuilding its scene from the world's poses each frame) is open work, and
until then MuJoCo renders.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from scenegrasp.geometry import CV_TO_GL, camera_on_sphere, quat_xyzw, quat_xyzw_to_wxyz

# Kinect 360 depth camera (IR), 640x480; focal length from the OpenNI defaults (570.3 px).
KINECT_K = (570.3, 570.3, 319.5, 239.5, 640, 480)
REAL_CAMERA_DISTANCE = 0.95  # m, from the workspace centre: beyond the Kinect's 0.8 m minimum range


@dataclass(frozen=True)
class Intrinsics:
    """Pinhole intrinsics in pixels."""

    fx: float
    fy: float
    cx: float
    cy: float
    width: int
    height: int

    @property
    def K(self) -> np.ndarray:
        return np.array([[self.fx, 0, self.cx], [0, self.fy, self.cy], [0, 0, 1.0]])

    @classmethod
    def from_K(cls, K: np.ndarray, width: int, height: int) -> "Intrinsics":
        return cls(float(K[0, 0]), float(K[1, 1]), float(K[0, 2]), float(K[1, 2]), int(width), int(height))


KINECT = Intrinsics(*KINECT_K)


def real_camera_pose(angle_deg: float, target=(0.0, 0.0, 0.05), distance: float = REAL_CAMERA_DISTANCE,
                     azimuth: float = 0.0) -> np.ndarray:
    """Pose of the "real" camera viewing ``target`` at ``angle_deg`` to the table plane (90 = top)."""
    return camera_on_sphere(np.asarray(target, float), distance, np.deg2rad(angle_deg), azimuth)


class DepthRenderer:
    """Renders depth (H, W) float32 metres (0 = nothing) and object masks (H, W) int32
    (0 = background or table, i + 1 = object i) of a World through its virtual camera.

    Holds one MuJoCo renderer per image size; call ``close()`` (or use ``with``) when done.
    """

    def __init__(self, world):
        self.world = world
        self._renderers: dict[tuple[int, int], mujoco.Renderer] = {}
        model = world.model
        self._cam = model.camera("virtual").id
        self._option = mujoco.MjvOption()
        self._option.geomgroup[:] = 0
        self._option.geomgroup[0] = 1  # table, hand
        self._option.geomgroup[1] = 1  # object visual meshes
        body_to_obj = {model.body(f"obj{i}").id: i + 1 for i in range(len(world.objects))}
        self._geom_to_mask = np.array([body_to_obj.get(int(b), 0) for b in model.geom_bodyid] + [0], dtype=np.int32)

    def _renderer(self, width: int, height: int) -> mujoco.Renderer:
        key = (width, height)
        if key not in self._renderers:
            self._renderers[key] = mujoco.Renderer(self.world.model, height, width)
        return self._renderers[key]

    def _place_camera(self, pose: np.ndarray, intr: Intrinsics) -> None:
        model, c = self.world.model, self._cam
        model.cam_pos[c] = pose[:3, 3]
        model.cam_quat[c] = quat_xyzw_to_wxyz(quat_xyzw(pose[:3, :3] @ CV_TO_GL))
        # MuJoCo's intrinsics are lengths on a sensor of sensorsize; use 1 length unit per pixel.
        model.cam_resolution[c] = (intr.width, intr.height)
        model.cam_sensorsize[c] = (intr.width, intr.height)
        # its principal offset counts from the image centre with the opposite sign of OpenCV's (measured:
        # tests/test_frame.py checks rendered points against the true mesh for off-centre intrinsics)
        model.cam_intrinsic[c] = (intr.fx, intr.fy, intr.width / 2 - intr.cx, intr.height / 2 - intr.cy)
        mujoco.mj_camlight(model, self.world.data)

    def render(self, pose: np.ndarray, intr: Intrinsics) -> tuple[np.ndarray, np.ndarray]:
        """(depth, mask) seen from the OpenCV camera-to-world ``pose`` (4, 4) with ``intr``."""
        self._place_camera(pose, intr)
        r = self._renderer(intr.width, intr.height)
        r.enable_depth_rendering()
        r.update_scene(self.world.data, camera=self._cam, scene_option=self._option)
        depth = r.render().astype(np.float32).copy()
        r.disable_depth_rendering()
        r.enable_segmentation_rendering()
        r.update_scene(self.world.data, camera=self._cam, scene_option=self._option)
        seg = r.render()
        r.disable_segmentation_rendering()
        ids = seg[..., 0]
        geom_ids = np.where((seg[..., 1] == int(mujoco.mjtObj.mjOBJ_GEOM)) & (ids >= 0), ids, -1)
        mask = self._geom_to_mask[geom_ids]
        depth[(depth >= self.world.model.vis.map.zfar * self.world.model.stat.extent * 0.99) | (geom_ids < 0)] = 0.0
        return depth, mask

    def close(self) -> None:
        for r in self._renderers.values():
            r.close()
        self._renderers.clear()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


def backproject(depth: np.ndarray, intr: Intrinsics) -> np.ndarray:
    """(H, W) depth in metres -> (H, W, 3) points in the camera frame (zeros where no reading)."""
    v, u = np.indices(depth.shape, dtype=np.float32)
    z = np.nan_to_num(depth, nan=0.0)
    return np.stack([(u - intr.cx) * z / intr.fx, (v - intr.cy) * z / intr.fy, z], axis=-1)
