"""The fully convolutional grasp-quality network (FC-GQ-CNN, Dex-Net 4.0 design, scaled to 48 px).

Trained on CROP x CROP crops (the crop minus the grasp depth, metres), evaluated on whole metric
images: every fully connected layer is a VALID convolution, so a (1, H, W) input gives
(N_ANGLES, (H - CROP) // STRIDE + 1, (W - CROP) // STRIDE + 1) success logits, one per angle
bin and crop position (image_grasps.py has the geometry). Layers: conv 5x5, conv 5x5, pool 2,
conv 3x3, conv 3x3, pool 2, then "fc" 8x8 -> FC, 1x1 -> FC, 1x1 -> N_ANGLES; ``width`` scales the
channels (1.0: 16, 16, 32, 32, 128).

The input is clipped to +-DEPTH_CLIP m around the grasp depth and scaled by DEPTH_SCALE inside
the network, so training and dense evaluation cannot disagree about normalisation.
"""

from __future__ import annotations

from pathlib import Path

import torch
from torch import nn

from scenegrasp.core import checkpoint
from scenegrasp.core.grasping.image_grasps import CROP, N_ANGLES, PIXEL_SIZE, STRIDE

DEPTH_CLIP = 0.10  # m
DEPTH_SCALE = 20.0  # 1/m: +-5 cm becomes +-1
SHAPE_STEP = 16  # px: dense inputs are padded up to a multiple of this (FCGQCNN.dense)


class FCGQCNN(nn.Module):
    def __init__(self, width: float = 1.0):
        super().__init__()
        c1, c2, fc = int(16 * width), int(32 * width), int(128 * width)
        self.width = width
        self.features = nn.Sequential(
            nn.Conv2d(1, c1, 5),
            nn.ReLU(inplace=True),
            nn.Conv2d(c1, c1, 5),
            nn.ReLU(inplace=True),
            nn.MaxPool2d(2),
            nn.Conv2d(c1, c2, 3),
            nn.ReLU(inplace=True),
            nn.Conv2d(c2, c2, 3),
            nn.ReLU(inplace=True),
            nn.MaxPool2d(2),
        )
        self.head = nn.Sequential(nn.Conv2d(c2, fc, 8), nn.ReLU(inplace=True), nn.Conv2d(fc, fc, 1), nn.ReLU(inplace=True), nn.Conv2d(fc, N_ANGLES, 1))

    def forward(self, relative_depth: torch.Tensor) -> torch.Tensor:
        """(N, 1, H, W) depth minus grasp depth (m) -> (N, N_ANGLES, H', W') success logits."""
        x = relative_depth.clamp(-DEPTH_CLIP, DEPTH_CLIP) * DEPTH_SCALE
        return self.head(self.features(x))

    def dense(self, relative_depth: torch.Tensor) -> torch.Tensor:
        """``forward`` over whole metric images (N, 1, H, W), padded at the bottom and right (edge
        values) up to a multiple of SHAPE_STEP and cut back to the unpadded output grid: the same
        logits, since every output cell sees only its own crop. oneDNN builds and keeps kernels for
        every input shape it meets, and the metric images of real scenes come in any size: 1,500
        random sizes grew the process by 560 MB and still rising, padded ones held at 400 MB."""
        h, w = relative_depth.shape[-2:]
        padded = nn.functional.pad(relative_depth, (0, -w % SHAPE_STEP, 0, -h % SHAPE_STEP), mode="replicate")
        return self.forward(padded.contiguous(memory_format=torch.channels_last))[..., : (h - CROP) // STRIDE + 1, : (w - CROP) // STRIDE + 1]

    def crop_logits(self, crops: torch.Tensor) -> torch.Tensor:
        """(N, CROP, CROP) crops -> (N, N_ANGLES) logits."""
        return self.forward(crops[:, None]).flatten(1)


def save(model: FCGQCNN, path: Path, card: dict) -> None:
    """Weights at ``path`` (.pt) and the model card beside it (.json)."""
    checkpoint.save(model, path, {"width": model.width, "crop_px": CROP, "pixel_size_m": PIXEL_SIZE, "stride_px": STRIDE, "angle_bins": N_ANGLES} | card)


def load(name_or_path: str | Path, device: str = "cpu") -> tuple[FCGQCNN, dict]:
    """A shipped model by name (``top``, ``all``) or a .pt path, in eval mode, with its card."""
    return checkpoint.load(checkpoint.resolve(name_or_path, "gqcnn_"), lambda c: FCGQCNN(c.get("width", 1.0)), device, "scenegrasp train gqcnn")
