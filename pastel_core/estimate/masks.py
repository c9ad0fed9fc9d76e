"""Dynamic masks: where the measured optical flow disagrees with every flow the
camera's motion alone could cause.

For frame i and a partner j (gaps 2 and 4 both ways):

1. static flows: back-project i's depth with K_i, scaled by 1/(1 + e) and by
   1 + e (``depth_tolerance`` e), move both points by
   ``cam_from_world_j @ world_from_cam_i`` and project them with K_j. A
   static point whose depth lies anywhere in that range lands on the segment
   between the two projections (a segment of its epipolar line);
2. the residual is the distance from the measured flow's end point to that
   segment: e = 0 (the default, for a dataset's depth) is the distance to
   the one rigid flow, e = 1 (estimated depth: depths from half to twice the
   estimate) nearly the distance to the epipolar line, which no depth error
   can cause;
3. a pixel votes *moving* when the residual exceeds
   ``max(tau_px, tau_rel |rigid|)``;
4. pixels whose flow fails the forward-backward check
   (``|f(p) + b(p + f(p))| < 0.5 + 0.05 |f(p)|``) or whose depth is invalid
   do not vote;
5. a pixel is moving where at least half of its voting partners say so;
6. with depth whose edges follow the objects (a dataset's, a learned
   model's), the votes are pooled over depth segments (4-connected regions
   whose neighbouring depths differ by less than ``segment_rel_step``): a
   segment is moving when at least ``segment_fraction`` of its pixels are,
   which fills the flow's holes on weakly textured object interiors and drops
   the halo DIS smears onto the background next to a moving edge. Plane-sweep
   depth is wrong on moving objects (the sweep finds the depth that explains
   their motion as parallax), so its segments leak into the background; a
   5x5 closing fills the holes instead. A 3x3 opening removes what is left
   isolated.

The tolerance is what makes estimated depth usable: the plane sweep's depth
on a moving object absorbs the component of its motion along the epipolar
line, and its static depth is 12-17% off, so the residual to the one rigid
flow is small on moving pixels (0.2-1.4 px) and large on static ones at the
longer gaps; the residual to the segment is 0.5 px or less on 98-99% of the
static pixels at gaps 2 and 4 (``demo``, 16 frames, estimated chain).

Measured on the ``demo`` scene at 1x (DIS; IoU against the true masks):

| depth and poses | frames | before: gaps 1, 2, 4; 1 px or 15% of the rigid flow | now: gaps 2, 4; 0.5 px or 5% |
|---|---|---|---|
| the dataset's | 16 | 0.71 | 0.97 (e = 0, depth segments; 0.94 with e = 0.3) |
| the dataset's | 48 | 0.88 | 0.99 (e = 0, depth segments; 0.98 with e = 0.3) |
| estimated (SfM, plane sweep), one round | 16 | 0.007 | 0.46 (e = 1, closing; 0.03 with e = 0.3 and depth segments) |
| estimated (SfM, plane sweep), one round | 48 | 0.22 | 0.70 (e = 1, closing; 0.36 with e = 0.3 and depth segments) |

The estimate stage's second round (SfM with its features off these masks)
took the estimated rows to 0.52 and 0.72; pooling the estimated masks along
the flow's tracks and snapping them to colour segments (``mask_tracks.py``)
takes them to 0.81 and 0.81 (docs/inputs.md).

With learned depth (not measured: no weights here) the stage uses e = 1 and
the depth segments.

What the per-frame test misses is motion along the epipolar lines that the
plane sweep's depth explains away: an object moving at a steady velocity
beside a steadily moving camera looks like a static one at another depth, to
any multi-view test. The tracks carry the evidence of the frames where the
motion leaves the epipolar lines to those where it does not; an object that
never leaves them stays unseen. A monocular depth prior (``estimate.depth=
learned``) is what breaks that ambiguity.
"""

import cv2
import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

from pastel_core.estimate.flow import FlowPairs


def rigid_flow(depth_i: np.ndarray, K_i: np.ndarray, K_j: np.ndarray, j_from_i: np.ndarray) -> np.ndarray:
    """``[H, W, 2]`` flow from i to j of a static world, NaN where depth is invalid or behind camera j."""
    height, width = depth_i.shape
    ys, xs = np.mgrid[0:height, 0:width].astype(np.float64)
    pix = np.stack([xs, ys, np.ones_like(xs)], -1)
    rays = pix @ np.linalg.inv(K_i).T
    points = rays * depth_i[..., None].astype(np.float64)
    in_j = points @ j_from_i[:3, :3].T + j_from_i[:3, 3]
    z = in_j[..., 2]
    ok = (depth_i > 0) & (z > 1e-6)
    proj = in_j @ K_j.T
    with np.errstate(divide="ignore", invalid="ignore"):
        uv = proj[..., :2] / proj[..., 2:3]
    flow = (uv - pix[..., :2]).astype(np.float32)
    flow[~ok] = np.nan
    return flow


def static_residual(measured: np.ndarray, depth_i: np.ndarray, K_i: np.ndarray, K_j: np.ndarray,
                    j_from_i: np.ndarray, depth_tolerance: float) -> tuple[np.ndarray, np.ndarray]:
    """``(residual [H, W] px, rigid [H, W, 2])``: the distance from each measured flow's end point to the
    flows of a static point with depth in ``[d / (1 + e), d (1 + e)]`` (``e = depth_tolerance``), and the
    rigid flow at the depth itself; NaN where the depth is invalid or a point lies behind camera j."""
    rigid = rigid_flow(depth_i, K_i, K_j, j_from_i)
    if depth_tolerance <= 0:
        return np.linalg.norm(measured - rigid, axis=-1), rigid
    near = rigid_flow(depth_i / (1.0 + depth_tolerance), K_i, K_j, j_from_i)
    far = rigid_flow(depth_i * (1.0 + depth_tolerance), K_i, K_j, j_from_i)
    # the segment between the two projections is the image of the ray's segment between the two depths
    ab = far - near
    length2 = (ab * ab).sum(-1)
    t = np.clip(((measured - near) * ab).sum(-1) / np.where(length2 > 1e-12, length2, 1.0), 0.0, 1.0)
    residual = np.linalg.norm(measured - (near + t[..., None] * ab), axis=-1)
    invalid = ~(np.isfinite(near).all(-1) & np.isfinite(far).all(-1))
    residual[invalid] = np.nan
    rigid[invalid] = np.nan
    return residual, rigid


def forward_backward_ok(forward: np.ndarray, backward: np.ndarray) -> np.ndarray:
    """Bool ``[H, W]``: the backward flow, sampled where the forward flow lands, brings the pixel back."""
    height, width = forward.shape[:2]
    ys, xs = np.mgrid[0:height, 0:width].astype(np.float32)
    map_x, map_y = xs + forward[..., 0], ys + forward[..., 1]
    back = cv2.remap(backward, map_x, map_y, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
    inside = (map_x >= 0) & (map_x <= width - 1) & (map_y >= 0) & (map_y <= height - 1)
    err = np.linalg.norm(forward + back, axis=-1)
    return inside & (err < 0.5 + 0.05 * np.linalg.norm(forward, axis=-1))


def partners(i: int, count: int, gaps: tuple[int, ...]) -> list[int]:
    return [j for g in gaps for j in (i - g, i + g) if 0 <= j < count]


def depth_segments(depth: np.ndarray, rel_step: float) -> np.ndarray:
    """Int ``[H, W]`` labels of 4-connected regions with relative depth steps below ``rel_step`` (0 = own label)."""
    d = depth.astype(np.float64)
    height, width = d.shape
    idx = np.arange(height * width).reshape(height, width)
    valid = d > 0
    right = (np.abs(np.diff(d, axis=1)) < rel_step * np.minimum(d[:, 1:], d[:, :-1])) & valid[:, 1:] & valid[:, :-1]
    down = (np.abs(np.diff(d, axis=0)) < rel_step * np.minimum(d[1:], d[:-1])) & valid[1:] & valid[:-1]
    a = np.concatenate([idx[:, :-1][right], idx[:-1][down]])
    b = np.concatenate([idx[:, 1:][right], idx[1:][down]])
    graph = coo_matrix((np.ones(len(a), np.int8), (a, b)), shape=(height * width, height * width))
    return connected_components(graph, directed=False)[1].reshape(height, width)


def pool_over_segments(votes: np.ndarray, depth: np.ndarray, rel_step: float, fraction: float) -> np.ndarray:
    labels = depth_segments(depth, rel_step).ravel()
    size = np.bincount(labels)
    moving = np.bincount(labels, weights=votes.ravel().astype(np.float64))
    return ((moving / size) >= fraction)[labels].reshape(votes.shape)


def dynamic_masks(rgb: np.ndarray, depth: np.ndarray, K: np.ndarray, cam_from_world: np.ndarray, flow_fn,
                  gaps: tuple[int, ...] = (2, 4), tau_px: float = 0.5, tau_rel: float = 0.05,
                  depth_tolerance: float = 0.0, segment_rel_step: float = 0.04, segment_fraction: float = 0.3,
                  opening_px: int = 3, closing_px: int = 5, progress=None) -> np.ndarray:
    """Bool ``[T, H, W]``, True = moving, for frames ``rgb [T, H, W, 3]`` with depth, K and poses;
    ``segment_fraction=0`` pools with a ``closing_px`` closing instead of depth segments (``closing_px=0``:
    neither)."""
    count = len(rgb)
    flow = FlowPairs(rgb, flow_fn)
    kernel = cv2.getStructuringElement(cv2.MORPH_RECT, (opening_px, opening_px))
    closing = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (closing_px, closing_px)) if closing_px else None
    out = np.zeros(depth.shape, bool)
    for i in range(count):
        votes = np.zeros(depth.shape[1:], np.int32)
        voters = np.zeros(depth.shape[1:], np.int32)
        world_from_i = np.linalg.inv(cam_from_world[i])
        for j in partners(i, count, gaps):
            measured = flow(i, j)
            residual, rigid = static_residual(measured, depth[i], K[i], K[j], cam_from_world[j] @ world_from_i,
                                              depth_tolerance)
            ok = forward_backward_ok(measured, flow(j, i)) & np.isfinite(residual)
            moving = np.nan_to_num(residual) > np.maximum(tau_px,
                                                          tau_rel * np.linalg.norm(np.nan_to_num(rigid), axis=-1))
            votes += moving & ok
            voters += ok
        mask = (voters > 0) & (2 * votes >= np.maximum(voters, 1))
        if segment_fraction > 0:
            mask = pool_over_segments(mask, depth[i], segment_rel_step, segment_fraction)
        elif closing is not None:
            mask = cv2.morphologyEx(mask.astype(np.uint8), cv2.MORPH_CLOSE, closing).astype(bool)
        out[i] = cv2.morphologyEx(mask.astype(np.uint8), cv2.MORPH_OPEN, kernel).astype(bool)
        flow.release_below(i - max(gaps))  # no later frame needs them
        if progress is not None:
            progress(i + 1, count, {})
    return out
