"""`scenegrasp serve`: one process, HTTP (FastAPI on uvicorn) and gRPC, sharing one warm pipeline.

The models load (and are warmed up with one SAG plan) on a worker thread right after start;
/healthz (liveness) answers at once, /readyz and the gRPC health service say "not serving" until
the models are warm. SIGINT / SIGTERM drain: readiness turns false and new plans get 503 /
UNAVAILABLE, while the plans already admitted (running or queued) finish, for up to GRACE_S;
then uvicorn stops, then the gRPC server (each giving its open calls CLOSE_S more), then the
workers, and the process exits 0: a stop takes GRACE_S + 2 CLOSE_S at most.
"""

from __future__ import annotations

import contextlib
import json
import logging
import os
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Iterator
from pathlib import Path

import uvicorn

from scenegrasp.api.grpc_server import SERVICE_NAME, start_grpc
from scenegrasp.api.http import create_app
from scenegrasp.api.service import DEFAULT_MAX_QUEUE, DEFAULT_WORKERS, PlannerService
from scenegrasp.core.cell import Cell
from scenegrasp.core.precision import DEFAULT_PRECISION, resolve_precision

GRACE_S = 30.0  # s, how long a stopping server lets admitted plans finish
CLOSE_S = 2  # s, how long each front door then lets its open calls take their answers


class JsonFormatter(logging.Formatter):
    """One JSON object a line: time, level, logger, message and the record's ``fields``."""

    def format(self, record: logging.LogRecord) -> str:
        entry = {"time": round(record.created, 3), "level": record.levelname, "logger": record.name, "message": record.getMessage()}
        entry.update(getattr(record, "fields", {}))
        return json.dumps(entry)


def configure_logging() -> None:
    handler = logging.StreamHandler(sys.stderr)
    handler.setFormatter(JsonFormatter())
    root = logging.getLogger("scenegrasp")
    root.handlers[:] = [handler]
    root.setLevel(logging.INFO)


def serve(
    http_port: int = 8000,
    grpc_port: int = 50051,
    device: str = "auto",
    host: str = "0.0.0.0",
    cell: Cell | None = None,
    keep_debug: int = 0,
    max_queue: int = DEFAULT_MAX_QUEUE,
    token_file: str | None = None,
    tls_cert: str | None = None,
    tls_key: str | None = None,
    precision: str = DEFAULT_PRECISION,
    workers: int = DEFAULT_WORKERS,
) -> None:
    """Serve until SIGINT / SIGTERM; ``cell`` is the cell of requests that name none (default:
    ``Cell()``); ``precision``: the networks' number format (core/precision.py); ``workers``:
    plans run at once; the last ``keep_debug`` debug answers are kept for /viewer; with ``token_file``
    every route but the liveness and health checks wants its token as a bearer token; with
    ``tls_cert`` and ``tls_key`` (PEM files) gRPC is served over TLS."""
    from grpc_health.v1 import health_pb2

    configure_logging()
    log = logging.getLogger("scenegrasp.server")
    token = Path(token_file).read_text().strip() if token_file else None
    if token_file and not token:
        raise ValueError(f"--token-file {token_file} is empty")
    tls = (Path(tls_cert).read_bytes(), Path(tls_key).read_bytes()) if tls_cert and tls_key else None
    if bool(tls_cert) != bool(tls_key):
        raise ValueError("--tls-cert and --tls-key go together")
    resolve_precision(precision, "cpu")  # a bad --precision is refused before anything starts
    service = PlannerService(device, keep_debug=keep_debug, max_queue=max_queue, workers=workers, cell=cell, precision=precision)
    grpc_server, health_servicer = start_grpc(service, grpc_port, "[::]" if host in ("0.0.0.0", "::") else host, token, tls)

    def mark_serving() -> None:
        service.ready.wait()
        for name in (SERVICE_NAME, ""):
            health_servicer.set(name, health_pb2.HealthCheckResponse.SERVING)

    threading.Thread(target=mark_serving, daemon=True).start()

    class DrainingServer(uvicorn.Server):
        def handle_exit(self, sig, frame) -> None:  # uvicorn's signal handler: drain in a thread, then stop
            if service.draining:
                return super().handle_exit(sig, frame)
            for name in (SERVICE_NAME, ""):
                health_servicer.set(name, health_pb2.HealthCheckResponse.NOT_SERVING)

            def drain_then_exit() -> None:
                finished = service.drain(GRACE_S)
                log.info("drained", extra={"fields": {"all_finished": finished}})
                self.should_exit = True  # not uvicorn's handle_exit: it would re-raise the signal at the end, exiting -15, not 0

            threading.Thread(target=drain_then_exit, daemon=True).start()

    log.info("listening", extra={"fields": {"http": f"{host}:{http_port}", "grpc": f"{host}:{grpc_port}", "device": service.device}})
    try:
        DrainingServer(
            uvicorn.Config(create_app(service, token), host=host, port=http_port, log_level="warning", access_log=False, timeout_graceful_shutdown=CLOSE_S)
        ).run()
    finally:
        grpc_server.stop(grace=CLOSE_S).wait()
        service.close()
        log.info("stopped")


def free_ports(count: int) -> list[int]:
    """``count`` different loopback ports that were free a moment ago (all held open at once, so they differ)."""
    with contextlib.ExitStack() as held:
        sockets = [held.enter_context(socket.socket()) for _ in range(count)]
        for s in sockets:
            s.bind(("127.0.0.1", 0))
        return [s.getsockname()[1] for s in sockets]


@contextlib.contextmanager
def loopback_server(
    timeout_s: float = 300,
    device: str = "cpu",
    cell_file: str | None = None,
    keep_debug: int = 0,
    max_queue: int = DEFAULT_MAX_QUEUE,
    token_file: str | None = None,
    extra_args: tuple[str, ...] = (),
) -> Iterator[dict]:
    """A `scenegrasp serve` subprocess on free loopback ports, for tests and benchmarks: yields
    {"url": HTTP base URL, "grpc": gRPC target, "proc": the process} once /readyz answers 200
    (``cell_file``: the server's default cell, `serve --cell`; ``keep_debug``, ``max_queue``,
    ``token_file``: those `serve` options; ``extra_args``: more of them),
    and stops it on exit (SIGTERM, then kill after 20 s). Its output goes to a temporary file
    (a pipe nobody reads would block the server once full); the tail is in the error if it
    exits or is not ready within ``timeout_s``."""
    import requests

    ports = free_ports(2)
    with tempfile.TemporaryFile() as log:
        proc = subprocess.Popen(
            [
                sys.executable,
                "-m",
                "scenegrasp.cli",
                "serve",
                "--host",
                "127.0.0.1",
                "--http-port",
                str(ports[0]),
                "--grpc-port",
                str(ports[1]),
                "--device",
                device,
                "--keep-debug",
                str(keep_debug),
                "--max-queue",
                str(max_queue),
            ]
            + (["--cell", cell_file] if cell_file else [])
            + (["--token-file", token_file] if token_file else [])
            + list(extra_args),
            stdout=log,
            stderr=subprocess.STDOUT,
            env=os.environ | {"MUJOCO_GL": "egl"},
        )

        def tail() -> str:  # pread: the server shares the file offset, seeking would move its writes
            size = os.fstat(log.fileno()).st_size
            return os.pread(log.fileno(), 3000, max(size - 3000, 0)).decode(errors="replace")

        url = f"http://127.0.0.1:{ports[0]}"
        try:
            deadline = time.time() + timeout_s
            while True:
                if proc.poll() is not None:
                    raise RuntimeError(f"the server exited while starting:\n{tail()}")
                try:
                    headers = {"Authorization": f"Bearer {Path(token_file).read_text().strip()}"} if token_file else {}
                    if requests.get(f"{url}/readyz", timeout=1, headers=headers).status_code == 200:
                        break
                except (requests.ConnectionError, requests.Timeout):  # not listening yet, or busy loading
                    pass
                if time.time() > deadline:
                    raise RuntimeError(f"the server was not ready after {timeout_s} s:\n{tail()}")
                time.sleep(0.5)
            yield {"url": url, "grpc": f"127.0.0.1:{ports[1]}", "proc": proc}
        finally:
            proc.send_signal(signal.SIGTERM)
            try:
                proc.wait(timeout=20)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()
