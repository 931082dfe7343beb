"""Facts of the Franka arm and hand that the planner and the robot side both rely on; this is
their one home (the server imports them from here).

The Franka Hand opens to an 80 mm stroke; a grasp is approached from a pre-grasp pose STANDOFF
behind it along the approach axis and lifted LIFT straight up once closed. READY_JOINTS is the
Panda's (and FR3's) "ready" configuration, the usual start and home pose. The TCP lies TCP_OFFSET
along the hand's z axis from the flange (the Franka Hand's documented TCP, franky's default end
effector). A TCP pose whose wrist (joint 7's origin, WRIST_BEHIND_TCP behind the TCP along its
z axis) lies farther than WRIST_REACH from SHOULDER cannot be reached in any joint configuration:
the two arm segments (shoulder to elbow 0.3266 m, elbow to wrist 0.3928 m, from the 0.316 / 0.0825
and 0.384 / 0.0825 m link offsets) and the 0.088 m wrist offset add up to it (the Panda's and the
FR3's kinematics, which are the same).
"""

import numpy as np

MAX_OPENING = 0.080  # m, jaw opening at full stroke (2 x 40 mm)
STANDOFF = 0.08  # m, pre-grasp back-off along the approach axis
LIFT = 0.20  # m, straight up after closing
TCP_OFFSET = 0.1034  # m, flange (the hand's mounting frame) to TCP along the hand's z axis
READY_JOINTS = (0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785)  # rad
SHOULDER = (0.0, 0.0, 0.333)  # m, base frame: where the axes of joints 1 and 2 cross
WRIST_BEHIND_TCP = 0.107 + TCP_OFFSET  # m, joint 7's origin to the TCP along the TCP's z axis
WRIST_REACH = 0.8074  # m, the farthest joint 7's origin gets from SHOULDER (0.3266 + 0.3928 + 0.088)


def wrist_distance(tcp_pose) -> float:
    """m, from SHOULDER to the wrist of an arm whose TCP stands at ``tcp_pose`` (4, 4), base frame;
    more than WRIST_REACH: out of the arm's reach whatever its joints."""
    tcp_pose = np.asarray(tcp_pose, float)
    return float(np.linalg.norm(tcp_pose[:3, 3] - WRIST_BEHIND_TCP * tcp_pose[:3, 2] - SHOULDER))
