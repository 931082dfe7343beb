import numpy as np

from scenegrasp.core.geometry import make_pose
from scenegrasp.core.grasping.analytic import SceneGeometry, clear_of_table, collision_free, plan_on_meshes, robust_quality
from tests.conftest import make_box

DOWN_X = np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])  # approach down, close along world x


def _box_on_table():
    mesh = make_box((0.05, 0.07, 0.10)).mesh.copy()
    mesh.apply_translation([0, 0, 0.05])
    return mesh


def test_centred_antipodal_grasp_on_a_box_is_good(rng):
    scene = SceneGeometry([_box_on_table()])
    pose = make_pose(DOWN_X, [0, 0, 0.08])
    assert collision_free(scene, pose[None])[0]
    assert robust_quality(scene, pose[None], rng)[0] > 0.9


def test_grasps_in_collision_or_off_the_object_are_bad(rng):
    scene = SceneGeometry([_box_on_table()])
    poses = np.stack(
        [
            make_pose(DOWN_X, [0, 0, 0.01]),  # fingertips in the table
            make_pose(DOWN_X, [0, 0, 0.11]),  # palm clear above the box
            make_pose(DOWN_X, [0, 0, 0.04]),
        ]
    )  # palm 1.5 cm into the top of the box
    assert collision_free(scene, poses).tolist() == [False, True, False]
    assert robust_quality(scene, make_pose(DOWN_X, [0.2, 0, 0.08])[None], rng)[0] == 0  # nothing between the jaws
    assert clear_of_table(poses).tolist() == [False, True, True]  # the table's test alone: the box is not in it


def test_table_test_is_collision_free_without_objects(rng):
    """Tilted and deep grasps above an empty table: clear_of_table is collision_free's table test,
    on a table at any height."""
    from scipy.spatial.transform import Rotation

    rot = Rotation.from_rotvec(rng.normal(0, 0.4, (200, 3))).as_matrix() @ DOWN_X
    poses = np.stack([make_pose(r, [*rng.uniform(-0.1, 0.1, 2), z]) for r, z in zip(rot, rng.uniform(0.25, 0.45, 200), strict=True)])
    empty = SceneGeometry([], table_z=0.3)
    clear = clear_of_table(poses, table_z=0.3)
    assert 0.1 < clear.mean() < 0.9
    assert np.array_equal(clear, collision_free(empty, poses))


def test_planner_on_a_mesh_finds_many_good_grasps(rng):
    grasps = plan_on_meshes([_box_on_table()], rng, n_points=100)
    assert len(grasps) > 100
    assert (grasps.quality > 0.8).sum() > 10
    best = grasps.poses[grasps.order()[0]]
    assert best[2, 3] > 0.02  # above the table
    assert np.all(grasps.quality[~grasps.collision_free] == 0)
