"""scenegrasp: grasp planning beyond top grasps through scene completion."""

__version__ = "0.1.0"
