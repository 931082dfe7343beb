"""Perception: back-project a frame, crop it to the cell's workspace, find the table (given, or
estimated: core/cell.py), keep the points above it in the cell frame, and segment them into
objects.

Segmentation splits the cloud where neighbouring surface patches meet in a concave crease and
keeps convex and smooth connections (the local-convexity criterion of Stein et al., "Object
Partitioning using Local Convexity", CVPR 2014): two convex objects that touch meet in a
concave crease, while a box's edge is convex and a banana's inner side is smooth. On a VOXEL
grid of the points: normals (open3d, oriented towards the camera); supervoxels (k-means on
position and normal from a SEED_SPACING grid); an edge between two touching supervoxels when
their mean normals differ by less than SMOOTH_ANGLE, or when their connection is convex,
(n_j - n_i) . (c_j - c_i) / |c_j - c_i| >= -CONCAVITY for mean normals n and centroids c, and at
most MAX_CONCAVE_SHARE of the voxel pairs along their boundary are concave (one patch that
straddles a crease would otherwise join two objects); then connected components (scipy), and
segments under MIN_SEGMENT_POINTS joined to the neighbour they touch most. Regions nested in
another's footprint on the table are merged (a mug's floor seen through its opening), fragments
under MIN_REGION_POINTS dropped. The thresholds were chosen on clutter and single-object scenes
of validation objects (bench/segmentation.py), never on YCB. Written here because open3d has
Euclidean clustering (DBSCAN, which merges touching objects) but no convexity-based
segmentation, and PCL's LCCP has no maintained Python binding.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import open3d as o3d
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree

from scenegrasp.core.camera import backproject_valid
from scenegrasp.core.cell import Cell, Table, cell_frame, find_table
from scenegrasp.core.frame import Frame
from scenegrasp.core.geometry import invert, is_identity, transform_points

TABLE_MARGIN = 0.010  # m, points lower than this above the table are table (3 sigma of the Kinect at 1.2 m)
MAX_HEIGHT = 0.40  # m
VOXEL = 0.004  # m, grid the segmentation works on
NORMAL_RADIUS, NORMAL_NEIGHBOURS = 0.012, 30  # m, neighbourhood of a voxel's normal
EDGE_RADIUS = 0.0075  # m, voxels closer than this are neighbours (direct and diagonal grid neighbours)
VOXEL_CONCAVITY, MAX_CONCAVE_SHARE = 0.3, 0.3  # patches whose boundary voxels meet concavely this often are cut too
SMOOTH_ANGLE = np.deg2rad(10.0)  # patches whose normals differ less than this are connected whatever their convexity
SEED_SPACING = 0.02  # m, supervoxel seed grid
NORMAL_WEIGHT = 0.02  # m per unit of normal difference in the supervoxel distance
CONCAVITY = 0.0  # concave connections stronger than this are cut (unitless: normal difference along the step)
MIN_SEGMENT_POINTS = 200  # points; smaller segments join the neighbour they touch most (_absorb_small)
MIN_REGION_POINTS = 60
NESTED_FRACTION = 0.5


def world_points(frame: Frame) -> tuple[np.ndarray, np.ndarray]:
    """(N, 3) world points of every valid pixel and their (N, 2) pixel coordinates (row, col)."""
    pts, pixels = backproject_valid(frame.depth, frame.intrinsics)
    return transform_points(frame.camera_pose, pts.astype(np.float64)), pixels


@dataclass(frozen=True)
class Located:
    """A frame placed in its cell: ``points`` (N, 3) between TABLE_MARGIN and MAX_HEIGHT above the
    table inside the workspace, in the cell frame (table z = 0), and their ``pixels`` (N, 2);
    ``cell_pose`` (4, 4) T_world_cell; the ``table`` used; ``in_workspace``: readings in the workspace."""

    points: np.ndarray
    pixels: np.ndarray
    cell_pose: np.ndarray
    table: Table
    in_workspace: int


def locate(frame: Frame, cell: Cell) -> Located:
    """The frame's object points in ``cell`` (PlanInputError when its table cannot be found)."""
    pts, pix = world_points(frame)
    box = cell.box()
    inside = box.contains(pts)
    pts, pix = pts[inside], pix[inside]
    camera = frame.camera_pose[:3, 3]
    table = find_table(cell, pts, camera)
    pose = cell_frame(table, box, cell.robot_base)
    world_is_cell = is_identity(pose)
    height = pts[:, 2] if world_is_cell else pts @ pose[:3, 2] - pose[:3, 2] @ pose[:3, 3]
    keep = (height > TABLE_MARGIN) & (height < MAX_HEIGHT)
    pts = pts[keep] if world_is_cell else transform_points(invert(pose), pts[keep])
    return Located(pts, pix[keep], pose, table, int(inside.sum()))


def object_points(frame: Frame, cell: Cell) -> tuple[np.ndarray, np.ndarray]:
    """(points (N, 3) in the cell frame, pixels (N, 2)) above the table inside the workspace."""
    located = locate(frame, cell)
    return located.points, located.pixels


def _inside(hull, xy: np.ndarray, samples: int = 200) -> float:
    """Fraction of (about ``samples`` of) the (N, 2) points ``xy`` inside the footprint ``hull``."""
    return float(np.mean(hull.find_simplex(xy[:: max(1, len(xy) // samples)]) >= 0)) if hull is not None else 0.0


def _footprint(xy: np.ndarray):
    """Triangulation of the convex hull of (N, 2) points, or None where they are collinear."""
    from scipy.spatial import ConvexHull, Delaunay

    try:
        return Delaunay(xy[ConvexHull(xy).vertices])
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


def _cell_keys(points: np.ndarray, size: float) -> np.ndarray:
    """(N,) one integer per grid cell of ``size`` m (the workspace spans far fewer than 2**20 cells a side)."""
    cells = np.floor(points / size).astype(np.int64)
    cells -= cells.min(axis=0)
    return (cells[:, 0] << 40) | (cells[:, 1] << 20) | cells[:, 2]


def _label_means(values: np.ndarray, labels: np.ndarray, n: int) -> tuple[np.ndarray, np.ndarray]:
    """(n, D) mean of the rows of ``values`` (N, D) carrying each label 0..n-1 (zeros where none
    does) and (n,) how many carry it."""
    sums = np.zeros((n, values.shape[1]))
    np.add.at(sums, labels, values)
    counts = np.bincount(labels, minlength=n)
    return sums / np.maximum(counts, 1)[:, None], counts


def _voxels(points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(V, 3) mean point of each occupied VOXEL cell and (N,) the cell of every point."""
    keys, cell = np.unique(_cell_keys(points, VOXEL), return_inverse=True)
    return _label_means(points, cell, len(keys))[0], cell


def _supervoxels(centres: np.ndarray, normals: np.ndarray, iterations: int = 4) -> np.ndarray:
    """(V,) supervoxel of each voxel: k-means on position and normal (metres, and normals scaled
    by NORMAL_WEIGHT), seeded on a SEED_SPACING grid, so that a patch does not straddle a crease."""
    features = np.hstack([centres, NORMAL_WEIGHT * normals])
    _, first = np.unique(_cell_keys(centres, SEED_SPACING), return_index=True)
    seeds = features[first]
    for _ in range(iterations):
        means, counts = _label_means(features, cKDTree(seeds).query(features)[1], len(seeds))
        seeds = means[counts > 0]
    return cKDTree(seeds).query(features)[1]


def _convexity(positions: np.ndarray, normals: np.ndarray, pairs: np.ndarray) -> np.ndarray:
    """(P,) (n_j - n_i) . (p_j - p_i) / |p_j - p_i| of each pair (i, j): > 0 convex, < 0 concave."""
    step = positions[pairs[:, 1]] - positions[pairs[:, 0]]
    step /= np.maximum(np.linalg.norm(step, axis=1, keepdims=True), 1e-12)
    return np.sum((normals[pairs[:, 1]] - normals[pairs[:, 0]]) * step, axis=1)


def convex_components(points: np.ndarray, viewpoint: np.ndarray) -> np.ndarray:
    """(N,) component label of each point: supervoxels connected where the surface between them
    is convex or smooth (module doc)."""
    centres, cell = _voxels(points)
    cloud = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(centres))
    cloud.estimate_normals(o3d.geometry.KDTreeSearchParamHybrid(radius=NORMAL_RADIUS, max_nn=NORMAL_NEIGHBOURS))
    cloud.orient_normals_towards_camera_location(np.asarray(viewpoint, float))
    normals = np.asarray(cloud.normals)
    patch = _supervoxels(centres, normals)
    n = patch.max() + 1
    middle = _label_means(centres, patch, n)[0]
    normal = _label_means(normals, patch, n)[0]
    normal /= np.maximum(np.linalg.norm(normal, axis=1, keepdims=True), 1e-12)
    touching = cKDTree(centres).query_pairs(EDGE_RADIUS, output_type="ndarray")
    touching = touching[patch[touching[:, 0]] != patch[touching[:, 1]]]
    keys, boundary = np.unique(np.sort(patch[touching], axis=1) @ np.array([n, 1]), return_inverse=True)
    pairs = np.stack([keys // n, keys % n], axis=1)
    concave_share = np.bincount(boundary, _convexity(centres, normals, touching) < -VOXEL_CONCAVITY) / np.bincount(boundary)
    smooth = np.sum(normal[pairs[:, 0]] * normal[pairs[:, 1]], axis=1) >= np.cos(SMOOTH_ANGLE)
    convex = (_convexity(middle, normal, pairs) >= -CONCAVITY) & (concave_share <= MAX_CONCAVE_SHARE)
    keep = pairs[smooth | convex]
    graph = coo_matrix((np.ones(len(keep)), (keep[:, 0], keep[:, 1])), shape=(n,) * 2)
    _, labels = connected_components(graph, directed=False)
    voxel_labels = labels[patch]
    return _absorb_small(voxel_labels[cell], voxel_labels[touching])


def _absorb_small(labels: np.ndarray, touching: np.ndarray, min_points: int | None = None) -> np.ndarray:
    """(N,) point labels with every segment of fewer than ``min_points`` (default
    MIN_SEGMENT_POINTS) points joined, smallest first, to the segment it shares the most touching
    voxel pairs with (``touching`` (P, 2) the segment labels of touching voxels), as PCL's LCCP
    does with its minimum segment size: a noisy rim or a dent otherwise cuts a fragment off a
    single object, and the fragment is planned for as an object of its own."""
    min_points = MIN_SEGMENT_POINTS if min_points is None else min_points
    labels, touching = labels.copy(), touching[touching[:, 0] != touching[:, 1]]
    sizes = np.bincount(labels)
    while True:
        order = np.argsort(sizes, kind="stable")
        small = order[(sizes[order] > 0) & (sizes[order] < min_points) & np.isin(order, touching)]
        if not len(small):
            return labels
        small = small[0]
        rows = (touching == small).any(axis=1)
        others = touching[rows].sum(axis=1) - small
        target = np.bincount(others).argmax()
        labels[labels == small] = target
        sizes[target], sizes[small] = sizes[target] + sizes[small], 0
        touching[touching == small] = target
        touching = touching[touching[:, 0] != touching[:, 1]]


def touching_groups(points: np.ndarray, regions: list[np.ndarray]) -> np.ndarray:
    """(R,) group of each region: regions whose points come within EDGE_RADIUS of each other
    (on the VOXEL grid), directly or through others, share a group. Segmentation cuts at concave
    creases, so one object may be several regions (a drill's handle and body); a group is what a
    grasp on any of its regions may lift."""
    labels = np.full(len(points), -1)
    for k, region in enumerate(regions):
        labels[region] = k
    inside = labels >= 0
    centres, cell = _voxels(points[inside])
    voxel_label = np.zeros(len(centres), int)
    voxel_label[cell] = labels[inside]
    pairs = voxel_label[cKDTree(centres).query_pairs(EDGE_RADIUS, output_type="ndarray")].reshape(-1, 2)
    graph = coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(len(regions),) * 2)
    return connected_components(graph, directed=False)[1]


def mask_regions(segmask: np.ndarray, pixels: np.ndarray) -> list[np.ndarray]:
    """Indices of each object's points from an instance mask instead of ``segment``: ``segmask``
    (H, W) int, 0 the background, one label per object (the simulator's true mask); ``pixels``
    (N, 2) the points' (row, column). Regions of MIN_REGION_POINTS or more, largest first."""
    if segmask is None:
        raise ValueError("segmentation 'mask' needs the frame's segmask (an instance mask the size of the depth image)")
    labels = segmask[pixels[:, 0], pixels[:, 1]]
    regions = [np.flatnonzero(labels == k) for k in np.unique(labels) if k > 0]
    return sorted((r for r in regions if len(r) >= MIN_REGION_POINTS), key=len, reverse=True)


def mask_labels(segmask: np.ndarray, pixels: np.ndarray, regions: list[np.ndarray]) -> list[int]:
    """The mask label of each of mask_regions' ``regions`` (one label per region)."""
    return [int(segmask[tuple(pixels[r[0]])]) for r in regions]


def segment(points: np.ndarray, viewpoint: np.ndarray) -> list[np.ndarray]:
    """Indices of each object's points (``points`` (N, 3) world, m; ``viewpoint`` (3,) the camera
    position), largest first; every point in at most one region (module doc)."""
    if len(points) < MIN_REGION_POINTS:
        return []
    labels = convex_components(points, viewpoint)
    order = np.argsort(labels, kind="stable")
    regions = np.split(order, np.flatnonzero(np.diff(labels[order])) + 1)
    regions = _merge_nested(points, [r for r in regions if len(r) >= MIN_REGION_POINTS // 4])
    return sorted((r for r in regions if len(r) >= MIN_REGION_POINTS), key=len, reverse=True)
