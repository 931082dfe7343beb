"""The simulated world behind the robot client's MotionAdapter interface (scenegrasp_client.motion).

The floating Franka Hand of sim/world.py stands in for the arm: the first move to a pose whose
orientation differs from the hand's current base (other than a turn about the approach) puts
the hand there directly, as an arm's free-space motion would, and fails if the hand would be in
collision there; every later move is a straight-line motion of the hand's slide and roll joints
under their position actuators, with physics, so grasped objects can slip and fall.
"""

from __future__ import annotations

import mujoco
import numpy as np

from scenegrasp.core import hand
from scenegrasp.core.geometry import invert
from scenegrasp.sim.trial import MOVE_SPEED, Motion, held_object
from scenegrasp.sim.world import HAND_JOINTS, World


class SimAdapter:
    def __init__(self, world: World):
        self.world = world
        self.base: np.ndarray | None = None
        self.motion = Motion(world)
        self.opening = hand.MAX_OPENING

    def open_gripper(self, width: float) -> None:
        self.opening = float(np.clip(width, 0.0, hand.MAX_OPENING))
        self.world.data.actuator("gripper").ctrl = self.opening / 2
        if self.base is not None:
            self.motion.hold(0.3)

    def move_to(self, tcp_pose: np.ndarray) -> bool:
        tcp_pose = np.asarray(tcp_pose, float)
        if self.base is None or not np.allclose(self.base[:3, 2], tcp_pose[:3, 2], atol=1e-6):
            self.base = tcp_pose.copy()
            self.world.set_hand_base(tcp_pose, self.opening)
            mujoco.mj_forward(self.world.model, self.world.data)
            if self.world.hand_contacts():
                self.move_home()
                return False
            return True
        local = invert(self.base) @ tcp_pose
        roll = float(np.arctan2(local[1, 0], local[0, 0]))
        target = np.r_[local[:3, 3], roll]
        current = np.array([self.world.data.joint(n).qpos[0] for n in HAND_JOINTS])
        self.motion.run(target, max(np.linalg.norm(target[:3] - current[:3]) / MOVE_SPEED, 0.1))
        self.motion.hold(0.3)
        return self.world.table_geom not in {other for _, other in self.world.hand_contacts()}

    def close_gripper(self, width: float) -> bool:
        """Squeeze with the full finger force (``width``, the planned width, is not needed: the
        simulator knows what the fingers touch)."""
        self.world.data.actuator("gripper").ctrl = -hand.MAX_OPENING / 2
        self.motion.hold(0.6)
        return self.holding()

    def holding(self) -> bool:
        return held_object(self.world) is not None

    def move_home(self) -> None:
        self.base = None
        self.world.park_hand()
