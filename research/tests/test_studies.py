"""The studies' tests: each keeps one research script runnable (research/README.md)."""

import importlib.util
from pathlib import Path

import numpy as np
import pytest
import trimesh

from scenegrasp.core.geometry import make_pose

pytestmark = [pytest.mark.research, pytest.mark.slow]
DOWN_X = np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])  # approach down, close along world x


def _load(name: str):
    """The research script ``name``.py as a module."""
    spec = importlib.util.spec_from_file_location(name, Path(__file__).parents[1] / f"{name}.py")
    script = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(script)
    return script


def test_clutter_completion_sees_each_object_alone_where_it_lay():
    """clutter_completion.py: each object seen alone, at its clutter pose, shows about as
    many points as in clutter or more, and the world is left as it was found."""
    from scenegrasp.core.completion.complete import ShapeCompleter
    from scenegrasp.sim.camera import DepthRenderer, real_camera_pose
    from scenegrasp.sim.objects import load_objects
    from scenegrasp.sim.scenes import clutter_scene

    script = _load("clutter_completion")
    world = clutter_scene(load_objects("dev-clutter")[:6], 3, "box")
    before = {i: world.object_pose(i) for i in world.present()}
    with DepthRenderer(world) as renderer:
        rows = script.scene_rows(world, renderer, real_camera_pose(45), ShapeCompleter(), np.random.default_rng(0), (0, 3))
    assert len(rows) >= 4
    assert all(r["points_alone"] >= 0.9 * r["points_clutter"] for r in rows)
    assert any(r["points_alone"] > 1.2 * r["points_clutter"] for r in rows)  # clutter hid part of some object
    assert all(np.isfinite(r[k]) and r[k] < 30 for r in rows for k in ("network_alone_mm", "network_clutter_mm", "hull_alone_mm", "hull_clutter_mm"))
    assert all(0.0 <= r[k] <= 1.0 for r in rows for k in ("outside_grid_alone", "outside_grid_clutter"))
    ball = trimesh.creation.icosphere(radius=0.04).apply_translation([0.0, 0.0, 0.04]).sample(3000)
    cap = ball[ball[:, 0] > 0.03]  # one side's edge: the grid framed on it cannot hold the far side
    camera, completer = real_camera_pose(45), ShapeCompleter()
    assert script.distances(ball, ball, completer, camera, np.random.default_rng(0))[2] == 0.0
    assert script.distances(cap, ball, completer, camera, np.random.default_rng(0))[2] > 0.3
    assert all(np.allclose(world.object_pose(i), pose) for i, pose in before.items())
    summary = script.summarise([{**rows[0], "points_clutter": 10, "points_alone": 40}, {**rows[1], "points_clutter": 40, "points_alone": 40}])
    assert summary["groups"]["all"]["objects"] == 2
    assert summary["groups"]["shown 0.0-0.5"]["objects"] == summary["groups"]["shown 0.8+"]["objects"] == 1


def test_closes_on_nothing_replay_names_each_cause():
    """closes_on_nothing.py's replay names why a grasp held nothing, on a box, a wide box and a ball."""
    script = _load("closes_on_nothing")
    down_y = np.array([[1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, -1.0]])  # approach down, close along world y
    box = trimesh.creation.box(extents=(0.05, 0.07, 0.10)).apply_translation([0, 0, 0.05])  # 5 x 7 x 10 cm on the table
    assert script.cause(box, make_pose(DOWN_X, [0, 0, 0.08])) == "force closure"  # across its 5 cm
    assert script.cause(box, make_pose(DOWN_X, [0.2, 0, 0.08])) == "nothing between the pads"
    wide = trimesh.creation.box(extents=(0.09, 0.05, 0.05)).apply_translation([0, 0, 0.025])
    assert script.cause(wide, make_pose(DOWN_X, [0, 0, 0.03])) == "finger on the object"  # 9 cm across an 8 cm stroke
    ball = trimesh.creation.icosphere(subdivisions=4, radius=0.03)
    ball.apply_translation([0, 0, 0.03])
    assert script.cause(ball, make_pose(down_y, [0.021, 0, 0.03])) == "no force closure"  # off its middle: the pads slip
    assert script.cause(ball, make_pose(down_y, [0, 0, 0.03])) == "force closure"
