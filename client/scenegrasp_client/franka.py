"""Facts of the Franka arm and hand that the planner and the robot side both rely on; this is
their one home (the server imports them from here).

The Franka Hand opens to an 80 mm stroke; a grasp is approached from a pre-grasp pose STANDOFF
behind it along the approach axis and lifted LIFT straight up once closed. READY_JOINTS is the
Panda's (and FR3's) "ready" configuration, the usual start and home pose. The TCP lies TCP_OFFSET
along the hand's z axis from the flange (the Franka Hand's documented TCP, franky's default end
effector).
"""

MAX_OPENING = 0.080  # m, jaw opening at full stroke (2 x 40 mm)
STANDOFF = 0.08  # m, pre-grasp back-off along the approach axis
LIFT = 0.20  # m, straight up after closing
TCP_OFFSET = 0.1034  # m, flange (the hand's mounting frame) to TCP along the hand's z axis
READY_JOINTS = (0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785)  # rad
