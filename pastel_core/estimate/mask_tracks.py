"""Dynamic masks pooled along point tracks: a point is moving when it is moving in enough of the frames it
can be followed through.

A multi-view test can only see the part of a point's motion that leaves its epipolar line. With estimated
depth, which absorbs the rest, a moving object goes unseen in the frames where its motion happens to run
along the epipolar lines, and is found in the frames where it does not (``masks.py``). Its points are the
same points from frame to frame, so the evidence of the frames where it shows can be carried to those where
it does not:

1. each pixel of frame i is followed through up to ``window`` frames forward and backward by chaining the
   optical flow between consecutive frames; the track ends at the first step whose flow fails the
   forward-backward check or leaves the image;
2. the pixel's score is the fraction of the frames on its track (frame i itself included) whose per-frame
   mask holds it at the tracked position (nearest pixel);
3. it is moving when the score reaches ``fraction``; a 3x3 opening removes what is left isolated;
4. the result snaps to the frame's colour edges: scikit-image's Felzenszwalb-Huttenlocher graph segmentation
   (``colour_scale`` 25, segments of at least ``colour_min_px`` pixels) cuts the frame into small regions of
   one colour, and each region takes the label of the majority of its pixels. Flow is smooth across an
   object's edge, so the masks' edges wander by a pixel or two; an object's edge is mostly a colour edge.

Measured on the ``demo`` frames as a plain image sequence (unknown intrinsics, SfM cameras, plane-sweep
depth; IoU against the true masks, the masks of the estimate stage's final round):

| frames | per frame (before) | along tracks (window 8, fraction 0.3) | and snapped to colour segments (default) |
|---|---|---|---|
| 16 | 0.52 (precision 0.88, recall 0.56) | 0.74 (0.85, 0.85) | 0.81 (0.91, 0.88) |
| 48 | 0.72 (0.91, 0.77) | 0.80 (0.90, 0.88) | 0.81 (0.91, 0.89) |

Each column is one run of the whole estimate stage (two rounds): the better first-round masks also change the
second round's cameras and depth. On the 48 frames, Felzenszwalb scales of 10 to 50 with segments of 5 to 10
pixels gave 0.80-0.82 on the same tracked masks, and 0.76-0.79 on the 16.

Three other scenes of the ``demo`` preset as image sequences, 32 frames each, one stage run with pooling and
one without (the default settings otherwise): ``room`` (seed 1) 0.70 -> 0.83, ``orbit`` (seed 2) 0.48 ->
0.65, ``tabletop`` (seed 3) 0.46 -> 0.65. Recall rises to 0.93-0.98 on all three, and precision with it
(0.52-0.72 -> 0.66-0.84): a false detection that no other frame confirms is dropped.

With the dataset's depth and cameras the per-frame masks are already right (IoU 0.97-0.99) and pooling them
along tracks costs 0.08-0.1 (tracks that drift across an object's edge for a frame or two carry its label
with them), so the estimate stage pools only masks made from estimated depth. Most of what is left is at
the objects' edges: before the colour snap, 78% of the wrong pixels of the 48-frame clip lay within 2 px of
a true edge.

Cost: two extra flows per frame (consecutive frames, both ways), ``4 window`` remaps of the frame per frame
and one segmentation; only the flows within ``window`` frames of the current one are kept. Measured on 48
frames of a real clip at 480x270 (one run, 2 cores, sgemm 93 GFLOP/s in the same run): 244 ms per frame, of
which the segmentation took 168 ms and each flow 12 ms. At 160x120 (whose flows DIS computes upsampled to
640x480) it took 71 ms per frame, on the same machine under load.
"""

import cv2
import numpy as np
from skimage.segmentation import felzenszwalb

from pastel_core.estimate.flow import FlowPairs
from pastel_core.estimate.masks import forward_backward_ok


class _CheckedFlows:
    """Flows between consecutive frames with their forward-backward checks, each computed once, released when
    no later frame's tracks can reach them."""

    def __init__(self, rgb: np.ndarray, flow_fn) -> None:
        self._flow = FlowPairs(rgb, flow_fn)
        self._checked: dict[tuple[int, int], tuple[np.ndarray, np.ndarray]] = {}

    def __call__(self, a: int, b: int) -> tuple[np.ndarray, np.ndarray]:
        """``(flow [H, W, 2] float32, ok [H, W] uint8)`` from frame a to frame b."""
        if (a, b) not in self._checked:
            forward = self._flow(a, b)
            self._checked[(a, b)] = forward, forward_backward_ok(forward, self._flow(b, a)).astype(np.uint8)
        return self._checked[(a, b)]

    def release_below(self, frame: int) -> None:
        self._flow.release_below(frame)
        for key in [k for k in self._checked if max(k) < frame]:
            del self._checked[key]


def snap_to_colour_segments(mask: np.ndarray, rgb: np.ndarray, scale: float = 25.0, min_px: int = 10) -> np.ndarray:
    """Bool ``[H, W]``: each Felzenszwalb-Huttenlocher segment of ``rgb [H, W, 3]`` takes its pixels'
    majority label in ``mask``."""
    labels = felzenszwalb(rgb, scale=scale, sigma=0.5, min_size=min_px).ravel()
    moving = np.bincount(labels, weights=mask.ravel().astype(np.float64))
    return (2.0 * moving >= np.bincount(labels))[labels].reshape(mask.shape)


def pool_along_tracks(masks: np.ndarray, rgb: np.ndarray, flow_fn, window: int = 8, fraction: float = 0.3,
                      opening_px: int = 3, colour_scale: float = 25.0, colour_min_px: int = 10) -> np.ndarray:
    """Bool ``[T, H, W]``: ``masks [T, H, W]`` (True = moving) voted along the tracks of every pixel through
    up to ``window`` frames each way (``flow_fn(rgb_a, rgb_b)`` between consecutive frames of ``rgb``), then
    snapped to the colour segments of scale ``colour_scale`` (0: not snapped)."""
    if window < 1 or not 0.0 < fraction <= 1.0 or colour_scale < 0:
        raise ValueError(f"window={window}, fraction={fraction}, colour_scale={colour_scale} but expected "
                         "window >= 1, 0 < fraction <= 1 and colour_scale >= 0")
    count, height, width = masks.shape
    flows = _CheckedFlows(rgb, flow_fn)
    ys, xs = np.mgrid[0:height, 0:width].astype(np.float32)
    as_u8 = masks.astype(np.uint8)
    kernel = np.ones((opening_px, opening_px), np.uint8)
    out = np.zeros(masks.shape, bool)
    for i in range(count):
        hits = masks[i].astype(np.float32)
        seen = np.ones((height, width), np.float32)
        for step in (1, -1):
            map_x, map_y = xs.copy(), ys.copy()
            alive = np.ones((height, width), bool)
            j = i
            while abs(j - i) < window and 0 <= j + step < count:
                flow, ok = flows(j, j + step)
                alive &= cv2.remap(ok, map_x, map_y, cv2.INTER_NEAREST, borderValue=0).astype(bool)
                moved = cv2.remap(flow, map_x, map_y, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
                map_x, map_y = map_x + moved[..., 0], map_y + moved[..., 1]
                j += step
                alive &= (map_x >= 0) & (map_x <= width - 1) & (map_y >= 0) & (map_y <= height - 1)
                held = cv2.remap(as_u8[j], map_x, map_y, cv2.INTER_NEAREST, borderValue=0).astype(bool)
                hits += held & alive
                seen += alive
        mask = hits >= fraction * seen
        if opening_px:
            mask = cv2.morphologyEx(mask.astype(np.uint8), cv2.MORPH_OPEN, kernel).astype(bool)
        out[i] = snap_to_colour_segments(mask, rgb[i], colour_scale, colour_min_px) if colour_scale else mask
        flows.release_below(i - window + 1)
    return out
