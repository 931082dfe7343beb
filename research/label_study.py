"""Which terms of a grasp label predict what the simulator does with the grasp (issue 17, item 2).

For each object of a set (default: val), resting at the workspace centre at a few yaws, the
analytic oracle (grasping/analytic.py, on the true mesh) samples and scores grasps; up to
``--per-scene`` collision-free ones with positive quality, spread over the quality range, are
each executed in MuJoCo with the full single-object trial (lift, move back, rotate +-90 deg).
Every executed grasp is written with its outcome and the candidate label terms, measured on the
true mesh at the unperturbed pose:

- quality: probability of force closure (the current label);
- com_arm_m: distance of the object's centre of mass from the line through the two contacts;
- gravity_torque_nm: the torque of the object's weight (world -z) about the contact line at the
  grasp pose (the lift is a translation, so it holds while lifting);
- pad_offset_m: the farther of the two contact patches' centres from the middle of its pad, along
  the finger;
- patch_fraction: the smaller of the two pads' shares of their ray grid in the contact patch
  (analytic.close_jaws: within PATCH_DEPTH of the first touch; contact area);
- cone_margin_rad: the smaller of the two contacts' angles inside their friction cone (mu
  analytic.FRICTION_MEAN, 0.5);
- width_m, mass_kg.

Then prints, for each term, the ROC AUC of "held" against it among grasps that closed on the
object (the drops), and among all executed grasps. Run: ``python research/label_study.py --out F.json``.
"""

from __future__ import annotations

import argparse
import json

import numpy as np
from tqdm import tqdm

from scenegrasp.core import hand
from scenegrasp.core.grasping import analytic
from scenegrasp.core.grasping.ranking import centres_of_mass
from scenegrasp.sim.objects import load_objects
from scenegrasp.sim.scenes import place_single
from scenegrasp.sim.trial import run_trial
from scenegrasp.sim.world import World

GRAVITY = 9.81


def terms(scene: analytic.SceneGeometry, poses: np.ndarray, com: np.ndarray, mass: float) -> dict[str, np.ndarray]:
    """Candidate label terms of ``poses`` (G, 4, 4) on the one-mesh ``scene``; com (3,) m, mass kg."""
    points, normals, _, patch_share = analytic.close_jaws(scene, poses)
    line = points[:, 1] - points[:, 0]
    axis = line / np.maximum(np.linalg.norm(line, axis=1, keepdims=True), 1e-9)
    rel = com - points[:, 0]
    arm = np.linalg.norm(rel - np.sum(rel * axis, axis=1, keepdims=True) * axis, axis=1)
    torque = mass * GRAVITY * np.abs(np.sum(np.cross(rel, [0.0, 0.0, -1.0]) * axis, axis=1))
    mid_z = hand.FINGERTIP_BEYOND_TCP - hand.PAD_LENGTH / 2
    local = np.einsum("gji,gkj->gki", poses[:, :3, :3], points - poses[:, None, :3, 3])  # contacts in the TCP frame
    cos = np.stack([np.sum(-normals[:, 0] * axis, axis=1), np.sum(normals[:, 1] * axis, axis=1)], axis=1)
    margin = np.arctan(analytic.FRICTION_MEAN) - np.arccos(np.clip(cos, -1, 1))
    return {
        "com_arm_m": arm,
        "gravity_torque_nm": torque,
        "pad_offset_m": np.abs(local[:, :, 2] - mid_z).max(axis=1),
        "patch_fraction": patch_share.min(axis=1),
        "cone_margin_rad": margin.min(axis=1),
    }


def auc(score: np.ndarray, label: np.ndarray) -> float:
    """ROC AUC of ``score`` for ``label`` (True = positive); nan when one class is missing."""
    pos, neg = score[label], score[~label]
    if not len(pos) or not len(neg):
        return float("nan")
    order = np.argsort(np.concatenate([pos, neg]), kind="stable")
    ranks = np.empty(len(order))
    ranks[order] = np.arange(1, len(order) + 1)
    return float((ranks[: len(pos)].sum() - len(pos) * (len(pos) + 1) / 2) / (len(pos) * len(neg)))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--objects", default="val")
    ap.add_argument("--yaws", default="0,144")
    ap.add_argument("--per-scene", type=int, default=6)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", required=True)
    args = ap.parse_args()
    objects = load_objects(args.objects)
    yaws = [float(y) for y in args.yaws.split(",")]
    rows = []
    for k, obj in enumerate(tqdm(objects, desc="label study", unit="object")):
        world = World.build([obj])
        for yaw in yaws:
            rng = np.random.default_rng([args.seed, k, int(yaw)])
            world.reset()
            world.park_hand()
            place_single(world, 0, np.deg2rad(yaw))
            mesh = obj.mesh.copy()
            mesh.apply_transform(world.object_pose(0))
            grasps = analytic.plan_on_meshes([mesh], rng)
            good = np.flatnonzero(grasps.quality > 0)
            if not len(good):
                continue
            good = good[np.argsort(grasps.quality[good])]
            pick = good[np.unique(np.linspace(0, len(good) - 1, args.per_scene).round().astype(int))]
            scene = analytic.SceneGeometry([mesh])
            poses = grasps.poses[pick]
            found = terms(scene, poses, centres_of_mass([mesh])[0], obj.mass)
            for j, g in enumerate(pick):
                world.reset()
                world.park_hand()
                place_single(world, 0, np.deg2rad(yaw))
                result = run_trial(world, grasps.poses[g], grasps.widths[g])
                values = {"quality": grasps.quality[g], "width_m": grasps.widths[g], "mass_kg": obj.mass, **{key: v[j] for key, v in found.items()}}
                rows.append(
                    {"object": obj.name, "yaw": yaw, "reason": result.reason, "held": result.success, **{key: round(float(v), 5) for key, v in values.items()}}
                )
    with open(args.out, "w") as f:
        json.dump(rows, f, separators=(",", ":"))
    held = np.array([r["held"] for r in rows])
    closed = np.array([r["reason"] != "nothing between the fingers after closing" for r in rows])
    print(f"{len(rows)} grasps executed, {held.mean():.3f} held; {closed.mean():.3f} closed on the object")
    for key in ("quality", "com_arm_m", "gravity_torque_nm", "pad_offset_m", "patch_fraction", "cone_margin_rad", "width_m", "mass_kg"):
        values = np.array([r[key] for r in rows])
        print(f"{key:>18}: AUC held | closed {auc(values[closed], held[closed]):.3f}   held | all {auc(values, held):.3f}")


if __name__ == "__main__":
    main()
