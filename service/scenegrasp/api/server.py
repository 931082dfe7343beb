"""`scenegrasp serve`: one process, HTTP (FastAPI on uvicorn) and gRPC, sharing one warm pipeline.

The models load (and are warmed up with one SAG plan) on the worker thread right after start;
/healthz answers at once, /readyz and the gRPC health service say "not serving" until the
models are warm. SIGINT / SIGTERM stop uvicorn, then the gRPC server, then the worker.
"""

from __future__ import annotations

import logging
import sys
import threading

import uvicorn

from scenegrasp.api.grpc_server import SERVICE_NAME, start_grpc
from scenegrasp.api.http import create_app
from scenegrasp.api.service import JsonFormatter, PlannerService


def configure_logging() -> None:
    handler = logging.StreamHandler(sys.stderr)
    handler.setFormatter(JsonFormatter())
    root = logging.getLogger("scenegrasp")
    root.handlers[:] = [handler]
    root.setLevel(logging.INFO)


def serve(http_port: int = 8000, grpc_port: int = 50051, device: str = "auto", host: str = "0.0.0.0") -> None:
    from grpc_health.v1 import health_pb2

    configure_logging()
    log = logging.getLogger("scenegrasp.server")
    service = PlannerService(device)
    grpc_server, health_servicer = start_grpc(service, grpc_port, "[::]" if host in ("0.0.0.0", "::") else host)

    def mark_serving() -> None:
        service.ready.wait()
        for name in (SERVICE_NAME, ""):
            health_servicer.set(name, health_pb2.HealthCheckResponse.SERVING)

    threading.Thread(target=mark_serving, daemon=True).start()
    log.info("listening", extra={"fields": {"http": f"{host}:{http_port}", "grpc": f"{host}:{grpc_port}", "device": service.device}})
    try:
        uvicorn.run(create_app(service), host=host, port=http_port, log_level="warning", access_log=False)
    finally:
        grpc_server.stop(grace=2).wait()
        service.close()
        log.info("stopped")
