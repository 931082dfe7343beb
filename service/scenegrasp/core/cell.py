"""The robot cell a plan is made in, and the frame the planner works in.

A ``Cell`` says where the robot base is (T_world_base; default the identity: the world is the
robot base frame, as on a real Franka controller), where the table is (a height, a plane, or
"auto": estimated from the depth), which box of space holds the objects (default: the region in
front of the base that a Franka arm reaches above a table, DEFAULT_WORKSPACE in the base frame),
and which arm (panda or fr3) checks reach.

The planner never works in the world frame itself: ``cell_frame`` gives the *cell frame*, z the
table's normal (up), origin the workspace centre dropped onto the table, y the robot's forward
direction along the table (from the base towards the workspace centre), and every stage runs in
it (table at z = 0, virtual views placed around the objects relative to the table and the robot).
So no answer depends on which world frame the caller chose; the grasps are turned back into the
world at the end. The simulated benchmark's cell (table top z = 0, workspace at the origin, the
base 60 cm behind it on -y facing +y) has the identity as its cell frame.

The table estimate ("auto"): RANSAC plane fits (open3d's segment_plane, seeded, so the same
points give the same plane) on an evenly strided subset of the workspace's points, inliers
counted on all of them; of the planes within MAX_TABLE_TILT of
the world's up (z) direction with at least MIN_TABLE_POINTS inliers, the lowest one that holds at
least LOWER_PLANE_SHARE of the largest one's inliers (a big box top is not the table), refined by a
least-squares fit to its inliers and turned to face the camera.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.spatial.transform import Rotation

from scenegrasp.core.geometry import invert, make_pose, quat_xyzw, transform_points

ROBOTS = ("panda", "fr3")
DEFAULT_WORKSPACE = ((0.2, -0.5, -0.4), (0.9, 0.5, 0.7))  # m, (min, max) in the robot base frame
MAX_TABLE_TILT = np.deg2rad(30.0)  # planes steeper than this to the world's xy plane are not tables
TABLE_DISTANCE = 0.008  # m, RANSAC inlier distance (the Kinect's noise at 1.2 m is 3-4 mm)
MIN_TABLE_POINTS = 500
LOWER_PLANE_SHARE = 0.2
TABLE_CANDIDATES = 4  # RANSAC rounds, each on the points the planes found before left over
RANSAC_ITERATIONS = 200
RANSAC_POINTS = 5000  # the fits run on about this many of the workspace's points, the inliers are counted on all


class PlanInputError(ValueError):
    """A plan's input that cannot be right: ``field`` names it (e.g. "camera_pose", "cell.table")."""

    def __init__(self, field: str, message: str):
        super().__init__(f"{field}: {message}")
        self.field, self.message = field, message


@dataclass(frozen=True)
class Box:
    """An oriented box: ``pose`` (4, 4) box-to-world, ``lo`` and ``hi`` (3,) m its corners in the box frame."""

    pose: np.ndarray
    lo: np.ndarray
    hi: np.ndarray

    def contains(self, points: np.ndarray) -> np.ndarray:
        """(N,) bool: which world points (N, 3) lie strictly inside."""
        local = transform_points(invert(self.pose), points) if not np.array_equal(self.pose, np.eye(4)) else points
        return np.all((local > self.lo) & (local < self.hi), axis=1)

    @property
    def centre(self) -> np.ndarray:
        """(3,) m, the box centre in the world."""
        return transform_points(self.pose, ((self.lo + self.hi) / 2)[None])[0]


@dataclass(frozen=True)
class Table:
    """The support plane: ``plane`` (4,) [a, b, c, d] with a x + b y + c z + d = 0 in the world,
    unit normal towards the camera; ``source`` "auto", "height" or "plane"; for "auto" the RANSAC
    inliers and their RMS distance (m)."""

    plane: np.ndarray
    source: str
    inliers: int = 0
    rms_m: float = 0.0

    def to_dict(self) -> dict:
        """The answer's ``diagnostics.table`` (tilt_deg: the normal's angle to the world's z)."""
        return {"plane": [float(v) for v in self.plane], "source": self.source, "inlier_count": self.inliers,
                "rms_m": round(self.rms_m, 5), "tilt_deg": round(float(np.degrees(np.arccos(np.clip(self.plane[2], -1, 1)))), 3)}


@dataclass(frozen=True)
class Cell:
    """robot_base (4, 4) T_world_base; table "auto", a height z (m) or a plane (a, b, c, d) with its
    normal up; workspace a Box (None: DEFAULT_WORKSPACE in the robot base frame); robot panda or fr3."""

    robot_base: np.ndarray = field(default_factory=lambda: np.eye(4))
    table: str | float | tuple = "auto"
    workspace: Box | None = None
    robot: str = "panda"

    def box(self) -> Box:
        if self.workspace is not None:
            return self.workspace
        lo, hi = DEFAULT_WORKSPACE
        return Box(np.asarray(self.robot_base, float), np.array(lo), np.array(hi))

    def moved(self, world_change: np.ndarray) -> Cell:
        """The same cell described in a new world frame, x_new = ``world_change`` (4, 4) @ x_old."""
        w = np.asarray(world_change, float)
        table = self.table
        if not isinstance(table, str):
            plane = np.array([0.0, 0.0, 1.0, -float(table)]) if np.isscalar(table) else np.asarray(table, float)
            normal = w[:3, :3] @ plane[:3]
            table = tuple(np.r_[normal, plane[3] - normal @ w[:3, 3]].tolist())
        workspace = None if self.workspace is None else Box(w @ self.workspace.pose, self.workspace.lo, self.workspace.hi)
        return Cell(w @ self.robot_base, table, workspace, self.robot)

    def to_dict(self) -> dict:
        """The JSON form of the wire's ``cell`` (docs/conventions.md), which cell files use too."""
        out: dict = {"robot_base": pose_dict(self.robot_base), "robot": self.robot}
        if isinstance(self.table, str):
            out["table"] = self.table
        elif np.isscalar(self.table):
            out["table"] = {"height_m": float(self.table)}
        else:
            out["table"] = {"plane": [float(v) for v in self.table]}
        if self.workspace is not None:
            out["workspace"] = {"min_m": self.workspace.lo.tolist(), "max_m": self.workspace.hi.tolist(),
                                "pose": pose_dict(self.workspace.pose)}
        return out

    @classmethod
    def from_dict(cls, data: dict) -> Cell:
        """A cell from its JSON form (checked at the wire: api/schemas.py CellModel)."""
        table = data.get("table", "auto")
        if isinstance(table, dict):
            table = float(table["height_m"]) if "height_m" in table else tuple(float(v) for v in table["plane"])
        workspace = data.get("workspace")
        if workspace is not None:
            pose = pose_matrix(workspace["pose"]) if workspace.get("pose") else np.eye(4)
            workspace = Box(pose, np.asarray(workspace["min_m"], float), np.asarray(workspace["max_m"], float))
        base = pose_matrix(data["robot_base"]) if data.get("robot_base") else np.eye(4)
        return cls(base, table, workspace, data.get("robot", "panda"))


def pose_dict(pose: np.ndarray) -> dict:
    """(4, 4) rigid transform -> the wire's Pose {position_m, orientation_xyzw}."""
    return {"position_m": np.asarray(pose)[:3, 3].tolist(), "orientation_xyzw": quat_xyzw(np.asarray(pose)[:3, :3]).tolist()}


def pose_matrix(pose: dict) -> np.ndarray:
    """The wire's Pose -> (4, 4); the identity exactly for the identity quaternion and a zero position."""
    q = np.asarray(pose["orientation_xyzw"], float)
    rotation = np.eye(3) if np.array_equal(q, [0, 0, 0, 1]) else Rotation.from_quat(q).as_matrix()
    return make_pose(rotation, np.asarray(pose["position_m"], float))


def find_table(cell: Cell, points: np.ndarray, camera_position: np.ndarray) -> Table:
    """The support plane of ``cell``: given, or estimated from the workspace's world points (N, 3).
    PlanInputError when the camera is under the given plane, or when no plane is found."""
    if isinstance(cell.table, str):
        return _estimate_table(points, camera_position)
    plane = np.array([0.0, 0.0, 1.0, -float(cell.table)]) if np.isscalar(cell.table) else np.asarray(cell.table, float)
    plane = plane / np.linalg.norm(plane[:3])
    if plane[:3] @ camera_position + plane[3] <= 0:
        raise PlanInputError("cell.table", f"the camera at {np.round(camera_position, 3).tolist()} m is not above the table plane "
                                           f"{np.round(plane, 4).tolist()}: is the plane's normal up, and the camera pose camera-to-world?")
    return Table(plane, "height" if np.isscalar(cell.table) else "plane")


def _estimate_table(points: np.ndarray, camera_position: np.ndarray) -> Table:
    import open3d as o3d

    sample = points[:: max(1, len(points) // RANSAC_POINTS)]  # an evenly strided subset: the same points give the same plane
    candidates, rest = [], np.arange(len(sample))
    o3d.utility.random.seed(0)
    for _ in range(TABLE_CANDIDATES):
        if len(rest) < 3:
            break
        cloud = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(sample[rest]))
        _, found = cloud.segment_plane(TABLE_DISTANCE, 3, RANSAC_ITERATIONS)
        found = rest[np.asarray(found, int)]
        plane = _refined(sample[found], camera_position)
        inliers = np.flatnonzero(np.abs(points @ plane[:3] + plane[3]) < TABLE_DISTANCE)
        if len(inliers) >= MIN_TABLE_POINTS and np.arccos(min(1.0, abs(plane[2]))) <= MAX_TABLE_TILT and plane[2] > 0:
            plane = _refined(points[inliers], camera_position)
            candidates.append((plane, inliers))
        rest = np.setdiff1d(rest, found, assume_unique=True)
    if not candidates:
        raise PlanInputError("camera_pose", f"no table in the workspace: no plane of {MIN_TABLE_POINTS} or more points within "
                                            f"{np.degrees(MAX_TABLE_TILT):.0f} deg of level below the camera among the "
                                            f"{len(points)} points there. Is the camera pose camera-to-world with OpenCV axes "
                                            "(x right, y down, z forward), in the frame of the workspace (default: the robot base)?")
    largest = max(len(i) for _, i in candidates)
    centre = points.mean(axis=0)
    usable = [(p, i) for p, i in candidates if len(i) >= LOWER_PLANE_SHARE * largest]
    plane, inliers = min(usable, key=lambda c: -(c[0][:3] @ centre + c[0][3]))  # lowest: the centre highest above it
    rms = float(np.sqrt(np.mean((points[inliers] @ plane[:3] + plane[3]) ** 2)))
    return Table(plane, "auto", len(inliers), rms)


def _refined(points: np.ndarray, camera_position: np.ndarray) -> np.ndarray:
    """Least-squares plane [a, b, c, d] through (N, 3) points, unit normal towards the camera."""
    centre = points.mean(axis=0)
    offsets = points - centre
    normal = np.linalg.eigh(offsets.T @ offsets)[1][:, 0]  # the direction of least spread
    if normal @ (camera_position - centre) < 0:
        normal = -normal
    return np.r_[normal, -normal @ centre]


def cell_frame(table: Table, box: Box, robot_base: np.ndarray, camera_position: np.ndarray) -> np.ndarray:
    """(4, 4) T_world_cell: z the table's normal, origin the workspace centre dropped onto the
    table, y the robot's forward direction along the table (base towards the workspace centre;
    from the camera where the base stands over the centre)."""
    z = table.plane[:3]
    centre = box.centre
    origin = centre - (z @ centre + table.plane[3]) * z
    for start in (np.asarray(robot_base)[:3, 3], camera_position, centre - np.array([0.0, 1.0, 0.0])):
        forward = (origin - start) - ((origin - start) @ z) * z
        if np.linalg.norm(forward) > 0.05:
            break
    y = forward / np.linalg.norm(forward)
    pose = np.eye(4)
    pose[:3, 0], pose[:3, 1], pose[:3, 2], pose[:3, 3] = np.cross(y, z), y, z, origin
    return pose
