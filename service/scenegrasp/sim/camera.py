"""Cameras and depth rendering.

Two renderers, each used where it is the faster (measured on this machine's two CPU cores,
640x480, camera at 45 deg, medians over the 13 dev objects, `scenegrasp speed`):
- ``DepthRenderer``: MuJoCo's renderer (headless: MUJOCO_GL=egl, or osmesa) through the world's
  one "virtual" camera, re-posed and re-focused per frame, so any pose and any pinhole
  intrinsics work: 19.9 ms for depth plus the mask (two render passes), on a world whose
  objects move between frames (trials, clutter clearing).
- ``raycast_depth``: open3d ray casting, 7.3 ms for depth plus geometry ids in one pass, but
  its scene must be rebuilt whenever an object moves (about 18 ms per 16k-triangle YCB mesh),
  so it serves static scenes seen from many cameras: the grasp network's training views and the
  pipeline's views of an estimated scene.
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


def pixel_rays(pose: np.ndarray, intr: Intrinsics) -> np.ndarray:
    """(H * W, 6) world-frame rays (origin, direction) of every pixel, row-major; each direction
    has unit length along the optical axis, so a ray's hit distance is the pixel's depth."""
    v, u = np.indices((intr.height, intr.width), dtype=np.float64)
    dirs = np.stack([(u - intr.cx) / intr.fx, (v - intr.cy) / intr.fy, np.ones_like(u)], axis=-1).reshape(-1, 3)
    dirs = dirs @ pose[:3, :3].T
    return np.hstack([np.broadcast_to(pose[:3, 3], dirs.shape), dirs]).astype(np.float32)


def raycast_depth(raycaster, pose: np.ndarray, intr: Intrinsics) -> tuple[np.ndarray, np.ndarray]:
    """Depth (H, W) float32 m (0 = nothing) and geometry ids (H, W) int64 (-1 = nothing) seen
    through ``intr`` from ``pose`` in an open3d ``t.geometry.RaycastingScene``."""
    import open3d as o3d

    ans = raycaster.cast_rays(o3d.core.Tensor(pixel_rays(pose, intr)))
    t = ans["t_hit"].numpy().reshape(intr.height, intr.width)
    ids = ans["geometry_ids"].numpy().astype(np.int64).reshape(intr.height, intr.width)
    hit = np.isfinite(t)
    return np.where(hit, t, 0.0).astype(np.float32), np.where(hit, ids, -1)


def table_triangles(half: float = 1.0):
    """The table top z = 0 as a square of side 2 ``half`` m, an open3d tensor TriangleMesh for ray casting."""
    import open3d as o3d

    mesh = o3d.t.geometry.TriangleMesh()
    mesh.vertex.positions = o3d.core.Tensor(np.array([[-half, -half, 0], [half, -half, 0], [half, half, 0],
                                                      [-half, half, 0]], np.float32))
    mesh.triangle.indices = o3d.core.Tensor(np.array([[0, 1, 2], [0, 2, 3]], np.int32))
    return mesh
