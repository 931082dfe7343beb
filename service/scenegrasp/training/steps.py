"""What both networks' training loops share: the optimiser step, the logged running loss,
denormal flushing for the duration of a run, and the model card's provenance."""

from __future__ import annotations

import platform
import sys
from contextlib import contextmanager

import numpy as np
import torch


@contextmanager
def flushing_denormals():
    """Tiny gradients late in training slow the CPU down by half unless denormals flush to zero;
    the flag is process-wide and made scipy's cKDTree segfault afterwards, so it is on only inside."""
    torch.set_flush_denormal(True)
    try:
        yield
    finally:
        torch.set_flush_denormal(False)


def optimiser_step(opt: torch.optim.Optimizer, loss: torch.Tensor) -> None:
    opt.zero_grad()
    loss.backward()
    opt.step()


class LossLog:
    """The mean training loss over every ``every`` steps, into ``history["step"]`` and
    ``history["train_loss"]`` and onto the progress bar."""

    def __init__(self, history: dict, every: int):
        self.history, self.every, self.running = history, every, []

    def add(self, step: int, loss: float, bar) -> None:
        self.running.append(loss)
        if step % self.every == 0:
            mean = float(np.mean(self.running))
            self.history["step"].append(step)
            self.history["train_loss"].append(mean)
            bar.set_postfix(loss=f"{mean:.4f}")
            self.running = []


def provenance(threads: int) -> dict[str, str]:
    """The model card's ``command`` (this run's command line, when run as ``scenegrasp``) and ``machine``."""
    return {"command": " ".join(["scenegrasp"] + sys.argv[1:]) if sys.argv[0].endswith("scenegrasp") else "",
            "machine": f"{platform.processor() or platform.machine()}, {threads} threads, torch {torch.__version__}"}
