import numpy as np
import pytest

from scenegrasp.sim import objects


def test_dev_specs_name_the_papers_sets():
    assert len(objects.object_names("dev")) == 13
    assert objects.object_names("dev-clutter") == objects.DEV_CLUTTER
    assert objects.object_names("ycb:013_apple, 025_mug") == ["013_apple", "025_mug"]


def test_unknown_specs_are_rejected_by_name():
    with pytest.raises(ValueError, match="unknown object spec"):
        objects.object_names("nonsense")
    with pytest.raises(ValueError, match="unknown YCB object"):
        objects.load_ycb("999_not_an_object")


def test_ycb_object_is_metric_with_mass_and_convex_pieces():
    mug = objects.load_ycb("025_mug")
    assert 0.05 < mug.mesh.extents.max() < 0.2  # metres
    assert mug.mass == pytest.approx(0.118)
    assert len(mug.pieces) > 1  # a decomposition, not one hull: the mug is concave
    hull_volume = mug.mesh.convex_hull.volume
    pieces_volume = sum(objects.trimesh.convex.convex_hull(p).volume for p in mug.pieces)
    assert pieces_volume < 0.8 * hull_volume  # the inside of the mug is not solid


def test_train_and_val_are_disjoint_and_fixed():
    train, val = objects.object_names("train"), objects.object_names("val")
    assert not set(train) & set(val)
    assert len(val) == pytest.approx(0.1 * (len(train) + len(val)), abs=len(objects.FAMILIES) + 1)
    assert (train, val) == (objects.object_names("train"), objects.object_names("val"))
    assert not any(n.startswith("0") for n in train + val)  # no YCB object in train
    first_val = objects.train_val_split(objects.train_pool())[1]
    assert [n for n in val if not n.startswith("shape_")] == first_val  # the shape families left the first split alone
    for family in objects.FAMILIES:  # each family is in both, about a tenth of it in val
        in_val = [n for n in val if n.startswith(f"shape_{family}_")]
        assert len(in_val) == round(0.1 * objects.SHAPES_PER_FAMILY)
        assert any(n.startswith(f"shape_{family}_") for n in train)


def test_random_urdf_with_nan_vertices_is_dropped_and_others_fit_the_gripper():
    assert objects.load_random_urdf(168, np.random.default_rng(0)) is None
    fits = [objects.load_by_name(f"random_{i:03d}").fits_gripper for i in range(20)]
    assert np.mean(fits) > 0.6


def test_primitives_are_deterministic_and_household_sized():
    a, b = objects.make_primitive(7), objects.make_primitive(7)
    assert np.allclose(a.mesh.vertices, b.mesh.vertices)
    for i in range(10):
        ext = objects.make_primitive(i).mesh.extents
        assert 0.015 < ext.max() < 0.3


def test_household_shapes_are_deterministic_watertight_and_their_pieces_fill_them():
    assert objects.object_names("shapes") == [n for n in objects.object_names("val") if n.startswith("shape_")]
    with pytest.raises(ValueError, match="unknown shape family 'vase'"):
        objects.make_household_shape("vase", 0)
    for family in objects.FAMILIES:
        a, b = objects.load_by_name(f"shape_{family}_0003"), objects.make_household_shape(family, 3)
        assert a.name == f"shape_{family}_0003" and np.array_equal(a.mesh.vertices, b.mesh.vertices)
        for i in range(8):
            obj = objects.make_household_shape(family, i)
            assert obj.mesh.is_watertight and 0.015 < obj.mesh.extents.max() < 0.31
            assert np.allclose(obj.mesh.bounds.mean(axis=0), 0.0, atol=1e-9)  # the body frame at the box's centre
            pieces_volume = sum(objects.trimesh.convex.convex_hull(p).volume for p in obj.pieces)
            assert pieces_volume == pytest.approx(obj.mesh.volume, rel=0.05)  # collision pieces are the shape, no more
            if family in ("bowl", "cup"):  # open vessels: most of their hull is air
                assert obj.mesh.volume < 0.5 * obj.mesh.convex_hull.volume


def test_household_shapes_rest_where_they_are_put_in_mujoco():
    """One of each family, put down in its most probable stable pose, stays there: its pieces
    carry it on the table (no sinking, tipping or rolling away)."""
    from scenegrasp.core.geometry import make_pose
    from scenegrasp.sim.world import World, resting_height, stable_orientation

    shapes = [objects.make_household_shape(family, 1) for family in objects.FAMILIES]
    world = World.build(shapes, with_hand=False)
    starts = []
    for i, obj in enumerate(shapes):
        rotation = stable_orientation(obj)
        starts.append(make_pose(rotation, [0.3 * (i % 3 - 1), 0.3 * (i // 3 - 0.5), resting_height(obj, rotation)]))
        world.set_object_pose(i, starts[-1])
    world.settle(max_seconds=3.0)
    for i, obj in enumerate(shapes):
        pose = world.object_pose(i)
        lowest = float(np.min(obj.mesh.vertices @ pose[:3, :3].T[:, 2] + pose[2, 3]))
        assert np.linalg.norm(pose[:2, 3] - starts[i][:2, 3]) < 0.01, obj.name
        assert abs(lowest) < 0.004, obj.name


def test_random_stable_rotation_rests_a_flat_box_mostly_on_its_largest_face():
    """Draws follow trimesh's pose probabilities, from the poses computed once per object."""
    from scenegrasp.sim.world import random_stable_rotation

    mesh = objects.trimesh.creation.box(extents=(0.02, 0.10, 0.16))
    box = objects.ObjectModel("flat_box", mesh, 0.1, _pieces=[mesh.vertices.copy()])
    transforms, _ = box.stable_poses
    rng = np.random.default_rng(0)
    draws = [random_stable_rotation(box, rng) for _ in range(200)]
    assert all(any(np.allclose(r, t[:3, :3]) for t in transforms) for r in draws)
    thin_axis_up = [int(np.argmax(np.abs(r[2, :]))) == 0 for r in draws]  # row 2: the object axis along world z
    assert 0.5 < np.mean(thin_axis_up) < 1.0
    assert box.stable_poses[0] is transforms  # computed once, not per draw
