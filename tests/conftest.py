import os

os.environ.setdefault("MUJOCO_GL", "egl")

import numpy as np  # noqa: E402
import pytest  # noqa: E402
import trimesh  # noqa: E402

from scenegrasp.sim.objects import ObjectModel  # noqa: E402


def make_box(extents=(0.05, 0.07, 0.10), mass=0.3) -> ObjectModel:
    mesh = trimesh.creation.box(extents=extents)
    return ObjectModel(name="test_box", mesh=mesh, mass=mass, source="primitive", _pieces=[mesh.vertices.copy()])


@pytest.fixture
def box():
    return make_box()


@pytest.fixture
def rng():
    return np.random.default_rng(0)
