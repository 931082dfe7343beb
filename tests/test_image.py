"""The serving image, built with podman (scripts/image.sh) and run as a user runs it: ready, plans
over HTTP and gRPC from a client outside the container, CPU-only, not root, and drains and exits
0 on SIGTERM; and the client wheel alone, in a container of the same Debian's Python, plans
against it.

SCENEGRASP_IMAGE_SUITES (default bookworm) names the Debian bases to build it on: bookworm has
Python 3.11, trixie 3.13 (CI builds both, the second apart from the suite: .ci/run)."""

import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import requests

from scenegrasp.api.server import GRACE_S, free_ports
from scenegrasp.core.frame import Frame
from scenegrasp_client import PlannerClient

pytestmark = [pytest.mark.slow, pytest.mark.container]
ROOT = Path(__file__).resolve().parents[1]
SUITES = os.environ.get("SCENEGRASP_IMAGE_SUITES", "bookworm").split(",")
PYTHON = {"bookworm": "3.11", "trixie": "3.13"}
# No CPU build of torch for Python 3.13 is on the package mirror CI reaches (PyTorch's own CPU
# index has one), so the trixie image takes PyPI's torch, the CUDA build: it is checked for the
# Python it serves on, not for being CPU-only.
CPU_ONLY = {"bookworm": True, "trixie": False}
CONF = {"CONTAINERS_CONF": str(ROOT / "deploy/podman/containers.conf")}


def podman(*args, **kwargs) -> subprocess.CompletedProcess:
    return subprocess.run(["podman", *args], capture_output=True, text=True, env=os.environ | CONF, **kwargs)


@pytest.fixture(scope="module", params=SUITES)
def image(request) -> tuple[str, str]:
    """(Debian suite, tag) of the image built from this checkout on that suite (the host's pip
    configuration passed in: --host-pip)."""
    suite, tag = request.param, f"localhost/scenegrasp:test-{request.param}"
    build = subprocess.run(["bash", "scripts/image.sh", "--host-pip", "--debian", suite, tag], cwd=ROOT, capture_output=True, text=True, timeout=2400)
    assert build.returncode == 0, build.stdout[-2000:] + build.stderr[-4000:]
    print(build.stdout.strip())  # the image's size (pytest -s shows it)
    return suite, tag


CLIENT_PLAN = """
import importlib.util, json, platform, sys
import numpy as np
from scenegrasp_client import PlannerClient
frame = np.load("/frame.npz")
for url in sys.argv[1:]:
    answer = PlannerClient(url).plan(frame["depth"], frame["K"], frame["camera_pose"], method="stg", cell=json.loads(str(frame["cell"])))
    assert answer.grasps, f"no grasp from {url}"
print(platform.python_version(), importlib.util.find_spec("torch") is None)
"""


def client_alone(suite: str, urls: list[str], tmp_path: Path) -> tuple[str, str]:
    """The client wheel alone (built here) in a new virtual environment of the suite's Debian base,
    which has Debian's Python and nothing else, planning the simulated frame at ``urls``: (its
    Python version, whether torch is absent), after asserting that every plan had grasps."""
    built = subprocess.run([sys.executable, "-m", "build", "--wheel", "--outdir", str(tmp_path), "client"], cwd=ROOT, capture_output=True, text=True)
    assert built.returncode == 0, built.stderr[-3000:]
    (tmp_path / "plan.py").write_text(CLIENT_PLAN)
    volumes = subprocess.run(
        ["python3", "scripts/host_pip.py", str(tmp_path / "pip.conf")], cwd=ROOT, capture_output=True, text=True, check=True
    ).stdout.split()
    mounts = [f"{tmp_path}:/client:ro", f"{ROOT / 'tests/data/mustard_45.npz'}:/frame.npz:ro", *volumes]
    command = "python3 -m venv /tmp/c && /tmp/c/bin/pip install -q /client/scenegrasp_client-*.whl && /tmp/c/bin/python /client/plan.py " + " ".join(urls)
    ran = podman("run", "--rm", "--network", "host", *(f"--volume={m}" for m in mounts), f"localhost/scenegrasp-base:{suite}", "sh", "-c", command, timeout=900)
    assert ran.returncode == 0, ran.stdout[-2000:] + ran.stderr[-3000:]
    python, no_torch = ran.stdout.split()[-2:]
    return python, no_torch


def test_the_image_serves_http_and_grpc_and_drains_on_sigterm(image, tmp_path):
    """Also the robot side: the client alone, on the suite's Python, plans against the image."""
    suite, tag = image
    http_port, grpc_port = free_ports(2)
    name = f"scenegrasp-test-{http_port}"
    started = podman(
        "run",
        "--detach",
        "--name",
        name,
        "--network",
        "host",
        tag,
        "serve",
        "--host",
        "127.0.0.1",
        "--http-port",
        str(http_port),
        "--grpc-port",
        str(grpc_port),
        "--device",
        "cpu",
    )
    assert started.returncode == 0, started.stderr
    try:
        deadline = time.monotonic() + 300
        while True:
            try:
                ready = requests.get(f"http://127.0.0.1:{http_port}/readyz", timeout=2)
                if ready.status_code == 200:
                    break
                assert not ready.json().get("error"), f"the networks did not load: {ready.json()['error']}"
            except requests.ConnectionError:
                pass
            assert time.monotonic() < deadline, "not ready in 300 s:\n" + podman("logs", name).stderr[-3000:]
            assert podman("inspect", "--format", "{{.State.Running}}", name).stdout.strip() == "true", podman("logs", name).stderr[-3000:]
            time.sleep(1)
        frame = Frame.load(ROOT / "tests/data/mustard_45.npz")  # a simulated frame, with its cell
        answers = [
            PlannerClient(url).plan(frame.depth, frame.K, frame.camera_pose, method="stg", cell=frame.cell.to_dict())
            for url in (f"http://127.0.0.1:{http_port}", f"grpc://127.0.0.1:{grpc_port}")
        ]
        for answer in answers:
            assert answer.grasps and all(0 < g.width <= 0.08 for g in answer.grasps)
        assert np.allclose(answers[0].grasps[0].pose, answers[1].grasps[0].pose, atol=1e-6)  # one planner behind both
        inside = podman(
            "exec", name, "/opt/venv/bin/python", "-c", "import os, platform, torch; print(os.getuid(), platform.python_version(), torch.version.cuda)"
        )
        uid, python, cuda = inside.stdout.split()
        assert uid != "0" and python.startswith(PYTHON[suite] + "."), inside.stdout + inside.stderr
        assert cuda == "None" or not CPU_ONLY[suite], f"the {suite} image's torch is a CUDA build ({cuda})"
        python, no_torch = client_alone(suite, [f"http://127.0.0.1:{http_port}", f"grpc://127.0.0.1:{grpc_port}"], tmp_path)
        assert python.startswith(PYTHON[suite] + ".") and no_torch == "True"
        t0 = time.monotonic()
        stopped = podman("stop", "--time", str(int(GRACE_S) + 15), name)  # SIGTERM, and SIGKILL only after the grace
        assert stopped.returncode == 0, stopped.stderr
        assert podman("inspect", "--format", "{{.State.ExitCode}}", name).stdout.strip() == "0", podman("logs", name).stderr[-3000:]
        assert time.monotonic() - t0 < GRACE_S
    finally:
        podman("rm", "--force", name)
