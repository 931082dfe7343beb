"""The method end to end (DESIGN "Architecture"): one depth frame in, ranked 6-DoF grasps out.

    filter + segment (perception) -> complete each region (completion) -> estimated scene and
    its views with the paper's noise (views) -> FC-GQ-CNN on each view (grasping.policy) ->
    drop colliding and unreachable grasps, sort by quality and closeness to the completed
    object's centre of mass and to that of the touching regions it may be part of (grasping.ranking)

Methods: ``baseline`` runs the grasp network on the input view itself (the paper's FC-GQ-CNN
baseline; no completion, so only reach is checked); ``stg`` uses the top view of the completed
scene; ``sag`` the 6 dodecahedron views, with the grasp network trained on hemisphere views
(``all``) by default, or on top views (``sag_model="top"``), the paper's configuration.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from scenegrasp.frame import Frame
from scenegrasp.grasping.grasp import Grasp
from scenegrasp.perception import object_points, segment, touching_groups

METHODS = ("baseline", "stg", "sag")
MAX_APPROACH_UP = 0.3  # z component of the approach above which the arm, coming from above, cannot reach


@dataclass
class ObjectFound:
    """One segmented region: id (1-based, the grasps' object_id), its observed points, and the
    completed mesh's bounds in the world (or the observed points' bounds for ``baseline``)."""

    id: int
    points: int
    centroid: list[float]
    bounds: list[list[float]]

    def to_dict(self) -> dict:
        return {"id": self.id, "points": self.points, "centroid": self.centroid, "bounds": self.bounds}


@dataclass
class PlanResult:
    grasps: list[Grasp]
    objects: list[ObjectFound]
    timings_ms: dict[str, float] = field(default_factory=dict)
    model: dict[str, str] = field(default_factory=dict)

    def to_dict(self) -> dict:
        return {"grasps": [g.to_dict() for g in self.grasps], "objects": [o.to_dict() for o in self.objects],
                "timings_ms": {k: round(v, 2) for k, v in self.timings_ms.items()}, "model": self.model}


class GraspPipeline:
    """Both networks and the Panda model, loaded once and kept warm on ``device``."""

    def __init__(self, device: str = "cpu", top_model: str = "top", all_model: str = "all",
                 completion_model: str = "completion", robot_base: np.ndarray | None = None, check_reach: bool = True):
        from scenegrasp.completion.complete import ShapeCompleter
        from scenegrasp.grasping.policy import GraspPolicy
        from scenegrasp.grasping.ranking import DEFAULT_BASE, PandaReach

        self.device = device
        self.policies = {"top": GraspPolicy(top_model, device)}
        try:
            self.policies["all"] = GraspPolicy(all_model, device)
        except FileNotFoundError:
            self.policies["all"] = self.policies["top"]
        try:
            self.completer = ShapeCompleter(completion_model, device)
        except FileNotFoundError:  # baseline still works; stg and sag say what is missing
            self.completer = None
        self.reach = PandaReach(DEFAULT_BASE if robot_base is None else robot_base) if check_reach else None
        self.model = {"gqcnn_top": top_model, "gqcnn_all": all_model if self.policies["all"] is not self.policies["top"] else top_model,
                      "completion": completion_model if self.completer is not None else ""}
        self.completion_model = completion_model

    def plan(self, frame: Frame, method: str = "stg", max_grasps: int = 10, seed: int = 0,
             sag_model: str = "all", table_z: float = 0.0) -> PlanResult:
        """Ranked grasps for ``frame`` by ``method`` (baseline, stg or sag)."""
        from scenegrasp.grasping.analytic import SceneGeometry
        from scenegrasp.grasping.ranking import centres_of_mass, rank
        from scenegrasp.views import render_views

        if method not in METHODS:
            raise ValueError(f"unknown method {method!r}: use one of {', '.join(METHODS)}")
        timings: dict[str, float] = {}
        clock = time.perf_counter()

        def lap(name: str) -> None:
            nonlocal clock
            now = time.perf_counter()
            timings[name] = timings.get(name, 0.0) + 1e3 * (now - clock)
            clock = now

        points, pixels = object_points(frame, table_z)
        lap("filter")
        regions = segment(points, frame.camera_pose[:3, 3])
        lap("segment")
        objects = [ObjectFound(k + 1, len(r), points[r].mean(axis=0).tolist(),
                               [points[r].min(axis=0).tolist(), points[r].max(axis=0).tolist()]) for k, r in enumerate(regions)]
        if not regions:
            return PlanResult([], [], timings, self.model)
        grasps: list[Grasp] = []
        scene, centres = None, None
        if method == "baseline":
            mask = np.zeros(frame.depth.shape, np.int32)
            for k, r in enumerate(regions):
                mask[pixels[r, 0], pixels[r, 1]] = k + 1
            result = self.policies["top"].plan(frame.depth, frame.intrinsics, frame.camera_pose, mask, top_k=50, view="input")
            grasps = [g for g in result.grasps if g.pose[2, 2] <= MAX_APPROACH_UP]
            lap("grasp")
        else:
            if self.completer is None:
                raise FileNotFoundError(f"method {method!r} needs the completion network's weights ({self.completion_model!r})")
            meshes, kept_ids = [], []
            for k, r in enumerate(regions):
                completion = self.completer.complete(points[r], frame.camera_pose, table_z)
                if completion.mesh is not None:
                    meshes.append(completion.mesh)
                    kept_ids.append(k + 1)
                    objects[k].bounds = completion.mesh.bounds.tolist()
            lap("complete")
            if not meshes:
                return PlanResult([], objects, timings, self.model)
            scene = SceneGeometry(meshes, table_z, cast_table=True)
            views = render_views(scene, method, np.random.default_rng(seed))
            lap("render")
            policy = self.policies["top"] if method == "stg" else self.policies[sag_model]
            for view in views:
                result = policy.plan(view.depth, view.intrinsics, view.camera_pose, view.mask, top_k=30, view=view.name,
                                     geometry=view.geometry)
                for g in result.grasps:
                    g.object_id = kept_ids[g.object_id - 1]
                grasps += result.grasps
            lap("grasp")
            groups = touching_groups(points, [regions[k - 1] for k in kept_ids])
            centres = dict(zip(kept_ids, centres_of_mass(meshes, groups)))  # own and group's, (2, 3) each
        ranked = rank(grasps, scene, self.reach, max_grasps, centres=centres)
        lap("rank")
        timings["total"] = sum(timings.values())
        return PlanResult(ranked, objects, timings, self.model)
