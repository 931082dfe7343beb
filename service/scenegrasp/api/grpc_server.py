"""The gRPC front door: scenegrasp.v1.GraspPlanner/Plan, the standard health service, reflection.

Thin: it turns the protobuf request into the same validated request model as HTTP, queues it on
the service's worker and waits at most until the call's deadline (DEADLINE_EXCEEDED past it).
Caller errors are INVALID_ARGUMENT with a message that names the field; UNAVAILABLE while the
models load or when a method's model is not installed; INTERNAL (logged) for a failure of ours.
"""

from __future__ import annotations

import logging
import time
from concurrent import futures

import grpc
import numpy as np
from grpc_health.v1 import health, health_pb2, health_pb2_grpc
from grpc_reflection.v1alpha import reflection

from scenegrasp.api.schemas import MAX_UPLOAD_BYTES, PlanRequestModel, RequestError, check_depth, parse_request_json
from scenegrasp.api.service import PlannerService
from scenegrasp_client._proto import planner_pb2, planner_pb2_grpc

SERVICE_NAME = "scenegrasp.v1.GraspPlanner"
log = logging.getLogger("scenegrasp.grpc")


def _depth(msg: planner_pb2.DepthImage) -> np.ndarray:
    w, h = int(msg.width), int(msg.height)
    dtype = {"float32": "<f4", "uint16_mm": "<u2", "": "<f4"}.get(msg.encoding)
    if dtype is None:
        raise RequestError("depth.encoding", f"unknown encoding {msg.encoding!r}: use float32 or uint16_mm")
    if len(msg.data) > MAX_UPLOAD_BYTES:
        raise RequestError("depth.data", f"{len(msg.data)} bytes exceed {MAX_UPLOAD_BYTES}")
    if len(msg.data) != w * h * np.dtype(dtype).itemsize:
        raise RequestError("depth.data", f"{len(msg.data)} bytes do not fit {w}x{h} {msg.encoding or 'float32'} pixels")
    image = np.frombuffer(msg.data, dtype=dtype).reshape(h, w)
    return check_depth(image.astype(np.float32) / 1000.0 if dtype == "<u2" else image.astype(np.float32))


def _request_model(req: planner_pb2.PlanRequest) -> PlanRequestModel:
    if len(req.camera_pose) != 16:
        raise RequestError("camera_pose", f"must hold 16 numbers (row-major 4x4), got {len(req.camera_pose)}")
    import json

    body = {"intrinsics": {"fx": req.intrinsics.fx, "fy": req.intrinsics.fy, "cx": req.intrinsics.cx, "cy": req.intrinsics.cy},
            "camera_pose": np.asarray(req.camera_pose, float).reshape(4, 4).tolist(),
            "method": req.method or "stg", "max_grasps": req.max_grasps or 10,
            "options": {"seed": req.seed, "sag_model": req.sag_model or "all"}}
    try:
        return parse_request_json(json.dumps(body))
    except RequestError as exc:
        raise RequestError(exc.field.removeprefix("request.").removeprefix("options."), exc.message) from None


def _response(answer: dict) -> planner_pb2.PlanResponse:
    grasps = [planner_pb2.Grasp(position=g["position"], quaternion_xyzw=g["quaternion_xyzw"],
                                matrix=np.asarray(g["matrix"]).ravel().tolist(), width=g["width"], quality=g["quality"], score=g["score"],
                                object_id=g["object_id"], view=g["view"]) for g in answer["grasps"]]
    objects = [planner_pb2.ObjectFound(id=o["id"], points=o["points"], centroid=o["centroid"],
                                       bounds_min=o["bounds"][0], bounds_max=o["bounds"][1]) for o in answer["objects"]]
    return planner_pb2.PlanResponse(grasps=grasps, objects=objects, timings_ms=answer["timings_ms"],
                                    model=answer["model"], request_id=answer["request_id"])


class GraspPlannerServicer(planner_pb2_grpc.GraspPlannerServicer):
    def __init__(self, service: PlannerService):
        self.service = service

    def Plan(self, request, context):
        t0 = time.perf_counter()
        method = request.method or "stg"
        try:
            model = _request_model(request)
            request_id, future = self.service.submit(_depth(request.depth), model, "grpc")
            remaining = context.time_remaining()
            answer = future.result(timeout=remaining)
        except RequestError as exc:
            self.service.observe("grpc", method, "invalid", time.perf_counter() - t0)
            context.abort(grpc.StatusCode.INVALID_ARGUMENT, str(exc))
        except RuntimeError as exc:
            self.service.observe("grpc", method, "unavailable", time.perf_counter() - t0)
            context.abort(grpc.StatusCode.UNAVAILABLE, str(exc))
        except futures.TimeoutError:
            self.service.observe("grpc", method, "timeout", time.perf_counter() - t0)
            context.abort(grpc.StatusCode.DEADLINE_EXCEEDED, "the plan took longer than the call's deadline")
        except FileNotFoundError as exc:  # a model this method needs is not installed
            self.service.observe("grpc", method, "unavailable", time.perf_counter() - t0)
            context.abort(grpc.StatusCode.UNAVAILABLE, str(exc))
        except Exception as exc:  # a bug of ours: say so, log it, keep serving
            log.exception("plan failed")
            self.service.observe("grpc", method, "error", time.perf_counter() - t0)
            context.abort(grpc.StatusCode.INTERNAL, f"internal error ({type(exc).__name__})")
        self.service.observe("grpc", method, "ok", time.perf_counter() - t0)
        return _response(answer)


def start_grpc(service: PlannerService, port: int, host: str = "[::]") -> tuple[grpc.Server, health.HealthServicer]:
    """Start the gRPC server (planner, health, reflection); health turns SERVING when the service is ready."""
    server = grpc.server(futures.ThreadPoolExecutor(max_workers=8),
                         options=[("grpc.max_receive_message_length", MAX_UPLOAD_BYTES + 1024 * 1024)])
    planner_pb2_grpc.add_GraspPlannerServicer_to_server(GraspPlannerServicer(service), server)
    health_servicer = health.HealthServicer()
    health_pb2_grpc.add_HealthServicer_to_server(health_servicer, server)
    for name in (SERVICE_NAME, ""):
        health_servicer.set(name, health_pb2.HealthCheckResponse.NOT_SERVING)
    names = (planner_pb2.DESCRIPTOR.services_by_name["GraspPlanner"].full_name, health.SERVICE_NAME, reflection.SERVICE_NAME)
    reflection.enable_server_reflection(names, server)
    if server.add_insecure_port(f"{host}:{port}") == 0:
        raise OSError(f"gRPC could not bind port {port}")
    server.start()
    return server, health_servicer
