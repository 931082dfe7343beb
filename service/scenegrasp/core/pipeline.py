"""The method end to end (the README's "Layers"): one depth frame in, ranked 6-DoF grasps out.

    filter + segment (perception) -> complete each region (completion) -> estimated scene and
    its views with the paper's noise (views) -> FC-GQ-CNN on each view (grasping.policy) ->
    drop colliding and unreachable grasps, sort by quality and closeness to the completed
    object's centre of mass and to that of the touching regions it may be part of (grasping.ranking)

Methods: ``baseline`` runs the grasp network on the input view itself (the paper's FC-GQ-CNN
baseline; no completion, so only reach is checked); ``stg`` uses the top view of the completed
scene; ``sag`` the 6 dodecahedron views, with the grasp network trained on hemisphere views
(``all``) by default, or on top views (``sag_network="top"``), the paper's configuration.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field, replace

import numpy as np
import trimesh

from scenegrasp.core.frame import Frame
from scenegrasp.core.grasping.analytic import SceneGeometry
from scenegrasp.core.grasping.grasp import Grasp
from scenegrasp.core.grasping.ranking import centres_of_mass, rank
from scenegrasp.core.perception import object_points, segment, touching_groups
from scenegrasp.core.views import render_views

METHODS = ("baseline", "stg", "sag")
MAX_APPROACH_UP = 0.3  # z component of the approach above which the arm, coming from above, cannot reach


@dataclass(frozen=True)
class ObjectFound:
    """One segmented region: id (1-based, the grasps' object_id), the number of observed points,
    their centroid (3,) m, and the completed mesh's bounds (2, 3) m in the world (the observed
    points' bounds for ``baseline``, or when completion left nothing above the table)."""

    id: int
    point_count: int
    centroid: list[float]
    bounds: list[list[float]]

    def to_dict(self) -> dict:
        """The wire contract's object (v2 names)."""
        return {"id": self.id, "point_count": self.point_count, "centroid_m": self.centroid,
                "bounds_min_m": self.bounds[0], "bounds_max_m": self.bounds[1]}


@dataclass
class PlanResult:
    grasps: list[Grasp]
    objects: list[ObjectFound]
    timings_ms: dict[str, float] = field(default_factory=dict)
    model: dict[str, str] = field(default_factory=dict)

    def to_dict(self) -> dict:
        return {"grasps": [g.to_dict() for g in self.grasps], "objects": [o.to_dict() for o in self.objects],
                "timings_ms": {k: round(v, 2) for k, v in self.timings_ms.items()}, "model": self.model}


class StageClock:
    """Milliseconds spent in each named stage, in the order the stages ran."""

    def __init__(self):
        self.timings_ms: dict[str, float] = {}
        self._last = time.perf_counter()

    def lap(self, stage: str) -> None:
        now = time.perf_counter()
        self.timings_ms[stage] = self.timings_ms.get(stage, 0.0) + 1e3 * (now - self._last)
        self._last = now


class GraspPipeline:
    """Both networks and the Panda model, loaded once and kept warm on ``device``."""

    def __init__(self, device: str = "cpu", top_model: str = "top", all_model: str = "all",
                 completion_model: str = "completion", robot_base: np.ndarray | None = None, check_reach: bool = True):
        from scenegrasp.core.completion.complete import ShapeCompleter
        from scenegrasp.core.grasping.policy import GraspPolicy
        from scenegrasp.core.grasping.ranking import DEFAULT_BASE, PandaReach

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
             sag_network: str = "all", table_z: float = 0.0) -> PlanResult:
        """Ranked grasps for ``frame`` by ``method`` (baseline, stg or sag). ``seed`` seeds the
        views' noise and the Monte-Carlo dropout (torch's global generator): same frame and
        seed, same answer."""
        import torch

        if method not in METHODS:
            raise ValueError(f"unknown method {method!r}: use one of {', '.join(METHODS)}")
        if method != "baseline" and self.completer is None:
            raise FileNotFoundError(f"method {method!r} needs the completion network's weights ({self.completion_model!r})")
        torch.manual_seed(seed)
        clock = StageClock()
        points, pixels = object_points(frame, table_z)
        clock.lap("filter")
        regions = segment(points, frame.camera_pose[:3, 3])
        clock.lap("segment")
        if not regions:
            return self._result([], [], clock)
        if method == "baseline":
            objects = [_found(k + 1, points[r]) for k, r in enumerate(regions)]
            grasps = self._grasp_input_view(frame, pixels, regions)
            clock.lap("grasp")
            ranked = self._rank(grasps, None, None, max_grasps)
        else:
            meshes = self._complete(points, regions, frame.camera_pose, table_z)
            clock.lap("complete")
            objects = [_found(k + 1, points[r], meshes.get(k + 1)) for k, r in enumerate(regions)]
            if not meshes:
                return self._result([], objects, clock)
            scene, grasps = self._grasp_completed_scene(meshes, method, sag_network, table_z, seed, clock)
            kept = sorted(meshes)
            groups = touching_groups(points, [regions[k - 1] for k in kept])
            centres = dict(zip(kept, centres_of_mass([meshes[k] for k in kept], groups)))  # own and group's, (2, 3) each
            ranked = self._rank(grasps, scene, centres, max_grasps)
        clock.lap("rank")
        return self._result(ranked, objects, clock)

    def _grasp_input_view(self, frame: Frame, pixels: np.ndarray, regions: list[np.ndarray]) -> list[Grasp]:
        """The baseline: the grasp network on the input depth, regions as the object mask; grasps
        approaching from below MAX_APPROACH_UP dropped (the arm comes from above)."""
        mask = np.zeros(frame.depth.shape, np.int32)
        for k, r in enumerate(regions):
            mask[pixels[r, 0], pixels[r, 1]] = k + 1
        result = self.policies["top"].plan(frame.depth, frame.intrinsics, frame.camera_pose, mask, top_k=50, view="input")
        return [g for g in result.grasps if g.pose[2, 2] <= MAX_APPROACH_UP]

    def _complete(self, points: np.ndarray, regions: list[np.ndarray], camera_pose: np.ndarray,
                  table_z: float) -> dict[int, trimesh.Trimesh]:
        """Completed world-frame mesh of each region by object id (1-based); regions whose
        completion leaves nothing above the table are missing."""
        meshes = {}
        for k, r in enumerate(regions):
            mesh = self.completer.complete(points[r], camera_pose, table_z).mesh
            if mesh is not None:
                meshes[k + 1] = mesh
        return meshes

    def _grasp_completed_scene(self, meshes: dict, method: str, sag_network: str, table_z: float, seed: int,
                               clock: StageClock) -> tuple[SceneGeometry, list[Grasp]]:
        """The estimated scene (completed meshes and the table), its views (stg: top; sag: the
        dodecahedron's upper half) with the paper's noise, and the grasp network's grasps on each,
        their object ids those of ``meshes``."""
        kept = sorted(meshes)
        scene = SceneGeometry([meshes[k] for k in kept], table_z, cast_table=True)
        views = render_views(scene, method, np.random.default_rng(seed))
        clock.lap("render")
        policy = self.policies["top"] if method == "stg" else self.policies[sag_network]
        grasps = []
        for view in views:
            result = policy.plan(view.depth, view.intrinsics, view.camera_pose, view.mask, top_k=30, view=view.name,
                                 geometry=view.geometry)
            grasps += [replace(g, object_id=kept[g.object_id - 1]) for g in result.grasps]
        clock.lap("grasp")
        return scene, grasps

    def _rank(self, grasps: list[Grasp], scene: SceneGeometry | None, centres: dict | None, max_grasps: int) -> list[Grasp]:
        return rank(grasps, scene, self.reach, max_grasps, centres=centres)

    def _result(self, grasps: list[Grasp], objects: list[ObjectFound], clock: StageClock) -> PlanResult:
        timings = dict(clock.timings_ms)
        timings["total"] = sum(timings.values())
        return PlanResult(grasps, objects, timings, self.model)


def _found(object_id: int, points: np.ndarray, mesh=None) -> ObjectFound:
    """What the answer says of one region: its observed ``points`` (N, 3) and, when completed, its mesh."""
    bounds = mesh.bounds if mesh is not None else np.stack([points.min(axis=0), points.max(axis=0)])
    return ObjectFound(object_id, len(points), points.mean(axis=0).tolist(), np.asarray(bounds).tolist())
