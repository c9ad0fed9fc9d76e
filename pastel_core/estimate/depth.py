"""Multi-view depth without a network: a plane sweep over neighbouring frames,
completed with the structure-from-motion points.

For reference frame i and sources i +- 3, i +- 6 (those that exist; past a
held-out frame, the next one out):

1. ``num_planes`` fronto-parallel planes in the reference camera, evenly
   spaced in inverse depth between ``near`` and ``far`` (from the sparse SfM
   depths: their 2nd and 98th percentiles, widened by 1.5x);
2. each source is warped into the reference through the plane's homography
   ``H = K_s (R + t n^T / d) K_r^-1`` (``cv2.warpPerspective``);
3. the matching cost is ``1 - ZNCC`` over 7x7 windows (box filters), the
   mean of the best two sources per pixel (robust to occlusion), blurred with
   sigma 1;
4. the depth is the best plane refined by a parabola through its neighbours;
   pixels whose best ZNCC is below ``min_zncc`` are unconfident;
5. geometric consistency, once every frame is swept: a confident pixel stays
   confident when its 3D point, moved into at least ``consistency_min`` of
   the frames i +- 1, i +- 2 (never a held-out one), lands on a swept depth
   within ``consistency_rel`` of its own (COLMAP's fusion test);
6. unconfident pixels are filled from the confident ones and the sparse SfM
   points by normalised convolution at growing Gaussian scales.

The consistency test drops what one frame's matching got wrong and its
neighbours do not confirm. On the ``demo`` frames as a video through the
estimate stage (SfM poses, unknown intrinsics) it took the static abs-rel from
4.1% to 2.9% on 48 frames (one round of SfM and masks; 3.7% to 2.4% with
two), and from 12.9% to 12.7% on 16, where the error left is systematic (the
self-calibrated focal length is 15% off). About 62% of the pixels stay
confident, against 80% before.

Measured on the ``demo`` scene at 1x (160x120, 48 frames) with pycolmap's
poses, scale from the sparse points (``pastel bench estimate``): abs-rel on
static pixels 5.8% with sources +-2, +-4 and ZNCC >= 0.5, 5.1% with ZNCC >= 0.7,
4.0% with sources +-3, +-6 and ZNCC >= 0.8 (the defaults; 80% of the pixels
confident). Moving objects are wrong (~35%), as for every multi-view method:
only a monocular prior fixes those.
"""

import cv2
import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from pastel_core.errors import StageError


class PlaneSweepConfig(BaseModel):
    """Plane-sweep stereo settings."""

    model_config = ConfigDict(frozen=True, extra="forbid")
    source_offsets: tuple[int, ...] = Field((-6, -3, 3, 6), description="Source frames relative to the reference.")
    num_planes: int = Field(96, ge=8, le=512, description="Depth hypotheses, uniform in inverse depth.")
    window_px: int = Field(7, ge=3, description="ZNCC window (odd).")
    min_zncc: float = Field(0.8, ge=-1, le=1, description="Best ZNCC below which a pixel is filled instead.")
    best_of: int = Field(2, ge=1, description="Average the cost of this many best sources per pixel.")
    consistency_offsets: tuple[int, ...] = Field((-2, -1, 1, 2), description="Frames the geometric consistency "
                                                                              "test checks a depth against.")
    consistency_rel: float = Field(0.02, gt=0, description="Relative depth difference within which a "
                                                           "neighbour confirms a pixel's depth.")
    consistency_min: int = Field(2, ge=0, description="Neighbours that must confirm a confident depth "
                                                      "(0 = no test; fewer when the clip has fewer).")


def _grey(rgb: np.ndarray) -> np.ndarray:
    return cv2.cvtColor(np.ascontiguousarray(rgb), cv2.COLOR_RGB2GRAY).astype(np.float32) / 255.0


def _zncc(ref: np.ndarray, src: np.ndarray, valid: np.ndarray, window: int) -> np.ndarray:
    box = (window, window)
    mean_r, mean_s = cv2.blur(ref, box), cv2.blur(src, box)
    var_r = cv2.blur(ref * ref, box) - mean_r**2
    var_s = cv2.blur(src * src, box) - mean_s**2
    cov = cv2.blur(ref * src, box) - mean_r * mean_s
    zncc = cov / np.sqrt(np.maximum(var_r * var_s, 1e-8))
    covered = cv2.blur(valid.astype(np.float32), box) > 0.999
    return np.where(covered & (var_r > 1e-5) & (var_s > 1e-5), zncc, -1.0)


def depth_range(sparse_z: list[np.ndarray]) -> tuple[float, float]:
    z = np.concatenate([s for s in sparse_z if len(s)]) if any(len(s) for s in sparse_z) else np.zeros(0)
    z = z[z > 0]
    if len(z) < 10:
        raise StageError(f"structure from motion left {len(z)} points with a positive depth: too few to bound "
                         "the plane sweep (a clip with more texture or parallax, or a dataset with depth)")
    return float(np.percentile(z, 2) / 1.5), float(np.percentile(z, 98) * 1.5)


def source_frames(i: int, count: int, offsets: tuple[int, ...], excluded: frozenset[int] = frozenset()) -> list[int]:
    """The sources of reference frame ``i``: ``i + offset`` for each offset, stepping further out in the
    offset's direction past ``excluded`` frames (the held-out ones); the nearest allowed neighbours when no
    offset lands inside the clip."""
    def step_out(j: int, direction: int) -> int | None:
        while 0 <= j < count and j in excluded:
            j += direction
        return j if 0 <= j < count else None

    sources = [step_out(i + o, 1 if o > 0 else -1) for o in offsets if o != 0]
    sources = list(dict.fromkeys(j for j in sources if j is not None and j != i))
    if not sources:
        sources = [j for j in (step_out(i - 1, -1), step_out(i + 1, 1)) if j is not None]
    return sources


def plane_sweep(rgb: np.ndarray, K: np.ndarray, cam_from_world: np.ndarray, i: int, near: float, far: float,
                cfg: PlaneSweepConfig, excluded: frozenset[int] = frozenset()) -> tuple[np.ndarray, np.ndarray]:
    """``(depth [H, W], best ZNCC [H, W])`` of frame i from its neighbours (never an ``excluded`` one)."""
    count, height, width = rgb.shape[:3]
    sources = source_frames(i, count, cfg.source_offsets, excluded)
    ref = _grey(rgb[i])
    inv_depths = np.linspace(1.0 / near, 1.0 / far, cfg.num_planes)
    K_ref_inv = np.linalg.inv(K[i])
    world_from_ref = np.linalg.inv(cam_from_world[i])
    normal = np.array([0.0, 0.0, 1.0])
    scores = np.full((cfg.num_planes, height, width), -1.0, np.float32)
    greys = {j: _grey(rgb[j]) for j in sources}
    ones = np.ones((height, width), np.float32)
    for p, inv_d in enumerate(inv_depths):
        per_source = []
        for j in sources:
            s_from_r = cam_from_world[j] @ world_from_ref
            H = K[j] @ (s_from_r[:3, :3] + np.outer(s_from_r[:3, 3], normal) * inv_d) @ K_ref_inv
            flags = cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP
            warped = cv2.warpPerspective(greys[j], H, (width, height), flags=flags)
            valid = cv2.warpPerspective(ones, H, (width, height), flags=flags) > 0.999
            per_source.append(_zncc(ref, warped, valid, cfg.window_px))
        stack = np.sort(np.stack(per_source), axis=0)[::-1]  # best first
        scores[p] = stack[: cfg.best_of].mean(axis=0)
    cost = np.stack([cv2.GaussianBlur(1.0 - s, (0, 0), 1.0) for s in scores])
    best = np.argmin(cost, axis=0)
    rows, cols = np.indices(best.shape)
    lo, hi = np.clip(best - 1, 0, cfg.num_planes - 1), np.clip(best + 1, 0, cfg.num_planes - 1)
    c0, c1, c2 = cost[lo, rows, cols], cost[best, rows, cols], cost[hi, rows, cols]
    denom = c0 - 2 * c1 + c2
    offset = np.where((denom > 1e-6) & (lo != best) & (hi != best), 0.5 * (c0 - c2) / np.maximum(denom, 1e-6), 0.0)
    step = inv_depths[1] - inv_depths[0]
    inv = inv_depths[best] + np.clip(offset, -0.5, 0.5) * step
    return (1.0 / inv).astype(np.float32), (1.0 - c1).astype(np.float32)


def consistent_depth(depth: np.ndarray, confident: np.ndarray, K: np.ndarray, cam_from_world: np.ndarray,
                     cfg: PlaneSweepConfig, excluded: frozenset[int] = frozenset()) -> np.ndarray:
    """Bool ``[T, H, W]``: the ``confident`` pixels whose depth at least ``cfg.consistency_min`` neighbouring
    frames confirm: the pixel's 3D point, moved into neighbour j, has a depth within ``consistency_rel`` of
    j's swept depth where it lands (j's own confident or not: a neighbour's fill never confirms)."""
    if cfg.consistency_min == 0:
        return confident
    count, height, width = depth.shape
    ys, xs = np.mgrid[0:height, 0:width].astype(np.float64)
    pixels = np.stack([xs, ys, np.ones_like(xs)], -1)
    out = np.zeros_like(confident)
    for i in range(count):
        points = (pixels @ np.linalg.inv(K[i]).T) * depth[i][..., None]
        world_from_i = np.linalg.inv(cam_from_world[i])
        partners = source_frames(i, count, cfg.consistency_offsets, excluded)
        votes = np.zeros((height, width), np.int32)
        for j in partners:
            j_from_i = cam_from_world[j] @ world_from_i
            in_j = points @ j_from_i[:3, :3].T + j_from_i[:3, 3]
            z = in_j[..., 2]
            with np.errstate(divide="ignore", invalid="ignore"):
                uv = (in_j @ K[j].T)[..., :2] / z[..., None]
            uv = np.where(np.isfinite(uv), uv, -1.0).astype(np.float32)
            theirs = cv2.remap(depth[j], uv[..., 0], uv[..., 1], cv2.INTER_NEAREST, borderMode=cv2.BORDER_CONSTANT,
                               borderValue=0.0)
            votes += (theirs > 0) & (z > 0) & (np.abs(z - theirs) < cfg.consistency_rel * theirs)
        out[i] = confident[i] & (votes >= min(cfg.consistency_min, len(partners)))
    return out


def fill_depth(depth: np.ndarray, weight: np.ndarray, max_sigma: float = 64.0) -> np.ndarray:
    """Fill pixels of zero ``weight`` by normalised convolution, doubling the Gaussian scale until none is left."""
    out = np.where(weight > 0, depth, 0.0).astype(np.float32)
    missing = weight <= 0
    sigma = 1.0
    while missing.any() and sigma <= max_sigma:
        num = cv2.GaussianBlur(out * (~missing), (0, 0), sigma)
        den = cv2.GaussianBlur((~missing).astype(np.float32), (0, 0), sigma)
        fill = den > 1e-3
        out = np.where(missing & fill, num / np.maximum(den, 1e-6), out)
        missing &= ~fill
        sigma *= 2
    if missing.any():
        out[missing] = np.median(out[~missing]) if (~missing).any() else 1.0
    return out


def multiview_depth(rgb: np.ndarray, K: np.ndarray, cam_from_world: np.ndarray,
                    sparse: list[tuple[np.ndarray, np.ndarray]] | None, cfg: PlaneSweepConfig,
                    progress=None, near_far: tuple[float, float] | None = None,
                    excluded: frozenset[int] = frozenset()) -> tuple[np.ndarray, np.ndarray]:
    """``(depth [T, H, W] float32 in the poses' units, confident [T, H, W] bool)`` for every frame.

    No frame's depth matches against an ``excluded`` frame (the held-out frames of the holdout protocol):
    their own depth comes from the other frames, and they shape nobody else's.

    The sweep's range comes from the sparse SfM depths, or from ``near_far`` (a dataset's bounds, as
    LLFF's ``poses_bounds.npy`` has) when there are no sparse points (``sparse=None``).
    """
    if sparse is None:
        if near_far is None:
            raise StageError("the plane sweep needs structure-from-motion points or the dataset's near/far "
                             "bounds, and has neither")
        sparse = [(np.zeros((0, 2)), np.zeros(0))] * len(rgb)
        near, far = near_far
    else:
        near, far = depth_range([z for _, z in sparse])
    count, height, width = rgb.shape[:3]
    swept = np.zeros((count, height, width), np.float32)
    confident = np.zeros((count, height, width), bool)
    for i in range(count):
        swept[i], score = plane_sweep(rgb, K, cam_from_world, i, near, far, cfg, excluded)
        confident[i] = score >= cfg.min_zncc
        if progress is not None:
            progress(i + 1, count, {})
    confident = consistent_depth(swept, confident, K, cam_from_world, cfg, excluded)
    depth = np.zeros((count, height, width), np.float32)
    for i in range(count):
        weight = confident[i].astype(np.float32)
        sweep = np.where(confident[i], swept[i], 0.0)
        uv, z = sparse[i]
        if len(z):  # SfM points are exact where they exist: they overwrite the sweep
            col = np.clip(np.round(uv[:, 0]).astype(int), 0, width - 1)
            row = np.clip(np.round(uv[:, 1]).astype(int), 0, height - 1)
            keep = z > 0
            sweep[row[keep], col[keep]] = z[keep]
            weight[row[keep], col[keep]] = 1.0
        depth[i] = fill_depth(sweep, weight)
        confident[i] = weight > 0
    return depth, confident
