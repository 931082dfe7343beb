"""The HTTP front door (FastAPI): POST /v1/plan, /healthz, /readyz, /metrics, /docs.

Thin: it decodes and validates the multipart parts (api/schemas.py), hands the plan to the
service's worker and awaits it without blocking the event loop. Caller errors are 4xx with
``{"error": {"field", "message"}, "request_id"}``: 413 for an oversize upload, 422 for anything
else wrong in the request, 503 while the models load (or when a method's model is not
installed), 504 past the request's timeout; a failure of ours is a logged 500 and the server
goes on serving.
"""

from __future__ import annotations

import asyncio
import logging
import time
import uuid

from fastapi import FastAPI, File, Form, Request, UploadFile
from fastapi.responses import JSONResponse, PlainTextResponse
from prometheus_client import generate_latest

from scenegrasp.api.schemas import MAX_UPLOAD_BYTES, RequestError, decode_depth, parse_request_json
from scenegrasp.api.service import PlannerService

log = logging.getLogger("scenegrasp.http")


def _error(status: int, field: str, message: str, request_id: str) -> JSONResponse:
    return JSONResponse({"error": {"field": field, "message": message}, "request_id": request_id}, status_code=status)


def create_app(service: PlannerService) -> FastAPI:
    app = FastAPI(title="scenegrasp", version="0.1.0",
                  description="6-DoF grasps for a Franka Panda from one depth image, beyond top grasps through scene completion")

    @app.middleware("http")
    async def limit_upload(request: Request, call_next):
        length = request.headers.get("content-length")
        if length and length.isdigit() and int(length) > MAX_UPLOAD_BYTES + 1024 * 1024:
            return _error(413, "depth", f"request of {length} bytes exceeds {MAX_UPLOAD_BYTES}", request.headers.get("x-request-id", ""))
        return await call_next(request)

    @app.get("/healthz")
    async def healthz():
        return {"status": "ok"}

    @app.get("/readyz")
    async def readyz():
        ready = service.ready.is_set()
        return JSONResponse({"ready": ready, "device": service.device, "error": service.load_error},
                            status_code=200 if ready else 503)

    @app.get("/metrics")
    async def metrics():
        return PlainTextResponse(generate_latest(service.registry), media_type="text/plain; version=0.0.4")

    @app.post("/v1/plan")
    async def plan(http_request: Request, depth: UploadFile = File(..., description=".npy float32 metres or 16-bit PNG millimetres"),
                   request: str = Form(..., description="JSON: intrinsics, camera_pose, method, max_grasps, options")):
        request_id = http_request.headers.get("x-request-id") or uuid.uuid4().hex[:16]
        t0 = time.perf_counter()
        method = "unknown"
        try:
            model = parse_request_json(request)
            method = model.method
            data = await depth.read(MAX_UPLOAD_BYTES + 1)
            image = decode_depth(data)
            request_id, future = service.submit(image, model, "http", request_id)
            answer = await asyncio.wait_for(asyncio.wrap_future(future), timeout=model.options.timeout_s)
        except RequestError as exc:
            service.observe("http", method, "invalid", time.perf_counter() - t0)
            return _error(413 if "exceeds" in exc.message else 422, exc.field, exc.message, request_id)
        except RuntimeError as exc:
            service.observe("http", method, "unavailable", time.perf_counter() - t0)
            return _error(503, "", str(exc), request_id)
        except asyncio.TimeoutError:
            service.observe("http", method, "timeout", time.perf_counter() - t0)
            return _error(504, "request.options.timeout_s", "the plan took longer than the request's timeout", request_id)
        except FileNotFoundError as exc:  # a model this method needs is not installed
            service.observe("http", method, "unavailable", time.perf_counter() - t0)
            return _error(503, "request.method", str(exc), request_id)
        except Exception as exc:  # a bug of ours: say so, log it, keep serving
            log.exception("plan failed", extra={"fields": {"request_id": request_id}})
            service.observe("http", method, "error", time.perf_counter() - t0)
            return _error(500, "", f"internal error ({type(exc).__name__}); request id {request_id}", request_id)
        service.observe("http", method, "ok", time.perf_counter() - t0)
        return JSONResponse(answer, headers={"x-request-id": request_id})

    return app
