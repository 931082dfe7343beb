"""Grasps: the grasp type, analytic grasp quality and (later) the grasp network."""
