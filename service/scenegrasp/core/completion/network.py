"""The shape-completion network: a 3D convolutional hourglass with skip connections and dropout
(the Lundell et al. 2019 design, scaled to a CPU).

(B, 1, G, G, G) partial occupancy -> (B, 1, G, G, G) occupancy logits, G = 32 by default.
Encoder: three Conv3d (kernel 4, stride 2, padding 1) G -> G/2 -> G/4 -> G/8 with C, 2C, 4C
channels (C = 16 x ``width``); a fully connected bottleneck (FC units) with dropout; decoder:
three ConvTranspose3d back to G, each fed the matching encoder output (U-Net skips). Dropout
(DROPOUT) follows the deepest encoder layer, both bottleneck layers and the first decoder layer.
There is no normalisation layer, so Monte-Carlo dropout needs only the dropout modules in
training mode (``mc_samples``).
"""

from __future__ import annotations

from pathlib import Path

import torch
from torch import nn

from scenegrasp.core import checkpoint

DROPOUT = 0.2


class CompletionNet(nn.Module):
    def __init__(self, width: float = 1.0, grid: int = 32, fc: int = 512, dropout: float = DROPOUT):
        super().__init__()
        c1, c2, c3 = int(16 * width), int(32 * width), int(64 * width)
        self.width, self.grid, self.fc = width, grid, fc
        self.enc1 = nn.Sequential(nn.Conv3d(1, c1, 4, 2, 1), nn.ReLU(inplace=True))
        self.enc2 = nn.Sequential(nn.Conv3d(c1, c2, 4, 2, 1), nn.ReLU(inplace=True))
        self.enc3 = nn.Sequential(nn.Conv3d(c2, c3, 4, 2, 1), nn.ReLU(inplace=True), nn.Dropout(dropout))
        self._bottom = (c3, grid // 8, grid // 8, grid // 8)
        n = c3 * (grid // 8) ** 3
        self.bottleneck = nn.Sequential(nn.Flatten(), nn.Linear(n, fc), nn.ReLU(inplace=True), nn.Dropout(dropout),
                                        nn.Linear(fc, n), nn.ReLU(inplace=True), nn.Dropout(dropout))
        self.dec3 = nn.Sequential(nn.ConvTranspose3d(2 * c3, c2, 4, 2, 1), nn.ReLU(inplace=True), nn.Dropout(dropout))
        self.dec2 = nn.Sequential(nn.ConvTranspose3d(2 * c2, c1, 4, 2, 1), nn.ReLU(inplace=True))
        self.dec1 = nn.ConvTranspose3d(2 * c1, 1, 4, 2, 1)

    def forward(self, partial: torch.Tensor) -> torch.Tensor:
        """(B, 1, G, G, G) occupancy in {0, 1} -> (B, 1, G, G, G) logits."""
        e1 = self.enc1(partial)
        e2 = self.enc2(e1)
        e3 = self.enc3(e2)
        b = self.bottleneck(e3).view(-1, *self._bottom)
        d3 = self.dec3(torch.cat([b, e3], 1))
        d2 = self.dec2(torch.cat([d3, e2], 1))
        return self.dec1(torch.cat([d2, e1], 1))

    @torch.no_grad()
    def mc_samples(self, partial: torch.Tensor, samples: int) -> torch.Tensor:
        """(B, T, G, G, G) float32 occupancy probabilities of T Monte-Carlo dropout passes over
        each of B grids (B, 1, G, G, G), all in one batch of B x T."""
        self.eval()
        for m in self.modules():
            if isinstance(m, nn.Dropout):
                m.train()
        try:
            logits = self.forward(partial.repeat_interleave(samples, dim=0))
            return torch.sigmoid(logits.float()).reshape(len(partial), samples, *partial.shape[2:])
        finally:
            self.eval()


def save(model: CompletionNet, path: Path, card: dict) -> None:
    checkpoint.save(model, path, {"width": model.width, "grid": model.grid, "fc": model.fc} | card)


def load(name_or_path: str | Path = "completion", device: str = "cpu") -> tuple[CompletionNet, dict]:
    """The shipped model (``completion``, ``completion_small``) or a .pt path, in eval mode, with its card."""
    return checkpoint.load(checkpoint.resolve(name_or_path), lambda c: CompletionNet(c.get("width", 1.0), c.get("grid", 32), c.get("fc", 512)),
                           device, "scenegrasp train completion")
