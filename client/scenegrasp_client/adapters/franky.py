"""A Franka Panda through franky (https://github.com/TimSchneider42/franky), the real robot's adapter.

Never run: there is no robot here (franky needs libfranka and a real-time kernel), and the calls
below were written from memory of franky's API, not checked against its documentation; check
them on the robot PC before trusting this adapter. ``world_to_base`` (4, 4) maps the planner's world frame into the robot base frame
(identity when the planner was told the robot base is the world origin). The planner's TCP frame
is the Franka Hand's TCP frame (z approach, y finger motion), 103.4 mm past the flange, which is
franky's default end effector.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from scenegrasp_client.franka import READY_JOINTS

GRASP_FORCE = 20.0  # N
GRIPPER_SPEED = 0.05  # m/s


class FrankyAdapter:
    def __init__(self, robot_ip: str, world_to_base: np.ndarray | None = None, relative_dynamics: float = 0.1,
                 home_joints=READY_JOINTS):
        import franky

        self.franky = franky
        self.robot = franky.Robot(robot_ip)
        self.robot.relative_dynamics_factor = relative_dynamics
        self.gripper = franky.Gripper(robot_ip)
        self.world_to_base = np.eye(4) if world_to_base is None else np.asarray(world_to_base, float)
        self.home_joints = list(home_joints)

    def _affine(self, tcp_pose: np.ndarray):
        pose = self.world_to_base @ np.asarray(tcp_pose, float)
        return self.franky.Affine(pose[:3, 3].tolist(), Rotation.from_matrix(pose[:3, :3]).as_quat().tolist())

    def open_gripper(self, width: float) -> None:
        self.gripper.move(float(width), GRIPPER_SPEED)

    def move_to(self, tcp_pose: np.ndarray) -> bool:
        try:
            self.robot.move(self.franky.CartesianMotion(self._affine(tcp_pose)))
            return True
        except Exception:  # franky raises on unreachable targets and reflex stops
            self.robot.recover_from_errors()
            return False

    def close_gripper(self) -> bool:
        return bool(self.gripper.grasp(0.0, GRIPPER_SPEED, GRASP_FORCE, epsilon_outer=1.0))

    def move_home(self) -> None:
        self.robot.move(self.franky.JointMotion(self.home_joints))
