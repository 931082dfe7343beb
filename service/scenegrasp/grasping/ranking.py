"""Ranking: drop grasps the hand cannot take in the estimated scene or the arm cannot reach, sort by quality.

- Collision: the open hand swept from its pre-grasp pose (grasping/analytic.collision_free)
  against every completed mesh and the table.
- Reach: inverse kinematics of a Franka Panda (pybullet_data's franka_panda URDF, Apache-2.0,
  joint limits from the URDF) at its base pose (default: 60 cm behind the workspace centre on
  the -y side, facing +y); a grasp is reachable when an IK solution within the joint limits puts
  the TCP within REACH_TOLERANCE of the grasp (position) and REACH_ANGLE_TOLERANCE (orientation). The parallel jaw is symmetric, so a grasp turned by half
  a turn about its approach is the same grasp: both are tried. The TCP sits TCP_OFFSET along the
  hand's z axis from the ``panda_hand`` link (the Franka Hand's documented 103.4 mm flange-to-TCP).
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from scenegrasp.geometry import quat_xyzw
from scenegrasp.grasping.grasp import Grasp

TCP_OFFSET = 0.1034  # m, panda_hand (flange) to TCP
REACH_TOLERANCE = 0.005  # m
REACH_ANGLE_TOLERANCE = np.deg2rad(3.0)
DEFAULT_BASE = np.array([[0.0, -1, 0, 0], [1, 0, 0, -0.6], [0, 0, 1, 0], [0, 0, 0, 1]])  # 60 cm behind the workspace centre (-y), facing +y
READY = [0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785]  # the Panda's "ready" joint configuration (rad)
FLIP = np.diag([-1.0, -1.0, 1.0])  # half a turn about the approach (z)
EXTRA_SEEDS = 12


class PandaReach:
    """Inverse kinematics of a Panda arm whose base sits at ``base_pose`` (4, 4) in the world."""

    def __init__(self, base_pose: np.ndarray = DEFAULT_BASE):
        import pybullet as pb
        import pybullet_data

        self.pb = pb
        self.client = pb.connect(pb.DIRECT)
        self.base_pose = np.asarray(base_pose, float)
        self.robot = pb.loadURDF(f"{pybullet_data.getDataPath()}/franka_panda/panda.urdf",
                                 basePosition=self.base_pose[:3, 3].tolist(),
                                 baseOrientation=quat_xyzw(self.base_pose[:3, :3]).tolist(),
                                 useFixedBase=True, physicsClientId=self.client)
        names = [pb.getJointInfo(self.robot, j, physicsClientId=self.client)[12].decode()
                 for j in range(pb.getNumJoints(self.robot, physicsClientId=self.client))]
        self.hand = names.index("panda_hand")
        self.arm = [j for j in range(7)]
        info = [pb.getJointInfo(self.robot, j, physicsClientId=self.client) for j in self.arm]
        self.lower = np.array([i[8] for i in info])
        self.upper = np.array([i[9] for i in info])

    def close(self) -> None:
        self.pb.disconnect(self.client)

    def _hand_pose(self, q: np.ndarray) -> tuple[np.ndarray, Rotation]:
        """Forward kinematics: (position (3,), orientation) of the hand link frame at joint angles ``q``;
        also keeps the frame origin in the link's centre-of-mass frame (where pybullet's Jacobian is taken)."""
        for j, qj in zip(self.arm, q):
            self.pb.resetJointState(self.robot, j, qj, physicsClientId=self.client)
        state = self.pb.getLinkState(self.robot, self.hand, computeForwardKinematics=True, physicsClientId=self.client)
        self._origin_in_com = Rotation.from_quat(state[1]).inv().apply(np.subtract(state[4], state[0]))
        return np.array(state[4]), Rotation.from_quat(state[5])

    def _solve(self, hand_pose: np.ndarray, hint: np.ndarray | None = None, iterations: int = 40,
               damping: float = 0.05) -> np.ndarray | None:
        """Joint angles within the limits putting the hand link at ``hand_pose``, or None.

        pybullet's own IK does not keep to the joint limits (seen here: it answered joint 2 at
        2.92 rad for a limit of 1.83), so this is a damped least-squares iteration on pybullet's
        forward kinematics and Jacobian, clamped to the limits at every step, from several seeds:
        ``hint`` (the solution of a neighbouring grasp), the ready pose, pybullet's (clamped)
        answer, and EXTRA_SEEDS fixed random configurations (a far-tilted hand, e.g. approaching
        30 deg above the table, is found only from some starts)."""
        pb, c = self.pb, self.client
        target_pos, target_rot = hand_pose[:3, 3], Rotation.from_matrix(hand_pose[:3, :3])
        self._hand_pose(np.array(READY))
        unbounded = pb.calculateInverseKinematics(self.robot, self.hand, target_pos.tolist(),
                                                  quat_xyzw(hand_pose[:3, :3]).tolist(), maxNumIterations=50,
                                                  physicsClientId=c)[:7]
        seeds = ([] if hint is None else [hint]) + [np.array(READY), np.clip(unbounded, self.lower, self.upper)]
        seeds += list(np.random.default_rng(0).uniform(self.lower, self.upper, (EXTRA_SEEDS, 7)))
        for seed in seeds:
            q = seed.copy()
            for _ in range(iterations):
                pos, rot = self._hand_pose(q)
                error = np.concatenate([target_pos - pos, (target_rot * rot.inv()).as_rotvec()])
                if np.linalg.norm(error[:3]) <= REACH_TOLERANCE / 5 and np.linalg.norm(error[3:]) <= REACH_ANGLE_TOLERANCE / 5:
                    return q
                lin, ang = pb.calculateJacobian(self.robot, self.hand, self._origin_in_com.tolist(), list(q) + [0.0, 0.0],
                                                [0.0] * 9, [0.0] * 9, physicsClientId=c)
                base = self.base_pose[:3, :3]  # pybullet gives the Jacobian in the robot's base frame
                jac = np.vstack([base @ np.array(lin)[:, :7], base @ np.array(ang)[:, :7]])
                step = jac.T @ np.linalg.solve(jac @ jac.T + damping ** 2 * np.eye(6), error)
                q = np.clip(q + step, self.lower, self.upper)
            pos, rot = self._hand_pose(q)
            if (np.linalg.norm(pos - target_pos) <= REACH_TOLERANCE
                    and (target_rot * rot.inv()).magnitude() <= REACH_ANGLE_TOLERANCE):
                return q
        return None

    def joint_solution(self, tcp_pose: np.ndarray, hint: np.ndarray | None = None) -> tuple[np.ndarray | None, np.ndarray]:
        """(7 joint angles or None, the TCP pose actually used: ``tcp_pose`` or its half-turned twin)."""
        for flip in (np.eye(3), FLIP):
            pose = tcp_pose.copy()
            pose[:3, :3] = tcp_pose[:3, :3] @ flip
            hand = pose.copy()
            hand[:3, 3] = pose[:3, 3] - TCP_OFFSET * pose[:3, 2]
            q = self._solve(hand, hint)
            if q is not None:
                return q, pose
        return None, tcp_pose

    def reachable(self, tcp_poses: np.ndarray) -> np.ndarray:
        """(G,) True where the arm reaches the TCP pose (or its half-turned twin)."""
        return np.array([self.joint_solution(p)[0] is not None for p in tcp_poses], bool)


def rank(grasps: list[Grasp], scene=None, reach: PandaReach | None = None, max_grasps: int = 20,
         max_reach_checks: int = 40) -> list[Grasp]:
    """Best-first grasps that are collision-free in ``scene`` (analytic.SceneGeometry, or None to skip)
    and reachable by ``reach`` (or None to skip; only the best ``max_reach_checks`` collision-free
    grasps are tried, an unreachable one costs tens of ms); a reachable twin replaces its grasp."""
    from scenegrasp.grasping.analytic import collision_free

    ordered = sorted(grasps, key=lambda g: -g.quality)
    if scene is not None and ordered:
        free = collision_free(scene, np.array([g.pose for g in ordered]))
        ordered = [g for g, ok in zip(ordered, free) if ok]
    if reach is None:
        return ordered[:max_grasps]
    out, hint = [], None
    for g in ordered[:max_reach_checks]:
        q, pose = reach.joint_solution(g.pose, hint)
        if q is not None:
            hint = q
            g.pose = pose
            out.append(g)
            if len(out) == max_grasps:
                break
    return out
