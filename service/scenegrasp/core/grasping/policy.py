"""The grasp policy: one depth view in, ranked 6-DoF grasps out, by dense FC-GQ-CNN evaluation.

For each object of the mask (or for the whole valid image when there is no mask):
1. cut its bounding box plus half a crop out of the hole-filled depth image and resample it to a
   metric image (image_grasps.PIXEL_SIZE at the object's median depth);
2. tile the grasp depth (``depth_bins``): DEPTH_BINS depths evenly from FIRST_DEPTH past the
   object's nearest point to DEPTH_RANGE deeper, or to the deepest depth that keeps the
   fingertips TIP_CLEARANCE in front of the deepest surface the crop sees, and run the network
   once over the stack (every angle bin at every crop position). From above, that surface is the
   table: the network rated grasps 6 cm deep on 1.5 cm scissors as high as 1 cm deep, and every
   grasp it proposed there went through the table; a low object now gets its depths closer
   together, one object under about 1.7 cm just the limit. From the side it is the table behind
   the object, so the limit is weak there (the pipeline's collision check against the estimated
   scene still drops grasps into the table; the baseline has no such check). Depths in front of
   the surface seen at a crop's centre are ruled out too (the TCP, between the pads, would be in
   the air: seen from the side, a low box's far top face lies well behind its nearest point, and
   the network rated grasps in the air above it near 0.5). Given the view's noise-free depth
   (``geometry``, a rendered view), the limit is read off it and every grasp is placed at its
   depth below the noise-free surface at its centre: the paper's Gamma noise scales a whole view
   by about 1.4 % (8 mm at the views' 60 cm), which moved side-view grasps into or off the object;
3. keep, per crop position and angle bin, the deepest depth whose quality is within
   DEPTH_TOLERANCE of that angle's best (the analytic label saturates, so equally rated depths
   differ only in how much of the pads holds the object: the shallowest pinches its top edge and
   lets go when lifted), only where the grasp centre lies on the object; greedy non-maximum
   suppression over positions and angles (best first; an entry is dropped when one kept before
   lies closer than NMS_RADIUS and fewer than ANGLE_SEPARATION bins from it) and the top-k of
   what remains. Local maxima of the best angle alone kept one grasp per smooth quality hill (one
   per apple or box top) at one angle, and ranking had nothing to fall back on when that one
   collided (the hand closing across a bottle's long side). A network trained on grasps clear
   of the table alone (its card's ``clear_of_table_only``, `train gqcnn --clear-of-table-only`)
   never learnt that a grasp into the table fails: given the table plane (``table_z``), cells
   and angles whose swept hand enters it are ruled out before the suppression, or they fill the
   top-k and the pipeline's collision check leaves nothing (docs/gqcnn/clear_of_table);
4. turn each into a 6-DoF grasp in the world (approach along the optical axis, docs/conventions.md TCP
   frame), with the jaw opening read off the depth profile along the closing axis.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np
import torch
from scipy.ndimage import maximum_filter

from scenegrasp.core import hand
from scenegrasp.core.camera import Intrinsics
from scenegrasp.core.grasping import fcgqcnn
from scenegrasp.core.grasping.analytic import clear_of_table
from scenegrasp.core.grasping.grasp import Grasp
from scenegrasp.core.grasping.image_grasps import CROP, PIXEL_SIZE, STRIDE, bin_angles, crop_centres, fill_holes, image_grasp_poses, resample_to_metric
from scenegrasp.core.precision import inference, network_format

DEPTH_BINS = 8
DEPTH_RANGE = 0.07  # m from the first grasp depth to the last, where the fingertips' limit allows
FIRST_DEPTH = 0.005  # m past the object's nearest point
MIN_FIRST_DEPTH = 0.002  # m past it, where the fingertips' limit is closer than FIRST_DEPTH (a thin object)
DEPTH_TOLERANCE = 0.05  # quality below an angle's best at a cell within which a deeper grasp is preferred
NMS_RADIUS = 0.02  # m between kept grasp centres of similar angle
ANGLE_SEPARATION = 4  # angle bins (45 deg) between kept grasps at nearby centres
TIP_CLEARANCE = 0.003  # m the fingertips keep in front of the deepest surface in the crop (the table)
WIDTH_MARGIN = 0.01  # m added to the measured object width for the pre-grasp opening


@dataclass
class PolicyResult:
    grasps: list[Grasp]
    timings_ms: dict[str, float] = field(default_factory=dict)


class GraspPolicy:
    """A loaded FC-GQ-CNN (``model``: shipped name or .pt path) kept warm on ``device``, run in
    the grasp network's format for ``precision`` (core/precision.py)."""

    def __init__(self, model: str = "top", device: str = "cpu", precision: str = "fp32"):
        self.net, self.card = fcgqcnn.load(model, device)
        self.net = self.net.to(memory_format=torch.channels_last)  # core/precision.py: the layout oneDNN runs fastest
        self.device, self.precision = device, network_format(precision, device, "grasp")
        self.name = str(model)
        self.clear_of_table_only = bool(self.card.get("config", {}).get("clear_of_table_only", False))

    def plan(
        self,
        depth: np.ndarray,
        intr: Intrinsics,
        camera_pose: np.ndarray,
        mask: np.ndarray | None = None,
        top_k: int = 20,
        view: str = "",
        geometry: np.ndarray | None = None,
        table_z: float | None = None,
    ) -> PolicyResult:
        """Ranked grasps (best first) from depth (H, W) m, intrinsics, camera-to-world pose (4, 4)
        and an optional object mask (H, W) int (0 = not an object, k > 0 = object k). ``geometry``
        (H, W) m: the noise-free depth of the same view where it is known (a rendered view of the
        estimated scene); the network still sees ``depth``, but each grasp is placed at its depth
        below the surface at its centre in ``geometry``, and the fingertips' limit is read off it.
        ``table_z`` m: the table plane z = table_z in the world, for a network trained on grasps
        clear of the table alone (step 3 of the module's docstring; ignored for other networks)."""
        timings = {"resample": 0.0, "network": 0.0, "select": 0.0}
        filled = fill_holes(depth)
        if geometry is not None and geometry.shape != depth.shape:
            raise ValueError(f"geometry has shape {geometry.shape}, the depth image {depth.shape}")
        clean = None if geometry is None else fill_holes(geometry)
        if mask is None:
            mask = (filled > 0).astype(np.int32)
        candidates = []
        for obj in np.unique(mask[mask > 0]):
            candidates += self._plan_object(
                filled, clean, intr, camera_pose, mask == obj, int(obj), top_k, timings, table_z if self.clear_of_table_only else None
            )
        candidates.sort(key=lambda g: -g.quality)
        for g in candidates:
            g.view = view
        return PolicyResult(candidates[:top_k], {k: round(v * 1e3, 2) for k, v in timings.items()})

    def _plan_object(self, depth, clean, intr, camera_pose, obj_mask, obj_id, top_k, timings, table_z) -> list[Grasp]:
        t0 = time.perf_counter()
        z = depth[obj_mask]
        z = z[z > 0]
        if len(z) < 10:
            return []
        z_ref = float(np.median(z))
        margin = int(np.ceil((CROP / 2 + 2) * PIXEL_SIZE * intr.fx / z_ref))
        rows, cols = np.nonzero(obj_mask)
        r0, r1 = max(rows.min() - margin, 0), min(rows.max() + margin + 1, intr.height)
        c0, c1 = max(cols.min() - margin, 0), min(cols.max() + margin + 1, intr.width)
        roi_intr = Intrinsics(intr.fx, intr.fy, intr.cx - c0, intr.cy - r0, c1 - c0, r1 - r0)
        image, metric = resample_to_metric(depth[r0:r1, c0:c1], roi_intr, z_ref)
        on_object, _ = resample_to_metric(obj_mask[r0:r1, c0:c1].astype(np.float32), roi_intr, z_ref)
        if min(image.shape) < CROP:
            return []
        geometry = image if clean is None else resample_to_metric(clean[r0:r1, c0:c1], roi_intr, z_ref)[0]
        u, v = crop_centres(image.shape)
        centre = np.round(v).astype(int), np.round(u).astype(int)  # each cell's centre pixel in the metric image
        shift = geometry[centre] - image[centre]  # (H', W') m, the noise at each cell's centre
        farthest = maximum_filter(geometry, size=CROP)[centre]  # (H', W') deepest surface in the crop (the table)
        deepest = farthest - TIP_CLEARANCE - hand.FINGERTIP_BEYOND_TCP - shift  # (H', W') deepest TCP depth in ``image``
        on_cells = on_object[centre] > 0.5  # (H', W') crop centres on the object
        if not on_cells.any():
            return []
        depths = depth_bins(float(np.percentile(z, 1)), float(np.median(deepest[on_cells])))
        t1 = time.perf_counter()
        with inference(self.device, self.precision):
            x = torch.from_numpy(image)[None, None].to(self.device) - torch.from_numpy(depths.astype(np.float32)).to(self.device)[:, None, None, None]
            prob = torch.sigmoid(self.net.dense(x).float()).cpu().numpy()  # (D, A, H', W')
        assert prob.shape[2:] == u.shape, "crop_centres disagrees with the network's output grid"
        t2 = time.perf_counter()
        surface = image[centre]  # (H', W') depth seen there
        feasible = (depths[:, None, None] >= surface) & (depths[:, None, None] <= deepest)
        prob = np.where(feasible[:, None], prob, 0.0)
        d_best, q = choose_depths(prob)  # (A, H', W') each
        q = np.where(on_cells, q, 0.0)
        if table_z is not None and q.any():  # the network's domain: grasps clear of the table (step 3)
            a, r, c = np.nonzero(q > 0)
            poses = image_grasp_poses(u[r, c], v[r, c], bin_angles()[a], depths[d_best[a, r, c]] + shift[r, c], metric, camera_pose)
            into_table = ~clear_of_table(poses, table_z)
            q[a[into_table], r[into_table], c[into_table]] = 0.0
        bins, rows, cols = greedy_nms(q, NMS_RADIUS / PIXEL_SIZE / STRIDE, ANGLE_SEPARATION, top_k)
        us, vs = u[rows, cols], v[rows, cols]
        angles, gdepths = bin_angles()[bins], depths[d_best[bins, rows, cols]]
        poses = image_grasp_poses(us, vs, angles, gdepths + shift[rows, cols], metric, camera_pose)
        widths = jaw_openings(image, us, vs, angles, gdepths)
        out = [Grasp(poses[k], float(widths[k]), float(q[bins[k], rows[k], cols[k]]), obj_id, "") for k in range(len(angles))]
        timings["resample"] += t1 - t0
        timings["network"] += t2 - t1
        timings["select"] += time.perf_counter() - t2
        return out


def depth_bins(near: float, limit: float) -> np.ndarray:
    """(D,) TCP depths (m) to try on an object whose nearest point is ``near`` and whose TCP may go
    no deeper than ``limit`` (the fingertips' limit): DEPTH_BINS evenly from FIRST_DEPTH past
    ``near`` to DEPTH_RANGE deeper or to ``limit``, whichever comes first. Where ``limit`` is
    closer than FIRST_DEPTH (an object under about 1.7 cm), the one depth ``limit``, but never
    less than MIN_FIRST_DEPTH past ``near`` (a depth beyond the limit, which the policy rules out)."""
    first = float(np.clip(limit, near + MIN_FIRST_DEPTH, near + FIRST_DEPTH))
    last = min(first + DEPTH_RANGE, max(limit, first))
    return np.linspace(first, last, DEPTH_BINS) if last > first else np.array([first])


def choose_depths(prob: np.ndarray, tolerance: float = DEPTH_TOLERANCE) -> tuple[np.ndarray, np.ndarray]:
    """Per angle and cell of ``prob`` (D depths, shallow first, x A angles x H' x W'): (depth
    index, quality), each (A, H', W'): the deepest depth within ``tolerance`` of that angle's best."""
    near_best = prob >= prob.max(axis=0) - tolerance
    depth = len(prob) - 1 - np.argmax(near_best[::-1], axis=0)
    return depth, np.take_along_axis(prob, depth[None], axis=0)[0]


def greedy_nms(q: np.ndarray, radius: float, angle_separation: int, top_k: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(angle bins, rows, cols) of up to ``top_k`` entries of ``q`` (A angle bins x H' x W'), best
    first, with q > 0, each at least ``radius`` cells or ``angle_separation`` bins (circularly:
    the bins fold by half a turn) from every entry kept before it: take the best, suppress its
    neighbourhood, repeat (one vectorised pass per kept grasp)."""
    q = q.copy()
    bins = np.arange(len(q))
    rows, cols = np.indices(q.shape[1:])
    kept = []
    while len(kept) < top_k:
        best = np.unravel_index(int(np.argmax(q)), q.shape)
        if q[best] <= 0:
            break
        kept.append(best)
        turn = np.abs(bins - best[0])
        near_angle = np.minimum(turn, len(q) - turn) < angle_separation
        near_cell = (rows - best[1]) ** 2 + (cols - best[2]) ** 2 < radius**2
        q[near_angle[:, None, None] & near_cell[None]] = 0.0
    return tuple(np.array([k[i] for k in kept], dtype=int) for i in range(3))


def jaw_openings(image: np.ndarray, u: np.ndarray, v: np.ndarray, angles: np.ndarray, depths: np.ndarray) -> np.ndarray:
    """(G,) pre-grasp jaw openings (m) of G image grasps on a metric ``image`` (H, W): twice the
    farthest point along each closing axis, within the stroke, whose surface the fingertips would
    reach at the grasp's depth, plus WIDTH_MARGIN; the whole stroke where none is reached."""
    offsets = np.arange(-hand.MAX_OPENING / 2, hand.MAX_OPENING / 2 + 1e-9, PIXEL_SIZE / 2)  # (K,) m along the closing axis
    cols = np.clip(np.round(u[:, None] + offsets / PIXEL_SIZE * np.cos(angles)[:, None]).astype(int), 0, image.shape[1] - 1)
    rows = np.clip(np.round(v[:, None] + offsets / PIXEL_SIZE * np.sin(angles)[:, None]).astype(int), 0, image.shape[0] - 1)
    reached = image[rows, cols] < depths[:, None] + hand.FINGERTIP_BEYOND_TCP  # (G, K)
    farthest = np.where(reached, np.abs(offsets), 0.0).max(axis=1, initial=0.0)
    return np.where(reached.any(axis=1), np.minimum(2 * farthest + WIDTH_MARGIN, hand.MAX_OPENING), hand.MAX_OPENING)
