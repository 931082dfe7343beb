"""ONNX Runtime and OpenVINO against torch for both networks, on the inputs the pipeline feeds
them for one frame (one STG and one SAG plan). It measured whether a CPU inference runtime
would pay (docs/results.md, latency); neither is a dependency of the service, so install them first:

    .venv/bin/pip install onnxruntime openvino onnx
    .venv/bin/python research/try_runtimes.py tests/data/mustard_45.npz docs/bench/latency/runtimes.json

Each network is exported to ONNX (the completion with its four dropout masks as inputs, the
way mc_samples feeds them, at the pipeline's T). Each runtime runs in a process of its own, as it
would in a server, with 2 threads: SETTLE calls to warm it, then the median of TIMED calls. The
runtimes take turns over ROUNDS rounds, so the machine's drift hits all of them alike. A call is
all of a plan's inputs for that network. Agreement is the largest probability difference from
torch fp32.
"""

import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import onnxruntime as ort
import openvino as ov
import torch

from scenegrasp.core.frame import Frame
from scenegrasp.core.pipeline import GraspPipeline
from scenegrasp.core.precision import inference

ROUNDS, SETTLE, TIMED = 3, 5, 30
MASKED_INPUTS = ["partial", "m0", "m1", "m2", "m3"]


def captured_inputs(pipe: GraspPipeline, frame: Frame) -> dict:
    """{'top': [x], 'all': [x, ...], 'completion': (partial, masks, samples)} of one STG and one SAG plan."""
    seen = {"top": [], "all": [], "completion": []}
    hooks = [pipe.policies[n].net.register_forward_pre_hook(lambda m, a, n=n: seen[n].append(a[0].clone())) for n in ("top", "all")]
    forward = pipe.completer.net.forward

    def capture(partial, masks=None, samples=1):
        seen["completion"].append((partial.clone(), [m.clone() for m in masks], samples))
        return forward(partial, masks, samples)

    pipe.completer.net.forward = capture
    for method in ("stg", "sag"):
        pipe.plan(frame, method)
    pipe.completer.net.forward = forward
    for hook in hooks:
        hook.remove()
    return seen


class Masked(torch.nn.Module):
    """The completion network with its dropout masks as inputs, for export."""

    def __init__(self, net, samples: int):
        super().__init__()
        self.net, self.samples = net, samples

    def forward(self, partial, m0, m1, m2, m3):
        return self.net.forward(partial, [m0, m1, m2, m3], self.samples)


RUNTIMES = ("torch fp32", "torch bf16", "onnxruntime fp32", "openvino f32", "openvino bf16")


def prepare(frame_path: str, folder: Path) -> None:
    """The captured inputs (inputs.npz) and both networks as ONNX files in ``folder``."""
    pipe = GraspPipeline()
    seen = captured_inputs(pipe, Frame.load(frame_path))
    arrays = {}
    for name in ("top", "all"):
        net = pipe.policies[name].net.to(memory_format=torch.contiguous_format)
        torch.onnx.export(
            net, (torch.zeros(4, 1, 100, 120),), folder / f"grasp_{name}.onnx", input_names=["x"], dynamic_axes={"x": {0: "n", 2: "h", 3: "w"}}, dynamo=False
        )
        arrays |= {f"grasp_{name}/{i}": x.numpy() for i, x in enumerate(seen[name])}
    partial, masks, samples = seen["completion"][0]
    torch.onnx.export(
        Masked(pipe.completer.net, samples).eval(),
        (partial, *masks),
        folder / "completion.onnx",
        input_names=MASKED_INPUTS,
        dynamic_axes={n: {0: "b"} for n in MASKED_INPUTS},
        dynamo=False,
    )
    arrays |= {f"completion/{n}": t.numpy() for n, t in zip(MASKED_INPUTS, [partial, *masks], strict=True)}
    np.savez(folder / "inputs.npz", samples=samples, precision=pipe.precision, **arrays)


def runners(runtime: str, folder: Path) -> dict:
    """{network: fn() -> list of probability arrays} for ``runtime`` on the inputs in ``folder``."""
    data = np.load(folder / "inputs.npz")
    inputs = {n: [data[k] for k in data.files if k.startswith(f"{n}/")] for n in ("grasp_top", "grasp_all", "completion")}
    sigmoid = lambda a: 1 / (1 + np.exp(-a))  # noqa: E731
    out = {}
    if runtime.startswith("torch"):
        fmt = runtime.split()[1]
        pipe = GraspPipeline()
        for name in ("top", "all"):
            net = pipe.policies[name].net
            xs = [torch.from_numpy(x).contiguous(memory_format=torch.channels_last) for x in inputs[f"grasp_{name}"]]

            def run(net=net, xs=xs):
                with inference("cpu", fmt):
                    return [torch.sigmoid(net(x).float()).numpy() for x in xs]

            out[f"grasp_{name}"] = run
        if fmt == "fp32":
            masked = Masked(pipe.completer.net, int(data["samples"])).eval()
            tensors = [torch.from_numpy(a) for a in inputs["completion"]]

            def run_completion():
                with inference("cpu", "fp32"):
                    return [torch.sigmoid(masked(*tensors)).numpy()]

            out["completion"] = run_completion
        return out
    for network, arrays in inputs.items():
        path = str(folder / f"{network}.onnx")
        if runtime == "onnxruntime fp32":
            options = ort.SessionOptions()
            options.intra_op_num_threads, options.inter_op_num_threads = 2, 1
            session = ort.InferenceSession(path, options, providers=["CPUExecutionProvider"])
            if network == "completion":
                out[network] = lambda s=session, a=arrays: [sigmoid(s.run(None, dict(zip(MASKED_INPUTS, a, strict=True)))[0])]
            else:
                out[network] = lambda s=session, a=arrays: [sigmoid(s.run(None, {"x": x})[0]) for x in a]
        else:
            hint = runtime.split()[1]
            request = (
                ov.Core()
                .compile_model(path, "CPU", {"INFERENCE_NUM_THREADS": 2, "INFERENCE_PRECISION_HINT": hint, "PERFORMANCE_HINT": "LATENCY"})
                .create_infer_request()
            )
            if network == "completion":
                out[network] = lambda r=request, a=arrays: [sigmoid(r.infer(list(a))[0])]
            else:
                out[network] = lambda r=request, a=arrays: [sigmoid(r.infer({0: x})[0]) for x in a]
    return out


def time_runtime(runtime: str, folder: Path) -> None:
    """Medians of TIMED calls after SETTLE, per network, and the outputs, into ``folder``."""
    result, outputs = {}, {}
    for network, fn in runners(runtime, folder).items():
        for _ in range(SETTLE):
            fn()
        ms = []
        for _ in range(TIMED):
            t = time.perf_counter()
            probabilities = fn()
            ms.append(1e3 * (time.perf_counter() - t))
        result[network] = float(np.median(ms))
        outputs |= {f"{network}/{i}": p for i, p in enumerate(probabilities)}
    tag = runtime.replace(" ", "_")
    np.savez(folder / f"out_{tag}.npz", **outputs)
    (folder / f"ms_{tag}.json").write_text(json.dumps(result))


def main(frame_path: str, out_path: str) -> None:
    folder = Path(tempfile.mkdtemp())
    prepare(frame_path, folder)
    medians = {r: [] for r in RUNTIMES}
    for _ in range(ROUNDS):
        for runtime in RUNTIMES:  # each in a process of its own: one runtime's thread pool at a time, as in a server
            subprocess.run([sys.executable, __file__, "--time", runtime, str(folder)], check=True)
            medians[runtime].append(json.loads((folder / f"ms_{runtime.replace(' ', '_')}.json").read_text()))
    reference = np.load(folder / "out_torch_fp32.npz")
    data = np.load(folder / "inputs.npz")
    networks = {}
    for network in ("grasp_top", "grasp_all", "completion"):
        shapes = [tuple(data[k].shape) for k in data.files if k.startswith(f"{network}/")]
        rows = {}
        for runtime in RUNTIMES:
            if network not in medians[runtime][0]:
                continue
            got = np.load(folder / f"out_{runtime.replace(' ', '_')}.npz")
            diff = max(float(np.abs(got[k] - reference[k]).max()) for k in reference.files if k.startswith(f"{network}/"))
            rows[runtime] = {"median_ms_per_round": [round(m[network], 2) for m in medians[runtime]], "max_abs_diff_to_torch_fp32": diff}
        networks[f"{network}: inputs {shapes[:1] if network == 'completion' else shapes}"] = rows
    result = {
        "what": __doc__.split("\n\n")[0].replace("\n", " "),
        "precision of the pipeline": str(data["precision"]),
        "versions": {"torch": torch.__version__, "onnxruntime": ort.__version__, "openvino": ov.__version__},
        "networks": networks,
    }
    print(json.dumps(networks, indent=1))
    Path(out_path).write_text(json.dumps(result, indent=1) + "\n")


if __name__ == "__main__":
    if sys.argv[1] == "--time":
        time_runtime(sys.argv[2], Path(sys.argv[3]))
    else:
        main(*sys.argv[1:3])
