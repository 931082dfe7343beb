"""How well can any network score against the grasp network's labels? (issue 17, item 3)

The label of a training or test grasp is the robust analytic quality, a Monte-Carlo estimate
over analytic.LABEL_SAMPLES pose and friction perturbations, thresholded at analytic.POSITIVE_QUALITY.
Near the threshold that estimate is a coin flip, so even a network that knew every grasp's true
quality would disagree with some labels. This script labels objects exactly as `scenegrasp eval
gqcnn` does (the same views, candidates and balance for the same ``--seed``, without
``--subset``), then scores each
kept grasp again with ``--samples`` perturbations from an independent generator (the reference
quality, close to the true one), and prints balanced accuracies:

- ceiling: the reference label (reference quality >= analytic.POSITIVE_QUALITY) against the label. A
  network that predicted the true quality exactly would score about this; one that sees only a
  noisy depth crop scores less.
- network: the network's score (>= 0.5) against the label (what `eval gqcnn` reports) and
  against the reference label, and against it on the grasps whose reference quality is at least
  0.15 from the threshold (the clear cases).
- by collision: the share of grasps whose swept hand enters the table (``table``: a planner
  that knows the table plane drops them by its own check), hits the object (``object``) or is
  free (``free``), how many of each the network rates positive, and both balanced accuracies on
  the grasps clear of the table.

With ``--objects train --first-split --subset N`` (new views of objects the network was trained on) it also
shows whether the network fits its own training objects better than val (a generalisation gap)
or no better (it underfits, or the crops do not show what decides the label).

Run: ``python research/label_ceiling.py --objects val --model top --views-per-object 2 --out F.json``.
"""

from __future__ import annotations

import argparse
import json

import numpy as np
from sklearn.metrics import balanced_accuracy_score
from tqdm import tqdm

from scenegrasp.core.grasping import analytic, fcgqcnn
from scenegrasp.sim.objects import object_names
from scenegrasp.training.gqcnn_data import DatagenConfig, labelled_views
from scenegrasp.training.gqcnn_train import predict


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--objects", default="val")
    parser.add_argument("--model", default="top")
    parser.add_argument("--views", default=None, help="top | all (default: the model's own)")
    parser.add_argument("--views-per-object", type=int, default=2)
    parser.add_argument("--seed", type=int, default=1, help="as eval gqcnn's --seed")
    parser.add_argument("--samples", type=int, default=512, help="perturbations of the reference quality")
    parser.add_argument("--subset", type=int, default=None, help="a seeded draw of this many of the objects")
    parser.add_argument("--first-split", action="store_true", help="leave out the shape families (the shipped networks were trained on the first split only)")
    parser.add_argument("--out", required=True)
    args = parser.parse_args()

    model, card = fcgqcnn.load(args.model)
    views = args.views or ("all" if card.get("name") == "all" else "top")
    names = object_names(args.objects)
    if args.first_split:
        names = [name for name in names if not name.startswith("shape_")]
    if args.subset is not None and args.subset < len(names):
        names = sorted(np.random.default_rng(args.seed).choice(names, args.subset, replace=False).tolist())
    config = DatagenConfig(objects=names, views=views, views_per_object=args.views_per_object, seed=args.seed)
    reference_rng = np.random.default_rng([args.seed, 7919])
    label, reference, score, kind = [], [], [], []
    with tqdm(total=len(config.objects) * args.views_per_object, desc="views", unit="view") as bar:
        for shard in range(config.n_shards):
            for _, mesh, view, keep in labelled_views(config, shard):
                bar.update()
                if len(keep) == 0:
                    continue
                scene = analytic.SceneGeometry([mesh], cast_table=True)
                poses = view["poses"][keep]
                ref = np.zeros(len(keep))
                free = view["collision_free"][keep]  # the label's own collision test
                ref[free] = analytic.robust_quality(scene, poses[free], reference_rng, args.samples)
                kind.append(np.where(~view["clear_of_table"][keep], "table", np.where(~free, "object", "free")))
                label.append(view["positive"][keep])
                reference.append(ref)
                score.append(predict(model, view["crops"][keep], view["bins"][keep]))
    label, reference, score, kind = (np.concatenate(a) for a in (label, reference, score, kind))
    ref_label = reference >= analytic.POSITIVE_QUALITY
    near = np.abs(reference - analytic.POSITIVE_QUALITY) < 0.15
    result = {
        "objects": args.objects,
        "first_split": args.first_split,
        "subset": args.subset,
        "model": str(args.model),
        "views": views,
        "views_per_object": args.views_per_object,
        "seed": args.seed,
        "label_samples": analytic.LABEL_SAMPLES,
        "reference_samples": args.samples,
        "grasps": int(len(label)),
        "positives": int(label.sum()),
        "label_flips": float(np.mean(label != ref_label)),
        "near_threshold": float(np.mean(near)),
        "ceiling_balanced_accuracy": float(balanced_accuracy_score(label, ref_label)),
        "network_balanced_accuracy": float(balanced_accuracy_score(label, score >= 0.5)),
        "network_against_reference": float(balanced_accuracy_score(ref_label, score >= 0.5)),
        "network_on_clear_cases": float(balanced_accuracy_score(ref_label[~near], score[~near] >= 0.5)),
    }
    for name in ("table", "object", "free"):
        sel = kind == name
        result[f"{name}_share"] = float(np.mean(sel))
        result[f"{name}_rated_positive"] = float(np.mean(score[sel] >= 0.5)) if sel.any() else float("nan")
        result[f"{name}_label_positive"] = float(np.mean(label[sel])) if sel.any() else float("nan")
    clear = kind != "table"
    result["network_clear_of_table"] = float(balanced_accuracy_score(label[clear], score[clear] >= 0.5))
    result["ceiling_clear_of_table"] = float(balanced_accuracy_score(label[clear], ref_label[clear]))
    with open(args.out, "w") as f:
        json.dump(result, f, indent=1)
    for key, value in result.items():
        print(f"{key}: {value:.3f}" if isinstance(value, float) else f"{key}: {value}")


if __name__ == "__main__":
    main()
