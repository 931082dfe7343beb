"""The ``scenegrasp`` command (DESIGN "Command-line contract")."""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")

NOT_BUILT = {
    "serve": "the service (issue: the scene-completion grasp planner, as a service)",
    "plan": "the pipeline (issue: the scene-completion grasp planner, as a service)",
    "datagen": "data synthesis (issues: the grasp-quality network; the shape-completion network)",
    "train": "training (issues: the grasp-quality network; the shape-completion network)",
    "eval": "evaluation (issues: the grasp-quality network; the shape-completion network)",
    "demo": "the demo (issue: the scene-completion grasp planner, as a service)",
}


def _floats(text: str) -> list[float]:
    try:
        return [float(v) for v in text.split(",") if v.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected comma-separated numbers, got {text!r}") from None


def cmd_scene(args) -> int:
    import numpy as np

    from scenegrasp.objects import load_objects
    from scenegrasp.sim.camera import KINECT, DepthRenderer, real_camera_pose
    from scenegrasp.sim.scenes import capture, clutter_scene, single_object_scene

    objects = load_objects(args.objects)
    if not objects:
        raise ValueError(f"object spec {args.objects!r} has no usable object")
    if args.clutter:
        world = clutter_scene(objects, args.seed, args.mode)
    else:
        world = single_object_scene(objects[0], args.orientation)
    with DepthRenderer(world) as renderer:
        frame = capture(world, renderer, real_camera_pose(args.angle), KINECT, np.random.default_rng(args.seed),
                        sensor=args.sensor)
    frame.save(args.out)
    print(f"wrote {args.out}: {len(frame.gt['object_names'])} object(s) "
          f"({', '.join(frame.gt['object_names'])}), camera at {args.angle} deg")
    return 0


def cmd_bench(args) -> int:
    from scenegrasp.bench import harness, report
    from scenegrasp.bench.planners import make_planner
    from scenegrasp.objects import load_objects

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    objects = load_objects(args.objects)
    if not objects:
        raise ValueError(f"object spec {args.objects!r} has no usable object")
    kind = args.protocol
    all_trials = report.previous_trials(out / "results.json", kind)  # other planners' trials stay beside the new ones
    drawn: set[tuple[str, str]] = set()

    def on_view(trial, frame, grasp):
        """Draw the first view of each object (single) or each scene (clutter), up to --views per planner."""
        key = (trial.planner, trial.object if kind == "single" else str(trial.scene))
        if key not in drawn and sum(p == trial.planner for p, _ in drawn) < args.views:
            drawn.add(key)
            name = (f"view_{trial.planner}_{trial.object}_{int(trial.angle)}_{int(trial.orientation)}.png" if kind == "single"
                    else f"view_{trial.planner}_scene{trial.scene}.png")
            report.draw_view(out / name, frame, grasp, f"{trial.planner} {trial.object} {trial.angle:g} deg yaw "
                             f"{trial.orientation:g}: {'success' if trial.success else trial.reason}")

    for name in args.planner.split(","):
        planner = make_planner(name, objects, args.seed)
        if kind == "single":
            trials = harness.run_single(planner, objects, args.angles, args.orientations, args.seed, on_view)
        else:
            trials = harness.run_clutter(planner, objects, args.scenes, args.seed, args.mode, args.angles[0], on_view)
        all_trials = [t for t in all_trials if t["planner"] != name] + harness.trials_to_dicts(trials)
    meta = {"objects": args.objects, "seed": args.seed, "angles": args.angles, "orientations": args.orientations}
    if kind == "single":
        result = report.write_single(out, all_trials, meta)
    else:
        meta.update(mode=args.mode, scenes=args.scenes, n_objects=len(objects))
        result = report.write_clutter(out, all_trials, meta)
    print(json.dumps(result["summary"], indent=1))
    print(f"wrote {out}/results.json, report.md and PNGs")
    return 0


def cmd_speed(args) -> int:
    from scenegrasp.bench.speed import run_speed

    print(json.dumps(run_speed(args.objects, args.repeats), indent=1))
    return 0


def cmd_not_built(args) -> int:
    print(f"scenegrasp {args.command}: not built yet: {NOT_BUILT[args.command]}", file=sys.stderr)
    return 2


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="scenegrasp", description="Grasp planning beyond top grasps through scene completion")
    sub = parser.add_subparsers(dest="command", required=True)

    p = sub.add_parser("scene", help="simulate a scene and write a frame file (DESIGN frame format)")
    p.add_argument("--objects", required=True, help="object SPEC (single scenes use its first object)")
    p.add_argument("--angle", type=float, default=45.0, help="camera angle to the table plane, deg")
    p.add_argument("--orientation", type=float, default=0.0, help="object yaw, deg (single scenes)")
    p.add_argument("--clutter", action="store_true", help="drop every object of SPEC from a box")
    p.add_argument("--mode", default="box", choices=["box", "pile", "packed"], help="clutter procedure")
    p.add_argument("--sensor", default="kinect", choices=["kinect", "none"], help="depth sensor model")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", required=True)
    p.set_defaults(func=cmd_scene)

    p = sub.add_parser("bench", help="measure planners in the simulated experiment")
    p.add_argument("protocol", choices=["single", "clutter"])
    p.add_argument("--planner", required=True, help="planner name, or several separated by commas")
    p.add_argument("--objects", required=True, help="object SPEC")
    p.add_argument("--angles", type=_floats, default=[30.0, 45.0, 90.0], help="camera angles, deg (clutter: the first)")
    p.add_argument("--orientations", type=int, default=5, help="paper yaws per object at angles below 90 deg")
    p.add_argument("--scenes", type=int, default=10, help="clutter scenes")
    p.add_argument("--mode", default="box", choices=["box", "pile", "packed"], help="clutter protocol")
    p.add_argument("--views", type=int, default=4, help="example views to draw per planner")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", required=True, help="folder for results.json, report.md and PNGs")
    p.set_defaults(func=cmd_bench)

    p = sub.add_parser("speed", help="print the world's speed figures: ms per frame, grasps/s, s per trial")
    p.add_argument("--objects", default="dev", help="object SPEC")
    p.add_argument("--repeats", type=int, default=20)
    p.set_defaults(func=cmd_speed)

    for name, text in NOT_BUILT.items():
        p = sub.add_parser(name, help=f"(not built yet) {text}")
        p.add_argument("rest", nargs=argparse.REMAINDER)
        p.set_defaults(func=cmd_not_built)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    if getattr(args, "command", None) == "bench" and args.protocol == "clutter" and args.angles == [30.0, 45.0, 90.0]:
        args.angles = [45.0]
    try:
        return args.func(args)
    except (ValueError, NotImplementedError) as exc:
        print(f"scenegrasp {args.command}: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
