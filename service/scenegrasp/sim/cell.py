"""The simulated cell, passed explicitly to the planner by everything that plans in the simulator:
the table top is z = 0, objects are placed in a 30 cm square around the origin (sim/scenes.py)
and the points of a 50 cm square are planned on, and the Panda's base stands 60 cm behind the
workspace centre on the -y side, facing +y. Its cell frame (core/cell.py) is the world frame."""

import numpy as np

from scenegrasp.core.cell import Box, Cell

SIM_BASE = np.array([[0.0, -1, 0, 0], [1, 0, 0, -0.6], [0, 0, 1, 0], [0, 0, 0, 1]])  # T_world_base
SIM_WORKSPACE = Box(np.eye(4), np.array([-0.25, -0.25, -0.1]), np.array([0.25, 0.25, 0.6]))  # m, world frame
SIM_CELL = Cell(robot_base=SIM_BASE, table=0.0, workspace=SIM_WORKSPACE, robot="panda")
