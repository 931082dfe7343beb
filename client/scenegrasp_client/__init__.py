"""Robot-side client of scenegrasp.

The planner client, the MotionAdapter interface and execute_grasp arrive with the service
(issue "The scene-completion grasp planner, as a service"); this package is only a placeholder
so that the robot side installs alone from day one.
"""

__version__ = "0.1.0"
