"""Why single-object grasps close on nothing (issue 17, item 4): each such trial of a ``bench single``
run replayed against the object's true mesh.

For every trial of ``--planner`` whose reason is "nothing between the fingers after closing", the
object is placed again as the trial placed it (the single protocol's placement is deterministic:
its stable pose, the trial's yaw, settled) and the executed grasp pose (from the results) is
tested on the true mesh with the jaws at the full stroke, as the trial opens them, in this order:

- finger on the object: a surface point of the object lies in a finger's box, swept in from the
  pre-grasp pose (the object is wider than the stroke there, or the grasp is off its middle, so
  a finger comes down on it);
- nothing between the pads: no surface point lies between the pads (the grasp is beside, above
  or below the object);
- no force closure: the jaws closing on the true mesh (analytic.close_jaws) do not touch it
  with both pads in force closure at the label's mean friction (analytic.FRICTION_MEAN), so the
  object slides out as they close;
- force closure: the true mesh would be held; lost in the close itself (the object pushed or
  tipped by the fingers).

Each cause is split by the grasp's rating: the paper's protocol executes the best grasp whatever
its rating, while the robot loop executes only grasps rated MIN_QUALITY or more. Prints the
counts and writes every trial's cause to ``--out``. Run:
``python research/closes_on_nothing.py RESULTS.json --planner stg --out F.json``.
"""

from __future__ import annotations

import argparse
import collections
import json

import numpy as np
from tqdm import tqdm

from scenegrasp.core import hand
from scenegrasp.core.geometry import invert, transform_points
from scenegrasp.core.grasping.analytic import FRICTION_MEAN, SceneGeometry, close_jaws, force_closure
from scenegrasp.sim.objects import load_any
from scenegrasp.sim.scenes import place_single
from scenegrasp.sim.world import World
from scenegrasp_client.motion import MIN_QUALITY

CLOSED_ON_NOTHING = "nothing between the fingers after closing"
SURFACE_SAMPLES = 20000


def cause(mesh, pose: np.ndarray, opening: float = hand.MAX_OPENING) -> str:
    """The first cause (module doc) that holds for the grasp ``pose`` (4, 4) opened to ``opening`` m on ``mesh`` (world)."""
    points = transform_points(invert(pose), mesh.sample(SURFACE_SAMPLES, seed=0))  # (N, 3) in the TCP frame
    for side in (+1, -1):
        centre, half = hand.finger_box(side, opening)
        lo, hi = centre - half - [0.0, 0.0, hand.STANDOFF], centre + half  # swept in from the pre-grasp pose
        if np.any(np.all((points > lo) & (points < hi), axis=1)):
            return "finger on the object"
    x, y, z = points.T
    between = (
        (np.abs(x) < hand.FINGER_WIDTH / 2) & (np.abs(y) < opening / 2) & (z > hand.FINGERTIP_BEYOND_TCP - hand.PAD_LENGTH) & (z < hand.FINGERTIP_BEYOND_TCP)
    )
    if not between.any():
        return "nothing between the pads"
    contacts, normals, touching, _ = close_jaws(SceneGeometry([mesh]), pose[None])
    held = touching[0] and force_closure(contacts, normals, np.array([FRICTION_MEAN]))[0]
    return "force closure" if held else "no force closure"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("results", help="results.json of a bench single run")
    parser.add_argument("--planner", default="stg")
    parser.add_argument("--out", required=True)
    args = parser.parse_args()
    trials = [t for t in json.load(open(args.results))["trials"] if t["planner"] == args.planner and t["reason"] == CLOSED_ON_NOTHING and t["grasp"]]
    rows = []
    for t in tqdm(trials, desc="replaying", unit="trial"):
        obj = load_any(t["object"])
        world = World.build([obj])
        world.reset()
        world.park_hand()
        place_single(world, 0, np.deg2rad(t["orientation"]))
        mesh = obj.mesh.copy().apply_transform(world.object_pose(0))
        rated = "rated >= MIN_QUALITY" if t["grasp"]["quality"] >= MIN_QUALITY else "rated < MIN_QUALITY"
        rows.append(
            {
                "object": t["object"],
                "angle": t["angle"],
                "orientation": t["orientation"],
                "quality": t["grasp"]["quality"],
                "width_m": t["grasp"]["width_m"],
                "rating": rated,
                "pose": t["grasp"]["matrix"],
                "cause": cause(mesh, np.array(t["grasp"]["matrix"])),
            }
        )
    counts = collections.Counter((r["rating"], r["cause"]) for r in rows)
    print(f"{args.planner}: {len(rows)} closes on nothing")
    for (rating, why), n in sorted(counts.items()):
        print(f"  {n:4d}  {rating:22s} {why}")
    with open(args.out, "w") as f:
        json.dump(
            {
                "results": args.results,
                "planner": args.planner,
                "min_quality": MIN_QUALITY,
                "counts": [{"rating": r, "cause": c, "trials": n} for (r, c), n in sorted(counts.items())],
                "trials": rows,
            },
            f,
            indent=1,
        )


if __name__ == "__main__":
    main()
