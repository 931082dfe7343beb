"""The grasp network: image-grasp geometry, data shards, labels, training, shipped weights, policy."""

import dataclasses
import json

import numpy as np
import pytest
import torch
import trimesh

from scenegrasp.core import checkpoint
from scenegrasp.core.camera import KINECT, raycast_depth
from scenegrasp.core.geometry import camera_on_sphere, is_rigid, make_pose
from scenegrasp.core.grasping import analytic, fcgqcnn
from scenegrasp.core.grasping.image_grasps import (
    CENTRE,
    CROP,
    N_ANGLES,
    PIXEL_SIZE,
    angle_bins,
    bin_angles,
    extract_crops,
    image_grasp_poses,
    metric_intrinsics,
    project_grasps,
    resample_to_metric,
)
from scenegrasp.training import gqcnn_data, gqcnn_train


def test_angle_bins_round_trip_and_fold_by_half_turn():
    a = bin_angles()
    assert np.all(angle_bins(a) == np.arange(N_ANGLES))
    assert np.all(angle_bins(a + np.pi) == np.arange(N_ANGLES))
    assert np.all(angle_bins(a - np.pi) == np.arange(N_ANGLES))


def test_image_grasp_pose_round_trip():
    rng = np.random.default_rng(0)
    pose = camera_on_sphere(np.zeros(3), 0.6, np.deg2rad(50), 0.3)
    intr = metric_intrinsics(0.6, 160, 160)
    u, v, a, d = rng.uniform(20, 140, 10), rng.uniform(20, 140, 10), rng.uniform(-1.5, 1.5, 10), rng.uniform(0.5, 0.7, 10)
    poses = image_grasp_poses(u, v, a, d, intr, pose)
    assert all(is_rigid(p) for p in poses)
    assert np.allclose(poses[:, :3, 2], pose[:3, 2])  # approach = optical axis
    u2, v2, a2, d2 = project_grasps(poses, intr, pose)
    assert np.allclose(u2, u) and np.allclose(v2, v) and np.allclose(d2, d)
    assert np.allclose(np.cos(2 * a2), np.cos(2 * a)) and np.allclose(np.sin(2 * a2), np.sin(2 * a))


def test_resample_to_metric_keeps_geometry():
    depth = np.full((480, 640), 0.9, np.float32)
    image, intr = resample_to_metric(depth, KINECT, 0.9)
    assert abs(intr.fx * PIXEL_SIZE - 0.9) < 1e-9
    assert abs(image.shape[1] - 640 * 0.9 / PIXEL_SIZE / KINECT.fx) <= 1
    # the optical axis stays at the same place in the image
    assert abs((intr.cx + 0.5) / image.shape[1] - (KINECT.cx + 0.5) / 640) < 2e-3


@pytest.mark.parametrize("k", range(8))
def test_augmentation_remaps_the_angle_bin(k):
    """A line drawn at bin b's angle, transformed by symmetry k, lies at the angle of the mapped bin."""
    v, u = np.indices((CROP, CROP)) - CENTRE
    for b in (0, 3, 9):
        a = bin_angles()[b]
        crop = (np.abs(-np.sin(a) * u + np.cos(a) * v) < 0.7).astype(np.float32)
        out, bins = gqcnn_train.augment(torch.from_numpy(crop[None]), torch.tensor([b]), k)
        rows, cols = np.nonzero(out[0].numpy() > 0.5)
        evals, evecs = np.linalg.eigh(np.cov(np.stack([cols - CENTRE, rows - CENTRE])))
        direction = evecs[:, -1]
        expected = bin_angles()[int(bins[0])]
        assert abs(direction @ [np.cos(expected), np.sin(expected)]) > 0.99


def _box_on_table(size=(0.04, 0.06, 0.05)):
    box = trimesh.creation.box(extents=size)
    box.apply_translation([0, 0, size[2] / 2])
    return box


def test_labels_centred_antipodal_positive_colliding_negative():
    """Top view of a 4 x 6 x 5 cm box: closing across its 4 cm side 2 cm below the top is a
    robust grasp; with the TCP 4.5 cm below the top the fingertips hit the table; beside the box
    the jaws close on nothing."""
    box = _box_on_table()
    cam = camera_on_sphere(np.array([0, 0, 0.05]), 0.5, np.pi / 2, 0.0)
    intr = metric_intrinsics(0.5, 160, 160)
    scene = analytic.SceneGeometry([box])
    top_centre, beside = make_pose(np.eye(3), [0, 0, 0.05]), make_pose(np.eye(3), [0, 0.09, 0.05])
    u, v, x_angle, d_top = project_grasps(np.array([top_centre, beside]), intr, cam)  # angle of world x in the image
    good = image_grasp_poses(u[:1], v[:1], x_angle[:1], d_top[:1] + 0.02, intr, cam)
    deep = image_grasp_poses(u[:1], v[:1], x_angle[:1], d_top[:1] + 0.045, intr, cam)
    miss = image_grasp_poses(u[1:], v[1:], x_angle[1:], d_top[1:] + 0.02, intr, cam)
    rng = np.random.default_rng(0)
    assert analytic.collision_free(scene, good)[0]
    assert analytic.robust_quality(scene, good, rng, 32)[0] >= analytic.POSITIVE_QUALITY
    assert not analytic.collision_free(scene, deep)[0]
    assert analytic.collision_free(scene, miss)[0] and analytic.robust_quality(scene, miss, rng, 32)[0] == 0.0


def _config(names, **kw):
    return gqcnn_data.DatagenConfig(objects=names, views_per_object=2, antipodal_points=150, random_candidates=40, **kw)


def test_shard_format_and_determinism():
    config = _config(["primitive_0001", "primitive_0002"])
    shard = gqcnn_data.make_shard(config, 0)
    n = len(shard["quality"])
    assert n > 0
    assert shard["crops"].shape == (n, CROP, CROP) and shard["crops"].dtype == np.float16
    assert shard["bins"].dtype == np.uint8 and shard["bins"].max() < N_ANGLES
    assert shard["positive"].dtype == bool and np.all(shard["positive"] == (shard["quality"] >= analytic.POSITIVE_QUALITY))
    assert set(np.unique(shard["object"])) <= {0, 1}
    assert shard["clear_of_table"].dtype == bool and not shard["positive"][~shard["clear_of_table"]].any()
    assert list(shard["names"]) == ["primitive_0001", "primitive_0002"]
    # balanced per view: never more negatives than max(positives, MIN_NEGATIVES) per view
    assert (~shard["positive"]).sum() <= max(shard["positive"].sum(), gqcnn_data.MIN_NEGATIVES) * 4
    again = gqcnn_data.make_shard(config, 0)
    assert np.array_equal(again["crops"], shard["crops"]) and np.array_equal(again["quality"], shard["quality"])


def test_a_view_labelled_on_another_mesh_takes_its_labels_from_that_mesh():
    """label_view with ``truth``: the view and candidates are the given mesh's, the labels the
    truth's. A truth 20 cm away leaves every candidate negative; the mesh itself as truth gives the
    usual labels."""
    mesh = trimesh.creation.box(extents=(0.05, 0.07, 0.10))
    mesh.apply_translation([0.0, 0.0, 0.05])
    elsewhere = mesh.copy().apply_translation([0.2, 0.0, 0.0])
    pose = camera_on_sphere(mesh.centroid, 0.6, np.pi / 2 - 0.1, 0.3)
    usual = gqcnn_data.label_view(mesh, pose, np.random.default_rng(0), 150, 40)
    itself = gqcnn_data.label_view(mesh, pose, np.random.default_rng(0), 150, 40, truth=mesh)
    away = gqcnn_data.label_view(mesh, pose, np.random.default_rng(0), 150, 40, truth=elsewhere)
    assert usual["positive"].any() and np.array_equal(usual["quality"], itself["quality"])
    assert np.array_equal(away["crops"], usual["crops"]) and not away["positive"].any()


def test_completed_views_show_the_completion_where_the_object_stands():
    """``completed`` views: the shape completed from an input view lies over the object (its
    footprint within 2 cm of the box's, from 45 and from 90 deg: a wrong camera or world transform,
    or table points let into the completion, put it elsewhere), the caller's torch threads are left
    as they were, and a completed shard repeats."""
    from scenegrasp.core.completion.complete import ShapeCompleter

    box = trimesh.creation.box(extents=(0.06, 0.09, 0.12))
    box.apply_translation([0.1, -0.05, 0.06])
    completer, threads = ShapeCompleter(), torch.get_num_threads()
    for seed, deg in enumerate((45.0, 90.0, 90.0, 90.0)):
        completed = gqcnn_data.completed_mesh(box, completer, np.random.default_rng(seed), np.deg2rad(deg))
        assert completed is not None and np.all(np.abs(completed.bounds[:, :2] - box.bounds[:, :2]) < 0.02), (seed, deg)
    assert torch.get_num_threads() == threads
    with pytest.raises(ValueError, match="views 'side'"):
        gqcnn_data.DatagenConfig(objects=["primitive_0001"], views="side")
    config = _config(["primitive_0001"], views="completed")
    shard = gqcnn_data.make_shard(config, 0)
    assert len(shard["quality"]) > 0
    assert np.array_equal(gqcnn_data.make_shard(config, 0)["crops"], shard["crops"])


def test_a_view_says_where_its_crops_are_so_another_rendering_can_be_cropped_alike():
    """label_view's rows, cols and camera_pose locate its crops: the same crops of a clean rendering
    of the same mesh differ from the view's noisy ones by the noise alone (a few mm), and crops
    shifted by 8 pixels (2 cm) differ by much more."""
    from scenegrasp.core.camera import raycast_depth
    from scenegrasp.core.grasping.image_grasps import extract_crops

    _, mesh, view, _ = next(gqcnn_data.labelled_views(_config(["primitive_0001"]), 0))
    clean, _ = raycast_depth(
        analytic.SceneGeometry([mesh], cast_table=True).raycaster, view["camera_pose"], gqcnn_data.view_intrinsics(mesh, view["camera_pose"])
    )
    same = extract_crops(clean, view["rows"], view["cols"], view["depths"])
    shifted = extract_crops(clean, view["rows"] + 8, view["cols"] - 8, view["depths"])
    noisy = view["crops"].astype(np.float32)

    def off(crops):  # m, typical difference from the view's crops, each crop's offset removed (the noise scales depth)
        diff = crops - noisy
        return float(np.mean(np.abs(diff - np.median(diff, axis=(1, 2), keepdims=True))))

    assert off(same) < 0.003 and off(shifted) > 3 * off(same)


def test_generate_resumes_and_refuses_another_config(tmp_path):
    names = [f"primitive_{i:04d}" for i in range(gqcnn_data.SHARD_OBJECTS + 1)]  # two shards
    config = _config(names)
    first = gqcnn_data.generate(config, tmp_path, workers=1)
    assert first["shards_written"] == 2
    (tmp_path / "shard_00001.npz").unlink()
    second = gqcnn_data.generate(config, tmp_path, workers=1)
    assert second["shards_written"] == 1
    data = gqcnn_data.load_shards(tmp_path)
    assert len(data["names"]) == len(names) and data["object"].max() < len(names)
    with pytest.raises(ValueError, match=r"another configuration \(seed differ\)"):
        gqcnn_data.generate(_config(names, seed=5), tmp_path, workers=1)
    manifest = json.loads((tmp_path / "manifest.json").read_text())  # a folder made before some options existed:
    defaults = {f.name: f.default for f in dataclasses.fields(config) if f.default is not dataclasses.MISSING}
    older = {k: v for k, v in manifest["config"].items() if not (k in defaults and v == defaults[k])}
    assert len(older) < len(manifest["config"])
    (tmp_path / "manifest.json").write_text(json.dumps({"config": older}))
    assert gqcnn_data.generate(config, tmp_path, workers=1)["shards_written"] == 0  # it resumes, the new options at their defaults
    (tmp_path / "manifest.json").write_text(json.dumps({"config": older | {"retired_option": 1}}))  # made by another version
    with pytest.raises(ValueError, match=r"options this version does not know \(retired_option\)"):
        gqcnn_data.generate(config, tmp_path, workers=1)


@pytest.mark.slow
def test_ray_path_matches_local(tmp_path):
    ray = pytest.importorskip("ray")
    config = _config(["primitive_0003"])
    try:
        gqcnn_data.generate(config, tmp_path / "ray", workers=1, ray_address="local")
    finally:
        ray.shutdown()
    gqcnn_data.generate(config, tmp_path / "local", workers=1)
    a, b = (gqcnn_data.load_shards(tmp_path / d) for d in ("ray", "local"))
    assert np.array_equal(a["crops"], b["crops"]) and np.array_equal(a["bins"], b["bins"])


@pytest.mark.slow
def test_tiny_training_run_lowers_the_loss(tmp_path):
    names = [f"primitive_{i:04d}" for i in range(10)]
    gqcnn_data.generate(_config(names), tmp_path / "data", workers=1)
    config = gqcnn_train.TrainConfig(data=str(tmp_path / "data"), epochs=12, width=0.5, batch=32, lr=3e-3, max_minutes=2)
    summary = gqcnn_train.train(config, tmp_path / "w", "tiny", log_every=10)
    card = json.loads((tmp_path / "w" / "gqcnn_tiny.json").read_text())
    losses = card["history"]["train_loss"]
    assert np.mean(losses[-3:]) < np.mean(losses[:3])
    assert (tmp_path / "w" / "gqcnn_tiny_loss.png").stat().st_size > 1000
    assert summary["train_grasps"] > 0
    model, card = fcgqcnn.load(tmp_path / "w" / "gqcnn_tiny.pt")
    assert model.width == 0.5


@pytest.mark.slow
def test_training_on_grasps_clear_of_the_table_leaves_the_rest_out(tmp_path):
    names = [f"primitive_{i:04d}" for i in range(4)]
    gqcnn_data.generate(_config(names), tmp_path / "data", workers=1)
    data = gqcnn_data.load_shards(tmp_path / "data")
    assert 0 < data["clear_of_table"].sum() < len(data["clear_of_table"])
    config = gqcnn_train.TrainConfig(data=str(tmp_path / "data"), epochs=1, width=0.25, batch=64, clear_of_table_only=True)
    summary = gqcnn_train.train(config, tmp_path / "w", "clear", log_every=10)
    cut = int(len(names) * 0.9)  # the default validation split: the last 10 % of objects
    assert summary["train_grasps"] == int((data["clear_of_table"] & (data["object"] < cut)).sum())


def test_fully_convolutional_equals_crop_by_crop():
    """Dense evaluation of a view gives, at output cell (i, j), the crop starting at (STRIDE i, STRIDE j)."""
    torch.manual_seed(0)
    net = fcgqcnn.FCGQCNN(0.5).eval()
    image = torch.rand(1, 1, CROP + 12, CROP + 8) * 0.05
    dense = net(image)[0]
    for i, j in ((0, 0), (2, 1), (3, 2)):
        crop = image[0, 0, 4 * i : 4 * i + CROP, 4 * j : 4 * j + CROP]
        assert torch.allclose(net.crop_logits(crop[None])[0], dense[:, i, j], atol=1e-5)


@pytest.mark.parametrize("height, width", [(CROP + 12, CROP + 8), (CROP + 16, CROP + 32), (CROP + 5, CROP + 31)])
def test_dense_evaluation_pads_to_few_shapes_and_gives_the_unpadded_logits(height, width):
    """FCGQCNN.dense: the logits of forward on the image as it is, over a grid of its own size,
    computed on an input padded up to a multiple of SHAPE_STEP."""
    torch.manual_seed(0)
    net = fcgqcnn.FCGQCNN(0.5).eval()
    image = torch.rand(3, 1, height, width) * 0.05
    seen = []
    handle = net.features[0].register_forward_hook(lambda module, args, out: seen.append(args[0].shape[-2:]))
    with torch.inference_mode():
        dense, plain = net.dense(image), net(image)
    handle.remove()
    assert seen[0][0] % fcgqcnn.SHAPE_STEP == 0 and seen[0][1] % fcgqcnn.SHAPE_STEP == 0
    assert dense.shape == plain.shape and torch.allclose(dense, plain, atol=1e-5)


def test_jaw_opening_spans_the_object_the_fingertips_reach():
    """A 4 cm bar across the closing axis, 2 cm proud of a floor: the jaws open to its width plus
    the margin at a depth that reaches it, the whole stroke at a depth that reaches nothing."""
    from scenegrasp.core import hand
    from scenegrasp.core.grasping.policy import WIDTH_MARGIN, jaw_openings

    image = np.full((80, 80), 0.62, np.float32)
    image[:, 32:48] = 0.60  # 16 px = 4 cm wide along u
    u, v = np.array([39.5, 39.5]), np.array([40.0, 40.0])
    widths = jaw_openings(image, u, v, np.zeros(2), np.array([0.61, 0.55 - hand.FINGERTIP_BEYOND_TCP]))
    assert widths[0] == pytest.approx(16 * PIXEL_SIZE + WIDTH_MARGIN, abs=PIXEL_SIZE)
    assert widths[1] == hand.MAX_OPENING


def test_crops_subtract_the_grasp_depth():
    image = np.arange(100 * 100, dtype=np.float32).reshape(100, 100) * 1e-4
    crops = extract_crops(image, np.array([10]), np.array([20]), np.array([0.5]))
    assert np.allclose(crops[0], image[10 : 10 + CROP, 20 : 20 + CROP] - 0.5)


def test_raycast_depth_sees_the_box_top():
    box = _box_on_table()
    scene = analytic.SceneGeometry([box])
    cam = camera_on_sphere(np.array([0, 0, 0.05]), 0.5, np.pi / 2, 0.0)
    intr = metric_intrinsics(0.5, 64, 64)
    depth, ids = raycast_depth(scene.raycaster, cam, intr)
    assert abs(depth[32, 32] - 0.5) < 1e-4 and ids[32, 32] == scene.geometry_ids[0]
    assert depth[0, 0] == 0 and ids[0, 0] == -1


@pytest.mark.parametrize("name", ["top", "all"])
def test_shipped_weights_reproduce_their_card(name):
    """The card's fast-subset figure (YCB test objects, labelled analytically) comes out again."""
    card_path = checkpoint.WEIGHTS_DIR / f"gqcnn_{name}.json"
    if not card_path.exists():
        pytest.skip(f"model {name!r} not shipped")
    card = json.loads(card_path.read_text())
    for key in ("config", "minutes", "validation", "test", "check"):
        assert key in card, f"model card {card_path.name} lacks {key!r}"
    c = card["check"]
    metrics = gqcnn_train.fast_check(name, c["objects"], c["views"], c["seed"], c["views_per_object"])
    assert metrics["n"] == c["n"]
    assert abs(metrics["balanced_accuracy"] - c["balanced_accuracy"]) < 0.01
    assert abs(metrics["ap"] - c["ap"]) < 0.01


def test_policy_plans_grasps_on_a_box_seen_at_45_degrees():
    if not (checkpoint.WEIGHTS_DIR / "gqcnn_top.pt").exists():
        pytest.skip("model 'top' not shipped")
    from scenegrasp.core.grasping.policy import GraspPolicy

    box = _box_on_table()
    scene = analytic.SceneGeometry([box], cast_table=True)
    cam = camera_on_sphere(np.array([0, 0, 0.03]), 0.9, np.deg2rad(45), 0.0)
    depth, ids = raycast_depth(scene.raycaster, cam, KINECT)
    mask = (ids == scene.geometry_ids[0]).astype(np.int32)
    result = GraspPolicy("top").plan(depth, KINECT, cam, mask, top_k=5)
    assert 0 < len(result.grasps) <= 5
    assert set(result.timings_ms) == {"resample", "network", "select"}
    qualities = [g.quality for g in result.grasps]
    assert qualities == sorted(qualities, reverse=True)
    for g in result.grasps:
        assert is_rigid(g.pose) and np.allclose(g.pose[:3, 2], cam[:3, 2], atol=1e-6)
        assert np.linalg.norm(g.pose[:2, 3]) < 0.06 and 0 < g.width <= 0.08 and g.object_id == 1


def test_bf16_plans_the_grasps_fp32_plans():
    """core/precision.py: bf16 (autocast) and fp32 give the same best grasp on the 45 deg box,
    qualities within 0.02, as float32 for numpy; a format that does not exist is refused by name."""
    if not (checkpoint.WEIGHTS_DIR / "gqcnn_top.pt").exists():
        pytest.skip("model 'top' not shipped")
    from scenegrasp.core.grasping.policy import GraspPolicy
    from scenegrasp.core.precision import resolve_precision

    scene = analytic.SceneGeometry([_box_on_table()], cast_table=True)
    cam = camera_on_sphere(np.array([0, 0, 0.03]), 0.9, np.deg2rad(45), 0.0)
    depth, ids = raycast_depth(scene.raycaster, cam, KINECT)
    mask = (ids == scene.geometry_ids[0]).astype(np.int32)
    fp32, bf16 = (GraspPolicy("top", precision=p).plan(depth, KINECT, cam, mask, top_k=5).grasps for p in ("fp32", "bf16"))
    assert fp32 and bf16 and np.linalg.norm(fp32[0].pose[:3, 3] - bf16[0].pose[:3, 3]) < 0.005
    assert abs(fp32[0].quality - bf16[0].quality) < 0.02 and isinstance(bf16[0].quality, float)
    with pytest.raises(ValueError, match="fp16"):
        resolve_precision("fp16", "cpu")


def test_mixed_precision_runs_only_the_grasp_network_in_bf16():
    """core/precision.py: ``mixed`` puts the grasp network in bf16 and keeps the completion in fp32."""
    if not (checkpoint.WEIGHTS_DIR / "gqcnn_top.pt").exists():
        pytest.skip("model 'top' not shipped")
    from scenegrasp.core.completion.complete import ShapeCompleter
    from scenegrasp.core.grasping.policy import GraspPolicy

    assert GraspPolicy("top", precision="mixed").precision == "bf16"
    assert ShapeCompleter(precision="mixed").precision == "fp32"
    assert (GraspPolicy("top", precision="fp32").precision, ShapeCompleter(precision="bf16").precision) == ("fp32", "bf16")


@pytest.mark.parametrize("elevation", [27, 45])
def test_policy_grasps_are_not_in_the_air_above_a_low_box(elevation):
    """Seen from the side, a low box's far top face lies well behind its nearest point: depths in
    front of the surface at a grasp's centre would put the TCP in the air above it."""
    if not (checkpoint.WEIGHTS_DIR / "gqcnn_top.pt").exists():
        pytest.skip("model 'top' not shipped")
    from scenegrasp.core.grasping.policy import GraspPolicy

    box = trimesh.creation.box(extents=(0.18, 0.09, 0.04))
    box.apply_translation([0, 0, 0.02])
    scene = analytic.SceneGeometry([box], cast_table=True)
    cam = camera_on_sphere(np.array([0, 0, 0.02]), 0.6, np.deg2rad(elevation), 0.3)
    depth, ids = raycast_depth(scene.raycaster, cam, KINECT)
    result = GraspPolicy("top").plan(depth, KINECT, cam, (ids == scene.geometry_ids[0]).astype(np.int32), top_k=30)
    assert result.grasps and max(g.pose[2, 3] for g in result.grasps) < 0.04 + 0.005


def test_policy_takes_the_deepest_near_best_depth_per_angle():
    from scenegrasp.core.grasping.policy import choose_depths

    prob = np.zeros((3, 2, 1, 2))  # 3 depths (shallow first), 2 angles, a 1 x 2 grid of cells
    prob[:, 0, 0, 0] = [0.97, 0.94, 0.60]  # the middle depth is within 0.035 of the best
    prob[:, 1, 0, 0] = [0.10, 0.20, 0.93]  # only the deepest is good at this angle
    prob[:, 1, 0, 1] = [0.99, 0.50, 0.40]  # only the shallowest
    depth, quality = choose_depths(prob, tolerance=0.035)
    assert depth.tolist() == [[[1, 2]], [[2, 0]]]
    assert np.allclose(quality, [[[0.94, 0.0]], [[0.93, 0.99]]])


def test_greedy_nms_keeps_spaced_grasps_on_one_smooth_hill():
    """One smooth quality hill (an apple's top) yields several grasps, best first, each far enough
    in position or angle from the ones kept before (local maxima alone keep only the summit)."""
    from scenegrasp.core.grasping.policy import greedy_nms

    iy, ix = np.indices((9, 9))
    hill = np.exp(-((iy - 4) ** 2 + (ix - 4) ** 2) / 20.0)
    q = np.stack([hill * (1.0 - 0.01 * a) for a in range(16)])  # 16 angle bins, the first best
    q[:, 0, :] = 0.0  # never kept, however far from the others
    bins, rows, cols = greedy_nms(q, radius=2.0, angle_separation=4, top_k=12)
    assert len(bins) == 12 and (bins[0], rows[0], cols[0]) == (0, 4, 4)
    assert np.all(np.diff(q[bins, rows, cols]) <= 0) and np.all(rows > 0)
    turn = np.abs(bins[:, None] - bins[None])
    close = (np.hypot(rows[:, None] - rows[None], cols[:, None] - cols[None]) < 2.0) & (np.minimum(turn, 16 - turn) < 4)
    assert not (close & ~np.eye(12, dtype=bool)).any()
    assert {0, 4, 8, 12} <= set(bins[(rows == 4) & (cols == 4)].tolist())  # the summit at four angles, 45 deg apart
    assert len(greedy_nms(q, 2.0, 4, top_k=10_000)[0]) < (q > 0).sum()


def test_depth_bins_stop_at_the_fingertips_limit():
    from scenegrasp.core.grasping.policy import DEPTH_BINS, DEPTH_RANGE, FIRST_DEPTH, MIN_FIRST_DEPTH, depth_bins

    tall = depth_bins(0.5, 0.7)  # a tall object: the full range
    assert len(tall) == DEPTH_BINS and np.allclose([tall[0], tall[-1]], [0.5 + FIRST_DEPTH, 0.5 + FIRST_DEPTH + DEPTH_RANGE])
    low = depth_bins(0.5, 0.53)  # a 3 cm range left: as many depths, closer together
    assert len(low) == DEPTH_BINS and np.allclose([low[0], low[-1]], [0.5 + FIRST_DEPTH, 0.53])
    assert np.allclose(np.diff(low), np.diff(low)[0])
    assert np.allclose(depth_bins(0.5, 0.503), [0.503])  # thinner than FIRST_DEPTH above the limit: the limit
    assert np.allclose(depth_bins(0.5, 0.501), [0.5 + MIN_FIRST_DEPTH])  # past the limit: ruled out later


def test_policy_places_grasps_on_the_noise_free_geometry_with_fingertips_above_the_table():
    """A 1.5 cm plate and a 4 cm box seen from above: the network rates deep grasps as well as
    shallow ones, so the fingertips' limit (the deepest surface in the crop, less TIP_CLEARANCE)
    keeps every grasp off the table; with the noise-free view given, a depth image scaled by 3 %
    (the paper's Gamma noise) moves no grasp's height."""
    if not (checkpoint.WEIGHTS_DIR / "gqcnn_top.pt").exists():
        pytest.skip("model 'top' not shipped")
    from scenegrasp.core import hand
    from scenegrasp.core.grasping.policy import TIP_CLEARANCE, GraspPolicy
    from scenegrasp.core.views import render_views

    policy = GraspPolicy("top")
    for height in (0.015, 0.04):
        block = trimesh.creation.box(extents=(0.12, 0.05, height))
        block.apply_translation([0, 0, height / 2])
        view = render_views(analytic.SceneGeometry([block], cast_table=True), "stg", np.random.default_rng(0))[0]
        clean = policy.plan(view.geometry, view.intrinsics, view.camera_pose, view.mask, top_k=10).grasps
        assert clean
        for g in clean:
            tip_z = g.pose[2, 3] + hand.FINGERTIP_BEYOND_TCP * g.pose[2, 2]
            assert TIP_CLEARANCE - 0.001 <= tip_z and g.pose[2, 3] < height
        scaled = policy.plan(1.03 * view.geometry, view.intrinsics, view.camera_pose, view.mask, top_k=10, geometry=view.geometry).grasps
        assert scaled
        for g in scaled:
            tip_z = g.pose[2, 3] + hand.FINGERTIP_BEYOND_TCP * g.pose[2, 2]
            assert TIP_CLEARANCE - 0.001 <= tip_z and g.pose[2, 3] < height
        if height < 0.017:  # the plate has one depth: every grasp at the same height, noise or not
            assert np.ptp([g.pose[2, 3] for g in clean + scaled]) < 0.001
        unplaced = policy.plan(1.03 * view.geometry, view.intrinsics, view.camera_pose, view.mask, top_k=10).grasps
        assert min(g.pose[2, 3] for g in unplaced) < min(g.pose[2, 3] for g in clean) - 0.01  # 3 % of 60 cm
    with pytest.raises(ValueError, match="geometry"):
        policy.plan(view.depth, view.intrinsics, view.camera_pose, view.mask, geometry=view.geometry[1:])
