"""Pipeline stages that need no trained weights: views, reach, ranking, request validation."""

import io
from pathlib import Path

import numpy as np
import pytest
import trimesh

from scenegrasp.api.schemas import MAX_SIDE, RequestError, check_depth, decode_depth, make_frame, parse_request_json
from scenegrasp.core.geometry import is_rigid
from scenegrasp.core.grasping.analytic import SceneGeometry
from scenegrasp.core.grasping.grasp import Grasp, grasp_frames, top_down_pose
from scenegrasp.core.grasping.ranking import (
    completed_label,
    method_sample_order,
    order_by_samples,
    rank,
)
from scenegrasp.core.kinematics import TCP_OFFSET, ArmReach
from scenegrasp.core.views import render_views, view_poses
from scenegrasp.sim.cell import SIM_BASE


def _box(x=0.0, size=0.05):
    box = trimesh.creation.box(extents=(size, size, size))
    box.apply_translation([x, 0, size / 2])
    return box


def test_view_sets_are_the_papers():
    target = np.zeros(3)
    stg, sag = view_poses("stg", target), view_poses("sag", target)
    assert [n for n, _ in stg] == ["top"] and len(sag) == 6
    for _, pose in sag:
        assert is_rigid(pose)
        assert np.isclose(np.linalg.norm(pose[:3, 3] - target), 0.6)
    side_elevations = [np.degrees(np.arcsin(p[2, 3] / 0.6)) for _, p in sag[1:]]
    assert np.allclose(side_elevations, 90 - np.degrees(np.arctan(2.0)))
    with pytest.raises(ValueError, match="unknown view set"):
        view_poses("all", target)


def test_rendered_views_see_each_mesh_under_its_own_mask():
    views = render_views(SceneGeometry([_box(-0.06), _box(0.06)], cast_table=True), "sag", np.random.default_rng(0))
    with pytest.raises(ValueError, match="cast_table"):
        render_views(SceneGeometry([_box()]), "stg", np.random.default_rng(0))  # without the table in its views
    assert len(views) == 6
    for v in views:
        assert v.depth.shape == v.mask.shape and v.depth.dtype == np.float32
        assert set(np.unique(v.mask)) == {0, 1, 2}
        # the noise is the paper's: small, and only where there is a reading
        assert np.all(v.depth[v.mask > 0] > 0.3) and np.all(v.depth[v.mask > 0] < 0.9)


@pytest.fixture(scope="module")
def reach():
    return ArmReach("panda", SIM_BASE)


def test_panda_reach_inside_and_outside_its_workspace(reach):
    centre = top_down_pose(np.array([0.0, 0.0, 0.05]), np.array([1.0, 0.0]))
    far = top_down_pose(np.array([0.0, 1.2, 0.05]), np.array([1.0, 0.0]))
    assert reach.reachable(np.array([centre, far])).tolist() == [True, False]
    q, used = reach.joint_solution(centre)
    assert np.all(q >= reach.lower) and np.all(q <= reach.upper)
    # a grasp and its half-turned twin are the same grasp for the parallel jaw
    assert np.allclose(used[:3, 3], centre[:3, 3]) and np.allclose(used[:3, 2], centre[:3, 2])
    # 30 deg above the table, pointing away from the robot (the baseline's grasps from a 30 deg camera)
    low = grasp_frames(np.array([[0, 0, 0.05]]), np.array([[1.0, 0, 0]]), np.array([[0, 0.87, -0.5]]))[0]
    assert reach.reachable(low[None])[0]


def test_panda_kinematics_match_pybullet(reach):
    """The chain shipped in core/robots (what the reach check uses) against pybullet's own Panda URDF."""
    import pybullet as pb
    import pybullet_data

    from scenegrasp.core.geometry import quat_xyzw

    client = pb.connect(pb.DIRECT)
    try:
        robot = pb.loadURDF(
            f"{pybullet_data.getDataPath()}/franka_panda/panda.urdf",
            reach.base_pose[:3, 3].tolist(),
            quat_xyzw(reach.base_pose[:3, :3]).tolist(),
            useFixedBase=True,
            physicsClientId=client,
        )
        hand = [pb.getJointInfo(robot, j, physicsClientId=client)[12] for j in range(pb.getNumJoints(robot, physicsClientId=client))].index(b"panda_hand")
        qs = np.random.default_rng(3).uniform(reach.lower, reach.upper, (10, 7))
        poses, _, _ = reach.forward(qs)
        for q, pose in zip(qs, poses, strict=True):
            for j, qj in enumerate(q):
                pb.resetJointState(robot, j, qj, physicsClientId=client)
            state = pb.getLinkState(robot, hand, computeForwardKinematics=True, physicsClientId=client)
            assert np.allclose(state[4], pose[:3, 3], atol=1e-6)
            assert np.allclose(np.reshape(pb.getMatrixFromQuaternion(state[5]), (3, 3)), pose[:3, :3], atol=1e-6)
    finally:
        pb.disconnect(client)
    # the solver's answer puts the TCP on the grasp
    grasp = top_down_pose(np.array([0.1, 0.05, 0.04]), np.array([1.0, 1.0]))
    q, used = reach.joint_solution(grasp)
    tip = reach.forward(q[None])[0][0]
    assert np.linalg.norm(tip[:3, 3] + TCP_OFFSET * tip[:3, 2] - used[:3, 3]) < 0.005


def test_rank_prefers_grasps_near_the_centre_of_mass():
    from scenegrasp.core.grasping.ranking import centres_of_mass

    bar = trimesh.creation.box(extents=(0.3, 0.04, 0.04))
    centre = centres_of_mass([bar])[0]
    assert np.allclose(centre, 0.0, atol=1e-9)
    end = Grasp(top_down_pose(np.array([0.13, 0, 0.02]), np.array([0, 1.0])), 0.05, 0.9, object_id=1)
    middle = Grasp(top_down_pose(np.array([0.01, 0, 0.02]), np.array([0, 1.0])), 0.05, 0.8, object_id=1)
    assert [g.quality for g in rank([end, middle], None, None, 2)] == [end.quality, middle.quality]
    assert [g.quality for g in rank([end, middle], None, None, 2, centres={1: centre})] == [middle.quality, end.quality]
    assert end.score is None and middle.score is None  # ranking scores copies; the grasps it was given are unchanged


def test_rank_puts_top_view_grasps_before_side_view_ones_rated_a_little_better():
    from scenegrasp.core.grasping.ranking import SIDE_VIEW_PENALTY

    pose = top_down_pose(np.array([0, 0, 0.02]), np.array([0, 1.0]))
    top = Grasp(pose, 0.05, 0.5, view="top")
    side = Grasp(pose, 0.05, 0.5 + SIDE_VIEW_PENALTY / 2, view="side3")
    far_better_side = Grasp(pose, 0.05, 0.5 + 2 * SIDE_VIEW_PENALTY, view="side0")
    ranked = rank([side, top, far_better_side], None, None, 3)
    assert [g.view for g in ranked] == ["side0", "top", "side3"]
    assert ranked[1].score == top.quality and np.isclose(ranked[0].score, 0.5 + SIDE_VIEW_PENALTY)


def test_rank_suits_a_region_that_is_part_of_a_bigger_body():
    from scenegrasp.core.grasping.ranking import centres_of_mass

    # a drill cut at its handle: a 4 cm handle region touching a 20 cm body region
    handle = trimesh.creation.box(extents=(0.04, 0.04, 0.04))
    handle.apply_translation([-0.12, 0, 0.02])
    body = trimesh.creation.box(extents=(0.2, 0.04, 0.04))
    body.apply_translation([0.0, 0, 0.02])
    together = centres_of_mass([handle, body], np.array([0, 0]))  # (2 meshes, own / group, 3)
    volumes = np.array([handle.volume, body.volume])
    expected = (volumes[0] * handle.center_mass + volumes[1] * body.center_mass) / volumes.sum()
    assert np.allclose(together[:, 1], expected) and np.allclose(together[:, 0], [handle.center_mass, body.center_mass])
    apart = centres_of_mass([handle, body], np.array([0, 1]))
    assert np.allclose(apart[:, 1], apart[:, 0])
    on_handle = Grasp(top_down_pose(np.array([-0.12, 0, 0.03]), np.array([0, 1.0])), 0.05, 0.95, object_id=1)
    on_body = Grasp(top_down_pose(np.array([-0.03, 0, 0.03]), np.array([0, 1.0])), 0.05, 0.85, object_id=2)
    own = {1: handle.center_mass, 2: body.center_mass}
    assert [g.quality for g in rank([on_handle, on_body], None, None, 2, centres=own)] == [on_handle.quality, on_body.quality]
    both = {1: together[0], 2: together[1]}
    assert [g.quality for g in rank([on_handle, on_body], None, None, 2, centres=both)] == [on_body.quality, on_handle.quality]


def test_rank_drops_colliding_and_unreachable_grasps(reach):
    scene = SceneGeometry([_box()])
    good = Grasp(top_down_pose(np.array([0, 0, 0.035]), np.array([1.0, 0])), 0.06, 0.5)
    inside = Grasp(top_down_pose(np.array([0.02, 0, 0.035]), np.array([1.0, 0])), 0.06, 0.9)  # a finger inside the box
    far = Grasp(top_down_pose(np.array([0, 1.2, 0.035]), np.array([1.0, 0])), 0.06, 0.8)
    out = rank([good, inside, far], scene, reach, max_grasps=5)
    assert [g.quality for g in out] == [good.quality]
    assert [g.quality for g in rank([good, far], None, None, 1)] == [far.quality]  # nothing checked: best quality first


def test_completed_label_is_the_analytic_label_on_the_completed_shapes():
    across = Grasp(top_down_pose(np.array([0, 0, 0.035]), np.array([1.0, 0])), 0.06, 0.5, object_id=1)
    beside = Grasp(top_down_pose(np.array([0.2, 0, 0.035]), np.array([1.0, 0])), 0.06, 0.9, object_id=1)  # nothing between the jaws
    across_label, beside_label = completed_label([across, beside], SceneGeometry([_box()]), np.random.default_rng(0))
    assert across_label >= 0.5 and beside_label == 0.0


def test_order_by_samples_puts_grasps_with_a_positive_label_first():
    grasps = [Grasp(np.eye(4), 0.05, q) for q in (0.9, 0.8, 0.7, 0.6)]
    label = np.array([0.3, 0.6, 0.5, 0.1])  # completed_label's: positive from analytic.POSITIVE_QUALITY on
    assert [g.quality for g in order_by_samples(grasps, label, "mean")] == [0.9, 0.8, 0.7, 0.6]
    assert [g.quality for g in order_by_samples(grasps, label, "label")] == [0.8, 0.7, 0.9, 0.6]
    for order in ("best", "default", "support"):  # "default" is resolved per method before (method_sample_order)
        with pytest.raises(ValueError, match=f"cannot order grasps by '{order}'"):
            order_by_samples(grasps, label, order)
    assert [method_sample_order("default", m) for m in ("stg", "sag", "baseline")] == ["label", "mean", "mean"]
    assert method_sample_order("label", "sag") == "label" and method_sample_order("label", "baseline") == "mean"
    with pytest.raises(ValueError, match="unknown sample order 'best'"):
        method_sample_order("best", "stg")


def test_checking_best_first_in_batches_keeps_the_answer_of_checking_all(reach, monkeypatch):
    """rank stops checking once max_grasps passed; on a grid of grasps over and around a box (some
    colliding, some out of reach) its answer is the full check's, grasp for grasp."""
    from scenegrasp.core.grasping import ranking

    scene = SceneGeometry([_box()])
    rng = np.random.default_rng(0)
    grasps = [
        Grasp(top_down_pose(np.array([x, y, 0.035]), np.array([np.cos(a), np.sin(a)])), 0.06, float(q))
        for x, y, a, q in zip(rng.uniform(-0.05, 0.05, 60), rng.uniform(-0.05, 1.2, 60), rng.uniform(0, np.pi, 60), rng.random(60), strict=True)
    ]
    cases = [(k, checks) for k in (1, 3, 60) for checks in (5, 80)]  # 5: the reach budget ends inside a batch
    batched = {case: rank(grasps, scene, reach, max_grasps=case[0], max_reach_checks=case[1]) for case in cases}
    monkeypatch.setattr(ranking, "CHECK_BATCH", 1000)  # one batch: every grasp checked
    dropped = {}
    assert 3 < len(rank(grasps, scene, reach, max_grasps=60, dropped=dropped)) < 60 and dropped["collision"] and dropped["reach"]
    for (k, checks), answer in batched.items():
        full = rank(grasps, scene, reach, max_grasps=k, max_reach_checks=checks)
        assert [(g.quality, g.pose.tobytes()) for g in answer] == [(g.quality, g.pose.tobytes()) for g in full], (k, checks)


def _npy(a) -> bytes:
    buf = io.BytesIO()
    np.save(buf, a)
    return buf.getvalue()


def test_request_validation_names_fields():
    ok = '{"intrinsics": {"fx_px": 500, "fy_px": 500, "cx_px": 32, "cy_px": 24}, "camera_pose": {"position_m": [0, 0, 1], "orientation_xyzw": [1, 0, 0, 0]}}'
    model = parse_request_json(ok)
    assert model.method == "stg" and model.max_grasps == 10 and model.options.seed == 0
    assert np.allclose(model.camera_pose.matrix(), [[1, 0, 0, 0], [0, -1, 0, 0], [0, 0, -1, 1], [0, 0, 0, 1]])  # looking down
    for broken, field in [
        (ok.replace('"fx_px": 500', '"fx_px": "x"'), "request.intrinsics.fx_px"),
        (ok[:-1] + ', "method": "x"}', "request.method"),
        (ok.replace("[1, 0, 0, 0]", "[1, 0, 0, 1]"), "request.camera_pose.orientation_xyzw"),
        (ok.replace("[0, 0, 1]", "[0, NaN, 1]"), "request.camera_pose.position_m"),
        (ok[:-1] + ', "options": {"seed": -1}}', "request.options.seed"),
    ]:
        with pytest.raises(RequestError) as err:
            parse_request_json(broken)
        assert err.value.field == field, broken
    depth = np.full((48, 64), 0.8, np.float32)
    depth[0, 0] = np.nan
    assert decode_depth(_npy(depth))[0, 0] == 0.0
    for bad in (depth.astype(np.float64), depth[None], np.zeros_like(depth), -depth):
        with pytest.raises(RequestError) as err:
            decode_depth(_npy(bad))
        assert err.value.field == "depth"
    largest = np.full((MAX_SIDE, MAX_SIDE), 0.8, np.float32)  # 64 MiB of pixels and the .npy header: within the upload limit
    assert decode_depth(_npy(largest)).shape == (MAX_SIDE, MAX_SIDE)
    with pytest.raises(RequestError, match="outside"):  # one row more is within the bytes, refused for its shape
        decode_depth(_npy(np.full((MAX_SIDE + 1, MAX_SIDE), 0.8, np.float32)))
    del largest
    frame = make_frame(check_depth(np.full((48, 64), 0.8, np.float32)), model)
    assert frame.intrinsics.width == 64
    with pytest.raises(RequestError) as err:
        make_frame(check_depth(np.full((48, 64), 0.8, np.float32)), parse_request_json(ok.replace('"cx_px": 32', '"cx_px": 99')))
    assert err.value.field == "request.intrinsics.cx_px"


def test_plan_seeds_itself_and_leaves_its_answer_alone():
    """The same frame and seed give the same grasps whatever torch's global generator was left at
    (plan seeds the Monte-Carlo dropout itself), and the objects it answers cannot be changed."""
    import dataclasses

    import torch

    from scenegrasp.core.frame import Frame
    from scenegrasp.core.pipeline import GraspPipeline

    frame = Frame.load(Path(__file__).parent / "data" / "mustard_45.npz")
    pipeline = GraspPipeline("cpu")
    torch.manual_seed(1)
    first = pipeline.plan(frame, "stg", max_grasps=5, seed=3)
    torch.manual_seed(2)
    torch.rand(100)
    state = torch.get_rng_state()
    second = pipeline.plan(frame, "stg", max_grasps=5, seed=3)
    assert torch.equal(torch.get_rng_state(), state)  # nor does a plan move it
    assert first.grasps and [g.to_dict() for g in first.grasps] == [g.to_dict() for g in second.grasps]
    assert len(first.objects) == 1 and first.objects[0].point_count > 1000
    with pytest.raises(dataclasses.FrozenInstanceError):
        first.objects[0].bounds = []


def test_ordering_by_the_label_reorders_the_same_grasps(monkeypatch):
    """The label order reorders the same grasps; by default stg orders by the label on the
    completed shapes and sag by the mean shape alone."""
    from scenegrasp.core.frame import Frame
    from scenegrasp.core.pipeline import GraspPipeline

    frame = Frame.load(Path(__file__).parent / "data" / "mustard_45.npz")
    pipeline = GraspPipeline("cpu", sample_order="mean")
    by_mean = pipeline.plan(frame, "stg", max_grasps=8, seed=3).grasps
    pipeline.sample_order = "label"  # the same grasps, reordered
    reordered = pipeline.plan(frame, "stg", max_grasps=8, seed=3).grasps
    assert len(by_mean) > 3 and sorted(g.quality for g in by_mean) == sorted(g.quality for g in reordered)
    import scenegrasp.core.pipeline as pipeline_module  # the label order asks completed_label about the ranked grasps

    monkeypatch.setattr(pipeline_module, "completed_label", lambda grasps, scene, rng: np.arange(len(grasps)) == len(grasps) - 1)
    for order in ("label", "default"):  # stg's own order is the label's (ranking.METHOD_SAMPLE_ORDERS)
        pipeline.sample_order = order
        only_last_positive = pipeline.plan(frame, "stg", max_grasps=8, seed=3).grasps
        assert [g.quality for g in only_last_positive] == [g.quality for g in by_mean[-1:] + by_mean[:-1]]
    pipeline.sample_order = "mean"
    by_mean_sag = [g.quality for g in pipeline.plan(frame, "sag", max_grasps=8, seed=3).grasps]
    pipeline.sample_order = "default"  # sag's own order is the mean shape's: the label is not asked
    assert [g.quality for g in pipeline.plan(frame, "sag", max_grasps=8, seed=3).grasps] == by_mean_sag
    with pytest.raises(ValueError, match="unknown sample order 'best'"):
        GraspPipeline("cpu", sample_order="best")


@pytest.fixture(scope="module")
def brick_30():
    """The foam brick seen from 30 deg: the baseline's grasps approach along the camera's axis,
    many with the hand into the table."""
    from scenegrasp.core.camera import KINECT
    from scenegrasp.sim.camera import DepthRenderer, real_camera_pose
    from scenegrasp.sim.objects import load_objects
    from scenegrasp.sim.scenes import capture, single_object_scene

    world = single_object_scene(load_objects("ycb:061_foam_brick")[0], 0)
    with DepthRenderer(world) as renderer:
        return capture(world, renderer, real_camera_pose(30), KINECT, np.random.default_rng(0))


def _clear_in_cell(frame, grasps) -> np.ndarray:
    """(G,) analytic.clear_of_table of world-frame grasps, tested in the frame's cell (table z = 0)."""
    from scenegrasp.core.geometry import invert
    from scenegrasp.core.grasping.analytic import clear_of_table
    from scenegrasp.core.perception import locate

    to_cell = invert(locate(frame, frame.cell).cell_pose)
    return clear_of_table(np.array([to_cell @ g.pose for g in grasps]))


def test_baseline_table_check_drops_grasps_into_the_table(brick_30):
    """With the check every grasp the baseline keeps clears the table plane."""
    from scenegrasp.core.pipeline import GraspPipeline

    pipeline = GraspPipeline("cpu")
    clear = {}
    for check in (False, True):
        pipeline.baseline_table_check = check
        result = pipeline.plan(brick_30, "baseline", max_grasps=20, seed=0)
        assert result.grasps, f"table check {check}: no grasp"
        clear[check] = _clear_in_cell(brick_30, result.grasps)
        assert (result.diagnostics["dropped_collision_count"] > 0) == check
    assert not clear[False].all() and clear[True].all()


def test_policy_of_a_network_trained_clear_of_the_table_rules_out_grasps_into_it(brick_30, tmp_path):
    """A network whose card says clear_of_table_only never proposes a grasp into the table, so the
    baseline's table check has nothing left to drop; the shipped network's card does not say so."""
    import json
    import shutil

    from scenegrasp.core.checkpoint import WEIGHTS_DIR
    from scenegrasp.core.grasping.policy import GraspPolicy
    from scenegrasp.core.pipeline import GraspPipeline

    clear = tmp_path / "gqcnn_clear.pt"  # the shipped weights under a card that says clear_of_table_only
    shutil.copy(WEIGHTS_DIR / "gqcnn_top.pt", clear)
    card = json.loads((WEIGHTS_DIR / "gqcnn_top.json").read_text())
    card.setdefault("config", {})["clear_of_table_only"] = True
    clear.with_suffix(".json").write_text(json.dumps(card))
    assert GraspPolicy(str(clear)).clear_of_table_only
    pipeline = GraspPipeline("cpu", baseline_table_check=True)
    assert not pipeline.policies["top"].clear_of_table_only
    pipeline.policies["top"].clear_of_table_only = True  # the shipped weights, asked only about grasps clear of the table
    result = pipeline.plan(brick_30, "baseline", max_grasps=20, seed=0)
    assert result.grasps and _clear_in_cell(brick_30, result.grasps).all()
    assert result.diagnostics["dropped_collision_count"] == 0


@pytest.mark.slow
def test_the_stg_sag_planner_asks_sag_only_when_stg_has_no_grasp_worth_trying():
    """stg-sag answers as STG where STG has a grasp rated MIN_QUALITY or more (the foam brick),
    and where it has none (the pudding box lying flat, wider than the stroke from above) with
    SAG's answer on the same frame when SAG rates its best grasp higher."""
    from scenegrasp.bench.planners import make_planner
    from scenegrasp.core.camera import KINECT
    from scenegrasp.sim.camera import DepthRenderer, real_camera_pose
    from scenegrasp.sim.objects import load_objects
    from scenegrasp.sim.scenes import capture, single_object_scene
    from scenegrasp_client.motion import MIN_QUALITY

    def best(grasps):
        return max((g.quality for g in grasps), default=0.0)

    stg, sag, both = make_planner("stg", []), make_planner("sag", []), make_planner("stg-sag", [])
    for name, stg_has_one in (("ycb:061_foam_brick", True), ("ycb:008_pudding_box", False)):
        world = single_object_scene(load_objects(name)[0], 0)
        with DepthRenderer(world) as renderer:
            frame = capture(world, renderer, real_camera_pose(45), KINECT, np.random.default_rng(0))
        from_stg, from_sag = stg.plan(frame), sag.plan(frame)
        assert (best(from_stg) >= MIN_QUALITY) == stg_has_one, (name, best(from_stg))
        expected = from_stg if stg_has_one or best(from_sag) <= best(from_stg) else from_sag
        assert [g.pose.tolist() for g in both.plan(frame)] == [g.pose.tolist() for g in expected]
    assert both.method == "stg"


def test_the_true_shape_planner_grasps_the_true_mesh_whatever_the_camera_saw():
    """stg-true plans on the frame's true mesh at its true pose, not on what the camera saw: two
    cameras on one scene get the same grasps, each centred within the object's bounds; a frame
    without the simulator's ground truth is refused by name. It loads no completion network."""
    from dataclasses import replace

    from scenegrasp.bench.planners import make_planner, true_meshes
    from scenegrasp.core.camera import KINECT
    from scenegrasp.sim.camera import DepthRenderer, real_camera_pose
    from scenegrasp.sim.objects import load_objects
    from scenegrasp.sim.scenes import capture, single_object_scene

    world = single_object_scene(load_objects("ycb:061_foam_brick")[0], 0)
    with DepthRenderer(world) as renderer:
        frames = [capture(world, renderer, real_camera_pose(angle), KINECT, np.random.default_rng(0)) for angle in (30, 90)]
    planner = make_planner("stg-true", [])
    assert planner.pipeline.completer is None  # it completes nothing, so it loads no completion network
    first, second = planner.plan(frames[0]), planner.plan(frames[1])
    assert first and [g.pose.tolist() for g in first] == [g.pose.tolist() for g in second]
    low, high = true_meshes(frames[0], {}, "test")[0].bounds
    centres = np.array([g.pose[:3, 3] for g in first])
    assert ((centres > low - 0.005) & (centres < high + 0.005)).all()
    with pytest.raises(ValueError, match="gt_object_names"):
        planner.plan(replace(frames[0], gt={}))


def test_mask_segmentation_takes_the_frames_instance_mask_and_asks_for_one(brick_30):
    """segmentation "mask": one region per mask label with MIN_REGION_POINTS or more, largest
    first, the background (0) and smaller labels left out; a frame without a mask is refused by
    name, and an unknown segmentation when the pipeline is built."""
    from dataclasses import replace

    from scenegrasp.core.perception import MIN_REGION_POINTS, mask_regions
    from scenegrasp.core.pipeline import GraspPipeline

    segmask = np.zeros((4, 100), np.int32)
    segmask[1, :MIN_REGION_POINTS] = 3
    segmask[2, :] = 7
    segmask[3, : MIN_REGION_POINTS - 1] = 5
    pixels = np.argwhere(np.ones_like(segmask, bool))
    regions = mask_regions(segmask, pixels)
    assert [set(segmask[tuple(pixels[r].T)]) for r in regions] == [{7}, {3}]
    assert [len(r) for r in regions] == [100, MIN_REGION_POINTS]

    from scenegrasp.core.camera import KINECT
    from scenegrasp.core.perception import locate
    from scenegrasp.sim.camera import DepthRenderer, real_camera_pose
    from scenegrasp.sim.objects import load_objects
    from scenegrasp.sim.scenes import capture, clutter_scene

    world = clutter_scene(load_objects("dev-clutter")[:6], 3, "box")
    with DepthRenderer(world) as renderer:
        frame = capture(world, renderer, real_camera_pose(45), KINECT, np.random.default_rng(0))
    located = locate(frame, frame.cell)
    labels, counts = np.unique(frame.segmask[tuple(located.pixels.T)], return_counts=True)
    seen = {int(k) for k, n in zip(labels, counts, strict=True) if k > 0 and n >= MIN_REGION_POINTS}
    assert len(seen) >= 4  # a clutter scene, not one object
    pipeline = GraspPipeline("cpu", segmentation="mask")
    result = pipeline.plan(frame, "stg", seed=0)
    assert sorted(o.point_count for o in result.objects) == sorted(int(n) for k, n in zip(labels, counts, strict=True) if int(k) in seen)
    assert result.grasps
    with pytest.raises(ValueError, match="segmask"):
        pipeline.plan(replace(brick_30, segmask=None), "stg")
    with pytest.raises(ValueError, match="convexity, mask"):
        GraspPipeline("cpu", segmentation="watershed")


@pytest.mark.slow
def test_the_true_shape_planner_sees_the_objects_a_perfect_segmentation_would():
    """In clutter, after an object is taken away, stg-true plans on the true mesh of each object
    with enough located points under its mask label: each region's points lie on its mesh."""
    import trimesh

    from scenegrasp.bench.planners import make_planner
    from scenegrasp.core.camera import KINECT
    from scenegrasp.core.perception import MIN_REGION_POINTS
    from scenegrasp.sim.camera import DepthRenderer, real_camera_pose
    from scenegrasp.sim.objects import load_objects
    from scenegrasp.sim.scenes import capture, clutter_scene

    world = clutter_scene(load_objects("dev-clutter")[:6], 3, "box")
    world.remove_object(1)  # the frame's object ids are no longer its rows
    with DepthRenderer(world) as renderer:
        frame = capture(world, renderer, real_camera_pose(45), KINECT, np.random.default_rng(0))
    planner = make_planner("stg-true", [])
    meshes, located, regions = planner.visible(frame)
    assert len(meshes) == len(regions) >= 3 and all(len(r) >= MIN_REGION_POINTS for r in regions)
    for k, region in enumerate(regions, start=1):
        distance = np.abs(trimesh.proximity.signed_distance(meshes[k], located.points[region[:200]]))
        assert np.median(distance) < 0.005, (k, np.median(distance))
    assert planner.plan(frame)
