"""`scenegrasp bench latency`: request latency through HTTP, as a client sees it.

Starts `scenegrasp serve` on loopback (or uses ``--url``), then for a single dev object and a
6-object clutter scene (dev-clutter, the paper's box procedure), both seen by the real camera at
45 deg, sends ``repeats`` identical requests per method after one warm-up request, one at a time,
and reports the median wall time per request with the server's per-stage medians.
"""

from __future__ import annotations

import contextlib
import io
import json
import time

import numpy as np


def _frames() -> dict:
    from scenegrasp.core.camera import KINECT
    from scenegrasp.sim.camera import DepthRenderer, real_camera_pose
    from scenegrasp.sim.objects import load_objects
    from scenegrasp.sim.scenes import capture, clutter_scene, single_object_scene

    out = {}
    for name, world in (("single (006_mustard_bottle)", single_object_scene(load_objects("ycb:006_mustard_bottle")[0], 0)),
                        ("clutter (6 dev-clutter objects)", clutter_scene(load_objects("dev-clutter"), 0, "box"))):
        with DepthRenderer(world) as renderer:
            out[name] = capture(world, renderer, real_camera_pose(45), KINECT, np.random.default_rng(0))
    return out


def run_latency(url: str | None = None, repeats: int = 10, methods=("baseline", "stg", "sag")) -> dict:
    import requests

    from scenegrasp.api.server import loopback_server

    with contextlib.ExitStack() as stack:
        if url is None:
            url = stack.enter_context(loopback_server())["url"]
        results = {}
        for scene, frame in _frames().items():
            buf = io.BytesIO()
            np.save(buf, frame.depth)
            K = frame.K
            for method in methods:
                body = {"intrinsics": {"fx": K[0, 0], "fy": K[1, 1], "cx": K[0, 2], "cy": K[1, 2]},
                        "camera_pose": frame.camera_pose.tolist(), "method": method, "max_grasps": 10}
                walls, stages = [], {}
                for k in range(repeats + 1):
                    t = time.perf_counter()
                    r = requests.post(f"{url}/v1/plan", files={"depth": ("d.npy", buf.getvalue())},
                                      data={"request": json.dumps(body)}, timeout=120)
                    wall = 1000 * (time.perf_counter() - t)
                    r.raise_for_status()
                    if k == 0:
                        continue  # warm-up
                    walls.append(wall)
                    for stage, ms in r.json()["timings_ms"].items():
                        stages.setdefault(stage, []).append(ms)
                results[f"{scene} {method}"] = {"request_ms_median": round(float(np.median(walls)), 1),
                                                "request_ms_p90": round(float(np.percentile(walls, 90)), 1),
                                                "grasps": len(r.json()["grasps"]), "objects": len(r.json()["objects"]),
                                                **{f"{s}_ms": round(float(np.median(v)), 1) for s, v in stages.items()}}
        return {"url": url, "repeats": repeats, "results": results}
