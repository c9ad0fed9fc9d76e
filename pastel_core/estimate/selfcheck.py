"""A self-check of the cameras without ground truth: the residual flow.

Where the scene is static, the optical flow between two neighbouring frames is fully explained by the
cameras and the depth: back-project frame i's depth, move it into frame j, project (``masks.rigid_flow``).
The residual ``|measured flow - implied flow|`` on static pixels is the figure "Structure and Motion from
Casual Videos" (Zhang et al., ECCV 2022) and its followers report to judge cameras estimated from a casual
video. Wrong intrinsics, a drifting pose or an inconsistent depth all leave a residual; correct ones leave
only the flow's own error.

Per frame i (partner i + 1; the last frame, i - 1) the residual is the median over the pixels that are
static (outside the dynamic mask), have valid depth, land inside frame j and pass the flow's
forward-backward check. The scene's figure is the median over frames, in pixels and relative to the
image's longer side. The cameras are flagged as not to be trusted above ``max_relative``, or when fewer
than ``min_used_fraction`` of the pixels could be measured: the dynamic masks come from the same residual
(``masks.py``), so cameras that explain little of the frame leave few "static" pixels, on which the
residual is small by construction.
"""

import numpy as np

from pastel_core.artifacts.models import CameraCheck
from pastel_core.estimate.flow import FlowPairs
from pastel_core.estimate.masks import forward_backward_ok, rigid_flow

#: Fewer usable pixels than this fraction of a frame give no figure for it.
MIN_PIXELS_FRACTION = 0.01


def residual_flow(rgb: np.ndarray, depth: np.ndarray, K: np.ndarray, cam_from_world: np.ndarray,
                  static: np.ndarray | None, flow_fn) -> tuple[np.ndarray, np.ndarray]:
    """``(residual_px [T], used_fraction [T])``: per frame, the median residual flow on its usable static
    pixels (NaN where fewer than ``MIN_PIXELS_FRACTION`` of them are usable) and that fraction."""
    count = len(rgb)
    residual = np.full(count, np.nan)
    used = np.zeros(count)
    if count < 2:
        return residual, used
    flow = FlowPairs(rgb, flow_fn)
    for i in range(count):
        j = i + 1 if i + 1 < count else i - 1
        measured = flow(i, j)
        implied = rigid_flow(depth[i], K[i], K[j], cam_from_world[j] @ np.linalg.inv(cam_from_world[i]))
        ok = forward_backward_ok(measured, flow(j, i)) & np.isfinite(implied).all(-1)
        if static is not None:
            ok &= static[i]
        used[i] = ok.mean()
        if used[i] >= MIN_PIXELS_FRACTION:
            residual[i] = float(np.median(np.linalg.norm(measured - np.nan_to_num(implied), axis=-1)[ok]))
        flow.release_below(i)
    return residual, used


def camera_check(rgb: np.ndarray, depth: np.ndarray, K: np.ndarray, cam_from_world: np.ndarray,
                 dynamic: np.ndarray | None, flow_fn, max_relative: float, min_used_fraction: float) -> CameraCheck:
    """The residual-flow check of a clip's cameras and depth (arrays in time order, all input frames)."""
    residual, used = residual_flow(rgb, depth, K, cam_from_world, None if dynamic is None else ~dynamic, flow_fn)
    finite = residual[np.isfinite(residual)]
    median = float(np.median(finite)) if len(finite) else None
    relative = None if median is None else median / max(rgb.shape[1:3])
    used_fraction = float(used.mean())
    return CameraCheck(
        residual_px=tuple(float(r) if np.isfinite(r) else None for r in residual), median_px=median,
        relative=relative, max_relative=max_relative, used_fraction=used_fraction,
        min_used_fraction=min_used_fraction,
        trusted=relative is not None and relative <= max_relative and used_fraction >= min_used_fraction)
