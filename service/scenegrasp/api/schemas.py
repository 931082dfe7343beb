"""The wire contract's request at the boundary: pydantic models and the depth decoder.

Every check raises ``RequestError(field, message)``; both front doors turn it into a 4xx /
INVALID_ARGUMENT whose message names the field. What is checked: the depth's container (.npy or
16-bit PNG), dtype (float32 metres, or uint16 millimetres), shape (2-D, MIN_SIDE..MAX_SIDE px),
values (finite where given, not negative, at least one reading), the intrinsics (finite,
positive focal lengths, principal point inside the image), the camera pose (4x4, finite, a
rigid transform), the method, max_grasps and the options (unknown options are refused).
"""

from __future__ import annotations

import io
from typing import Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator

from scenegrasp.frame import Frame
from scenegrasp.geometry import is_rigid

MAX_UPLOAD_BYTES = 64 * 1024 * 1024
MIN_SIDE, MAX_SIDE = 32, 4096


class RequestError(ValueError):
    def __init__(self, field: str, message: str):
        super().__init__(f"{field}: {message}")
        self.field, self.message = field, message


class IntrinsicsModel(BaseModel):
    model_config = ConfigDict(extra="forbid")
    fx: float = Field(gt=0, allow_inf_nan=False)
    fy: float = Field(gt=0, allow_inf_nan=False)
    cx: float = Field(allow_inf_nan=False)
    cy: float = Field(allow_inf_nan=False)


class OptionsModel(BaseModel):
    model_config = ConfigDict(extra="forbid")
    seed: int = Field(0, ge=0, description="seeds the views' noise and the Monte-Carlo dropout: same request, same answer")
    sag_model: Literal["all", "top"] = Field("all", description="the grasp network SAG uses")
    timeout_s: float = Field(60.0, gt=0, le=600, description="answer 504 / DEADLINE_EXCEEDED after this long")


class PlanRequestModel(BaseModel):
    model_config = ConfigDict(extra="forbid")
    intrinsics: IntrinsicsModel
    camera_pose: list[list[float]] = Field(description="4x4 camera-to-world, OpenCV camera frame")
    method: Literal["baseline", "stg", "sag"] = "stg"
    max_grasps: int = Field(10, ge=1, le=100)
    options: OptionsModel = OptionsModel()

    @field_validator("camera_pose")
    @classmethod
    def _rigid(cls, value: list[list[float]]) -> list[list[float]]:
        pose = np.asarray(value, dtype=float) if all(len(r) == 4 for r in value) else np.zeros(0)
        if pose.shape != (4, 4):
            raise ValueError("must be a 4x4 matrix (a list of 4 rows of 4 numbers)")
        if not np.all(np.isfinite(pose)):
            raise ValueError("must hold finite numbers")
        if not is_rigid(pose):
            raise ValueError("is not a rigid transform (orthonormal rotation, last row 0 0 0 1)")
        return value


def parse_request_json(text: str | bytes) -> PlanRequestModel:
    """The ``request`` part: JSON -> PlanRequestModel, or RequestError naming the first bad field."""
    try:
        return PlanRequestModel.model_validate_json(text)
    except ValidationError as exc:
        err = exc.errors()[0]
        field = ".".join(["request", *[str(p) for p in err["loc"]]]) if err["loc"] else "request"
        raise RequestError(field, err["msg"]) from None


def decode_depth(data: bytes) -> np.ndarray:
    """A .npy float32 (metres) or 16-bit PNG (millimetres) depth file -> (H, W) float32 metres."""
    if len(data) > MAX_UPLOAD_BYTES:
        raise RequestError("depth", f"upload of {len(data)} bytes exceeds {MAX_UPLOAD_BYTES}")
    if data[:6] == b"\x93NUMPY":
        try:
            depth = np.load(io.BytesIO(data), allow_pickle=False)
        except Exception as exc:
            raise RequestError("depth", f"unreadable .npy file ({exc})") from None
        if depth.dtype != np.float32:
            raise RequestError("depth", f"a .npy depth must be float32 metres, got {depth.dtype}")
    elif data[:8] == b"\x89PNG\r\n\x1a\n":
        from PIL import Image

        try:
            image = np.asarray(Image.open(io.BytesIO(data)))
        except Exception as exc:
            raise RequestError("depth", f"unreadable PNG ({exc})") from None
        if image.dtype != np.uint16:
            raise RequestError("depth", f"a PNG depth must be 16-bit millimetres, got {image.dtype}")
        depth = image.astype(np.float32) / 1000.0
    else:
        raise RequestError("depth", "must be a .npy float32 file (metres) or a 16-bit PNG (millimetres)")
    return check_depth(depth)


def check_depth(depth: np.ndarray) -> np.ndarray:
    """Shape and value checks of a float32 depth image; NaN (no reading) becomes 0."""
    if depth.ndim != 2:
        raise RequestError("depth", f"must be a 2-D image, got shape {depth.shape}")
    if not (MIN_SIDE <= depth.shape[0] <= MAX_SIDE and MIN_SIDE <= depth.shape[1] <= MAX_SIDE):
        raise RequestError("depth", f"shape {depth.shape} outside {MIN_SIDE}..{MAX_SIDE} pixels per side")
    if np.isinf(depth).any():
        raise RequestError("depth", "holds infinite values (use 0 or NaN for no reading)")
    depth = np.nan_to_num(depth, nan=0.0).astype(np.float32)
    if (depth < 0).any():
        raise RequestError("depth", "holds negative values")
    if not (depth > 0).any():
        raise RequestError("depth", "has no valid reading (all 0 or NaN)")
    return depth


def make_frame(depth: np.ndarray, request: PlanRequestModel) -> Frame:
    """The pipeline's Frame, after the checks that need both parts (intrinsics against the image)."""
    h, w = depth.shape
    intr = request.intrinsics
    if not 0 <= intr.cx <= w:
        raise RequestError("request.intrinsics.cx", f"{intr.cx} is outside the image width {w}")
    if not 0 <= intr.cy <= h:
        raise RequestError("request.intrinsics.cy", f"{intr.cy} is outside the image height {h}")
    K = np.array([[intr.fx, 0, intr.cx], [0, intr.fy, intr.cy], [0, 0, 1.0]])
    return Frame(depth=depth, K=K, camera_pose=np.asarray(request.camera_pose, float))
