"""Dynamic masks: where the measured optical flow disagrees with the flow the
camera's motion alone would cause.

For frame i and a partner j (gaps 1, 2, 4 both ways):

1. rigid flow: back-project i's depth with K_i, move it by
   ``cam_from_world_j @ world_from_cam_i``, project with K_j;
2. a pixel votes *moving* when ``|flow - rigid| > max(tau_px, tau_rel |rigid|)``;
3. pixels whose flow fails the forward-backward check
   (``|f(p) + b(p + f(p))| < 0.5 + 0.05 |f(p)|``) or whose depth is invalid
   do not vote;
4. a pixel is moving where at least half of its voting partners say so;
5. the pixel votes are pooled over depth segments (4-connected regions whose
   neighbouring depths differ by less than ``segment_rel_step``): a segment
   is moving when at least ``segment_fraction`` of its pixels are, which
   fills the flow's holes on weakly textured object interiors and drops the
   halo DIS smears onto the background next to a moving edge; a 3x3 opening
   removes what is left isolated.

Measured on the ``demo`` scene at 1x with its own depth and poses (DIS):
IoU 0.49 from the per-pixel votes alone, 0.79 after the depth-segment pooling
(tests/estimate/test_masks.py holds the ``tiny`` figure with a margin).
"""

import cv2
import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components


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
                  gaps: tuple[int, ...] = (1, 2, 4), tau_px: float = 1.0, tau_rel: float = 0.15,
                  segment_rel_step: float = 0.04, segment_fraction: float = 0.3, opening_px: int = 3,
                  progress=None) -> np.ndarray:
    """Bool ``[T, H, W]``, True = moving, for frames ``rgb [T, H, W, 3]`` with depth, K and poses."""
    count = len(rgb)
    flows: dict[tuple[int, int], np.ndarray] = {}

    def flow(a: int, b: int) -> np.ndarray:
        if (a, b) not in flows:
            flows[(a, b)] = flow_fn(rgb[a], rgb[b])
        return flows[(a, b)]

    kernel = cv2.getStructuringElement(cv2.MORPH_RECT, (opening_px, opening_px))
    out = np.zeros(depth.shape, bool)
    for i in range(count):
        votes = np.zeros(depth.shape[1:], np.int32)
        voters = np.zeros(depth.shape[1:], np.int32)
        world_from_i = np.linalg.inv(cam_from_world[i])
        for j in partners(i, count, gaps):
            measured = flow(i, j)
            rigid = rigid_flow(depth[i], K[i], K[j], cam_from_world[j] @ world_from_i)
            ok = forward_backward_ok(measured, flow(j, i)) & np.isfinite(rigid).all(-1)
            residual = np.linalg.norm(measured - np.nan_to_num(rigid), axis=-1)
            moving = residual > np.maximum(tau_px, tau_rel * np.linalg.norm(np.nan_to_num(rigid), axis=-1))
            votes += moving & ok
            voters += ok
        mask = (voters > 0) & (2 * votes >= np.maximum(voters, 1))
        if segment_fraction > 0:
            mask = pool_over_segments(mask, depth[i], segment_rel_step, segment_fraction)
        out[i] = cv2.morphologyEx(mask.astype(np.uint8), cv2.MORPH_OPEN, kernel).astype(bool)
        # release flows no later frame needs
        for key in [k for k in flows if max(k) < i - max(gaps)]:
            del flows[key]
        if progress is not None:
            progress(i + 1, count, {})
    return out
