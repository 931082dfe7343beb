"""Does the grasp network read renderings of completed shapes as it reads those of true ones?
(issue 17, item 3: networks trained for the views they see.)

The planner (STG) asks the top-view network about a rendering of the completed scene, but the
network was trained on renderings of true meshes. For each object of a set (default: val), the
datagen's own views are made again (gqcnn_data.labelled_views: same stable poses, top cameras,
candidates and true labels, for ``--seed``). Each object is also seen from an input camera 45 deg
above the table (gqcnn_data.completed_mesh: the object's points over the table margin in a noisy
ray cast), completed by the shipped completion network, and the completed mesh is rendered from
the same top camera with the same noise model. Every candidate then has two crops at the same pixel and depth: from the true
rendering and from the completed one; and two labels: the true one (the datagen's) and the
analytic label on the completed mesh.

Printed, for the shipped ``top`` network (or ``--model``), among candidates clear of the table
(the ones a planner that knows the table asks about):
- true crops against true labels: the datagen's figure (what the model card measures);
- completed crops against true labels: the network on what STG shows it, judged by the truth;
- completed crops against completed labels: how far the network follows the shape it is shown;
- each view's best-rated candidate (as the planner picks, among those collision-free on the shape
  it sees): the share whose true label is positive, for true and for completed crops.
These candidates are the datagen's, made on the true mesh (antipodal pairs and pixels of the true
object), so fewer of them are antipodal on the completed shape than a planner's own would be. So
the completed view also gets candidates of its own, made on the completed mesh as the datagen
makes them on a true one (gqcnn_data.label_view with ``truth``), labelled on the true mesh: the
network's figures on those against their true labels, and the best-rated one per view.

Run: ``python research/completed_views.py --objects val --views-per-object 2 --out F.json``.
"""

from __future__ import annotations

import argparse
import json

import numpy as np
from tqdm import tqdm

from scenegrasp.core.camera import raycast_depth
from scenegrasp.core.completion.complete import ShapeCompleter
from scenegrasp.core.grasping import analytic, fcgqcnn
from scenegrasp.core.grasping.image_grasps import extract_crops
from scenegrasp.core.noise import paper_noise
from scenegrasp.sim.objects import object_names
from scenegrasp.training.gqcnn_data import DatagenConfig, completed_mesh, label_view, labelled_views, view_intrinsics
from scenegrasp.training.gqcnn_train import classification_metrics, predict

INPUT_ELEVATION = np.deg2rad(45.0)  # rad: the camera the object is completed from


def compare_view(view: dict, mesh, completed, rng: np.random.Generator) -> dict[str, np.ndarray]:
    """The view's candidates with their crops of the ``completed`` mesh's rendering (the same
    pixels and depths as those of the true ``mesh``) and their labels on it (arrays over G)."""
    scene = analytic.SceneGeometry([completed], cast_table=True)
    clean, _ = raycast_depth(scene.raycaster, view["camera_pose"], view_intrinsics(mesh, view["camera_pose"]))
    crops = extract_crops(paper_noise(clean, rng), view["rows"], view["cols"], view["depths"]).astype(np.float16)
    quality, free = analytic.label(scene, view["poses"], rng)
    return {"completed_crops": crops, "completed_free": free, "completed_positive": quality >= analytic.POSITIVE_QUALITY}


def best_positive(scores: np.ndarray, candidates: np.ndarray, positive: np.ndarray) -> float | None:
    """Whether the best-scored of ``candidates`` (bool mask) is ``positive``; None if there is none."""
    if not candidates.any():
        return None
    return float(positive[np.flatnonzero(candidates)[np.argmax(scores[candidates])]])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--objects", default="val")
    parser.add_argument("--model", default="top")
    parser.add_argument("--views-per-object", type=int, default=2)
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--out", required=True)
    args = parser.parse_args()
    model, _ = fcgqcnn.load(args.model)
    completer, rng = ShapeCompleter(), np.random.default_rng(args.seed)
    own_rng = np.random.default_rng([args.seed, 1])  # the completed views' own candidates draw apart, so the rest repeats
    config = DatagenConfig(objects=object_names(args.objects), views="top", views_per_object=args.views_per_object, seed=args.seed)
    parts, own, best = [], [], {"true crops": [], "completed crops": [], "completed view's own candidates": []}
    for shard in tqdm(range(config.n_shards), desc="completed views", unit="shard"):
        for _, mesh, view, _ in labelled_views(config, shard):
            completed = completed_mesh(mesh, completer, rng, INPUT_ELEVATION)
            if completed is None:
                continue
            both = compare_view(view, mesh, completed, rng)
            clear = view["clear_of_table"]
            true_scores = predict(model, view["crops"], view["bins"])
            completed_scores = predict(model, both["completed_crops"], view["bins"])
            for name, scores, free in (("true crops", true_scores, view["collision_free"]), ("completed crops", completed_scores, both["completed_free"])):
                best[name].append(best_positive(scores, clear & free, view["positive"]))
            parts.append(
                {
                    "true": true_scores[clear],
                    "completed": completed_scores[clear],
                    "positive": view["positive"][clear],
                    "completed_positive": both["completed_positive"][clear],
                }
            )
            planner_view = label_view(completed, view["camera_pose"], own_rng, truth=mesh)
            scores = predict(model, planner_view["crops"], planner_view["bins"])
            kept = planner_view["clear_of_table"]
            seen_free = analytic.collision_free(analytic.SceneGeometry([completed]), planner_view["poses"])
            best["completed view's own candidates"].append(best_positive(scores, kept & seen_free, planner_view["positive"]))
            own.append({"scores": scores[kept], "positive": planner_view["positive"][kept]})
    cat = {key: np.concatenate([p[key] for p in parts]) for key in parts[0]}
    metrics = {
        "true crops, true labels": classification_metrics(cat["positive"], cat["true"]),
        "completed crops, true labels": classification_metrics(cat["positive"], cat["completed"]),
        "completed crops, labels on the completed mesh": classification_metrics(cat["completed_positive"], cat["completed"]),
        "true crops, labels on the completed mesh": classification_metrics(cat["completed_positive"], cat["true"]),
        "completed view's own candidates, true labels": classification_metrics(
            np.concatenate([o["positive"] for o in own]), np.concatenate([o["scores"] for o in own])
        ),
    }
    best_share = {
        name: {"views": len([b for b in v if b is not None]), "true_label_positive": float(np.mean([b for b in v if b is not None]))}
        for name, v in best.items()
    }
    for name, m in metrics.items():
        print(f"{name:48s} balanced accuracy {m['balanced_accuracy']:.3f}  precision {m['precision']:.3f}  AP {m['ap']:.3f}  n {m['n']}")
    for name, b in best_share.items():
        print(f"best-rated candidate per view, {name:32s}: true label positive in {100 * b['true_label_positive']:.1f} % of {b['views']} views")
    with open(args.out, "w") as f:
        json.dump(
            {
                "objects": args.objects,
                "model": args.model,
                "views_per_object": args.views_per_object,
                "seed": args.seed,
                "views": len(parts),
                "metrics": metrics,
                "best_rated": best_share,
            },
            f,
            indent=1,
        )


if __name__ == "__main__":
    main()
