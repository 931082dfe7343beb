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
MIN_REGION_POINTS = 60
NESTED_FRACTION = 0.5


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


def _inside(hull, xy: np.ndarray) -> float:
    return float(np.mean(hull.find_simplex(xy) >= 0)) if hull is not None else 0.0


def _footprint(xy: np.ndarray):
    from scipy.spatial import Delaunay

    try:
        return Delaunay(xy)
    except Exception:  # collinear footprint: nothing nests in it
        return None


def _merge_nested(points: np.ndarray, regions: list[np.ndarray]) -> list[np.ndarray]:
    """Merge regions of which one lies mostly (NESTED_FRACTION) inside the other's footprint on
    the table (the convex hull of its xy), largest first: seen from above, a mug's floor and its
    rim are separate clusters in 3D but one object on the table."""
    merged: list[np.ndarray] = []
    hulls = []
    for region in sorted(regions, key=len, reverse=True):
        xy, hull = points[region, :2], _footprint(points[region, :2])
        for k, other in enumerate(hulls):
            if _inside(other, xy) >= NESTED_FRACTION or _inside(hull, points[merged[k], :2]) >= NESTED_FRACTION:
                merged[k] = np.concatenate([merged[k], region])
                hulls[k] = _footprint(points[merged[k], :2])
                break
        else:
            merged.append(region)
            hulls.append(hull)
    return merged


def segment(points: np.ndarray) -> list[np.ndarray]:
    """Indices of each object's points, largest first; every point in at most one region.

    Euclidean clusters (open3d DBSCAN, CLUSTER_EPS), clusters nested in a larger one's table
    footprint merged into it, then fragments under MIN_REGION_POINTS (too small to complete or
    grasp) and DBSCAN's noise points dropped."""
    if len(points) < CLUSTER_MIN_POINTS:
        return []
    cloud = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(points))
    labels = np.asarray(cloud.cluster_dbscan(eps=CLUSTER_EPS, min_points=CLUSTER_MIN_POINTS))
    regions = [np.flatnonzero(labels == k) for k in range(labels.max() + 1)] if labels.size and labels.max() >= 0 else []
    regions = _merge_nested(points, regions)
    return sorted((r for r in regions if len(r) >= MIN_REGION_POINTS), key=len, reverse=True)
