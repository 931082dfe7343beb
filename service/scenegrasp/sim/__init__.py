"""The simulated world, the only package that imports MuJoCo: the object sets, MuJoCo scenes, the
"real" camera's placement and renderer, the Kinect sensor model, grasp trials and the simulated
robot adapter. It uses the core's camera math and hand geometry; the core never imports it."""

import os

os.environ.setdefault("MUJOCO_GL", "egl")  # headless rendering unless the caller chose a backend: before MuJoCo loads
