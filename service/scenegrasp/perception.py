"""Perception: back-project a frame, crop it to the workspace, remove the table plane using the
known camera pose, and segment the remaining points into objects (Euclidean clustering with
open3d's DBSCAN)."""

from __future__ import annotations

import numpy as np
import open3d as o3d

from scenegrasp.frame import Frame
from scenegrasp.geometry import transform_points
from scenegrasp.sim.camera import backproject

WORKSPACE_HALF = 0.25  # m, square around the world origin kept for planning
TABLE_MARGIN = 0.010  # m, points lower than this above the table are table (3 sigma of the Kinect at 1.2 m)
MAX_HEIGHT = 0.40  # m
CLUSTER_EPS, CLUSTER_MIN_POINTS = 0.012, 30


def world_points(frame: Frame) -> tuple[np.ndarray, np.ndarray]:
    """(N, 3) world points of every valid pixel and their (N, 2) pixel coordinates (row, col)."""
    pts = backproject(frame.depth, frame.intrinsics)
    valid = frame.depth > 0
    return transform_points(frame.camera_pose, pts[valid].astype(np.float64)), np.argwhere(valid)


def object_points(frame: Frame, table_z: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """World points above the table inside the workspace, with their pixels."""
    pts, pix = world_points(frame)
    keep = ((np.abs(pts[:, 0]) < WORKSPACE_HALF) & (np.abs(pts[:, 1]) < WORKSPACE_HALF)
            & (pts[:, 2] > table_z + TABLE_MARGIN) & (pts[:, 2] < table_z + MAX_HEIGHT))
    return pts[keep], pix[keep]


def segment(points: np.ndarray) -> list[np.ndarray]:
    """Indices of each object's points, largest first; every point in at most one region
    (DBSCAN noise points are dropped)."""
    if len(points) < CLUSTER_MIN_POINTS:
        return []
    cloud = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(points))
    labels = np.asarray(cloud.cluster_dbscan(eps=CLUSTER_EPS, min_points=CLUSTER_MIN_POINTS))
    regions = [np.flatnonzero(labels == k) for k in range(labels.max() + 1)] if labels.size and labels.max() >= 0 else []
    return sorted(regions, key=len, reverse=True)
