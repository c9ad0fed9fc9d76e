"""Dynamic masks pooled along flow tracks, on a square that slides over a static background with exact flow."""

import numpy as np
import pytest

from pastel_core.estimate.accuracy import iou
from pastel_core.estimate.mask_tracks import pool_along_tracks, snap_to_colour_segments

T, SIZE, SIDE, SPEED = 12, 48, 10, 2  # frames, image side, square side, px per frame to the right


def _square(t: int) -> np.ndarray:
    mask = np.zeros((SIZE, SIZE), bool)
    mask[19:19 + SIDE, 4 + SPEED * t:4 + SPEED * t + SIDE] = True
    return mask


def _frames() -> np.ndarray:
    """A light square on a dark background; frame t carries its index in pixel (0, 0), which the exact flow
    below reads."""
    rgb = np.full((T, SIZE, SIZE, 3), 40, np.uint8)
    for t in range(T):
        rgb[t][_square(t)] = (200, 180, 60)
    rgb[:, 0, 0, 0] = np.arange(T)
    return rgb


def _exact_flow(calls: list) -> callable:
    def flow(rgb_a: np.ndarray, rgb_b: np.ndarray) -> np.ndarray:
        a, b = int(rgb_a[0, 0, 0]), int(rgb_b[0, 0, 0])
        calls.append((a, b))
        out = np.zeros((SIZE, SIZE, 2), np.float32)
        out[_square(a), 0] = SPEED * (b - a)  # the square moves, the background stays
        return out
    return flow


def _missed() -> tuple[np.ndarray, np.ndarray]:
    truth = np.stack([_square(t) for t in range(T)])
    masks = truth.copy()
    masks[3:6] = False  # three frames in a row where the per-frame test saw nothing
    masks[8, 2:6, 30:34] = True  # and a false detection on the background
    return truth, masks


def test_frames_that_missed_the_moving_square_get_it_from_their_tracks():
    truth, masks = _missed()
    calls = []
    pooled = pool_along_tracks(masks, _frames(), _exact_flow(calls), window=8, fraction=0.3)
    for t in range(T):
        assert iou(pooled[t], truth[t]) > 0.9, t
    assert not pooled[8, 2:6, 30:34].any()  # a speck no other frame confirms
    assert set(calls) == {(t, t + s) for t in range(T) for s in (1, -1) if 0 <= t + s < T}
    assert len(calls) == 2 * (T - 1)  # each consecutive flow once, for the tracks and the checks alike


def test_the_window_bounds_how_far_evidence_travels():
    """With one frame each way, frame 4 sees only frames 3 and 5, which missed the square too; frame 3 has
    frame 2 (1 of 3 >= 0.3)."""
    truth, masks = _missed()
    pooled = pool_along_tracks(masks, _frames(), _exact_flow([]), window=1, fraction=0.3)
    assert not pooled[4].any()
    assert iou(pooled[3], truth[3]) > 0.9 and iou(pooled[5], truth[5]) > 0.9


def test_a_track_ends_where_its_flow_fails_the_forward_backward_check():
    """Background pixels that the square covers one frame later fail the check: they are followed no further,
    so the square's label is not carried onto the background it passes over."""
    truth = np.stack([_square(t) for t in range(T)])
    pooled = pool_along_tracks(truth, _frames(), _exact_flow([]), window=8, fraction=0.1, opening_px=0,
                               colour_scale=0.0)
    np.testing.assert_array_equal(pooled, truth)


def test_bad_parameters_are_refused():
    _, masks = _missed()
    for window, fraction, scale in ((0, 0.3, 25.0), (8, 0.0, 25.0), (8, 1.5, 25.0), (8, 0.3, -1.0)):
        with pytest.raises(ValueError, match="expected window >= 1, 0 < fraction <= 1 and colour_scale >= 0"):
            pool_along_tracks(masks, _frames(), _exact_flow([]), window=window, fraction=fraction,
                              colour_scale=scale)


def test_a_mask_snaps_to_the_colour_edges_of_its_frame():
    """A mask one pixel too wide on the left and one too narrow on the right snaps back onto the square."""
    rgb, square = _frames()[5], _square(5)
    shifted = np.roll(square, -1, axis=1)
    assert iou(shifted, square) < 0.85
    np.testing.assert_array_equal(snap_to_colour_segments(shifted, rgb), square)
    thin = square.copy()
    thin &= np.roll(square, 6, axis=1)  # 4 of its 10 columns: less than half, the segment stays static
    assert not snap_to_colour_segments(thin, rgb).any()
