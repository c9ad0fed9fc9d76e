"""The panorama's Numba kernels against independent references: numpy's
float64 ``arctan2``, OpenCV's convex hull, a plain sort, and the same build
on one thread."""

import math

import cv2
import numba
import numpy as np
import pytest

from pastel_core.panorama import kernels
from pastel_core.panorama.build import build_panorama
from tests.helpers.panorama import panorama_inputs


def test_atan2_is_within_3e7_rad_of_float64_everywhere():
    rng = np.random.default_rng(0)
    y = rng.standard_normal(200_000).astype(np.float32) * rng.choice([1e-3, 1.0, 1e3], 200_000).astype(np.float32)
    x = rng.standard_normal(200_000).astype(np.float32)
    special = np.array([[0, 1], [1, 0], [0, -1], [-1, 0], [1, 1], [-1, -1], [1, -1], [-1, 1], [0, 0],
                        [1e-30, 1], [1, 1e-30], [3, 4], [-0.41421356, 1]], np.float32)
    y, x = np.concatenate([y, special[:, 0]]), np.concatenate([x, special[:, 1]])
    err = np.abs(kernels.atan2(y, x).astype(np.float64) - np.arctan2(y.astype(np.float64), x.astype(np.float64)))
    assert err.max() < 3e-7
    assert kernels.atan2(np.float32([0.0]), np.float32([-1.0]))[0] == pytest.approx(math.pi)  # theta = pi, not -pi


def _random_extremes(rng, num_frames, height, width):
    row_min = np.full((num_frames, height), width, np.int32)
    row_max = np.full((num_frames, height), -1, np.int32)
    for t in range(num_frames):
        rows = rng.choice(height, size=rng.integers(1, height + 1), replace=False)
        a, b = rng.integers(0, width, len(rows)), rng.integers(0, width, len(rows))
        row_min[t, rows], row_max[t, rows] = np.minimum(a, b), np.maximum(a, b)
    return row_min, row_max


@pytest.mark.parametrize("seed", range(3))
def test_row_extreme_hulls_equal_opencv(seed):
    rng = np.random.default_rng(seed)
    height, width = 40, 64
    row_min, row_max = _random_extremes(rng, 50, height, width)
    # Degenerate frames: one point, one row, one column, a diagonal line.
    row_min[0], row_max[0] = width, -1
    row_min[0, 5] = row_max[0, 5] = 7
    row_min[1], row_max[1] = width, -1
    row_min[1, 9], row_max[1, 9] = 3, 30
    row_min[2, :] = row_max[2, :] = 11
    row_min[3] = row_max[3] = np.arange(height)
    hull_uv = np.empty((50, 2 * height, 2), np.int32)
    hull_len = np.empty(50, np.int64)
    kernels.row_extreme_hulls(row_min, row_max, hull_uv, hull_len)
    for t in range(50):
        rows = np.nonzero(row_max[t] >= 0)[0]
        cand = np.concatenate([np.stack([row_min[t, rows], rows], -1), np.stack([row_max[t, rows], rows], -1)])
        ref = {tuple(p) for p in cv2.convexHull(cand.astype(np.int32)).reshape(-1, 2)}
        got = hull_uv[t, :hull_len[t]]
        assert {tuple(p) for p in got} == ref, t
        assert len(got) == len(ref)  # no vertex twice


def test_frame_far_sums_skip_nan_and_negative_depth():
    rng = np.random.default_rng(1)
    height, width = 6, 9
    depth = rng.uniform(0.5, 4.0, (3, height * width)).astype(np.float32)
    depth[0, :4] = np.nan
    depth[1, 10:13] = -2.0
    depth[2, :] = 0.0
    u, v = np.arange(width, dtype=np.float64), np.arange(height, dtype=np.float64)
    sums, kept, valid = kernels.frame_far_sums(depth, u, v, 0.3)
    for t in range(3):
        ok = np.nonzero(depth[t] > 0)[0]
        assert valid[t] == len(ok)
        order = ok[np.argsort(depth[t, ok], kind="stable")][int(0.3 * len(ok)):]
        assert kept[t] == len(order)
        z = depth[t, order].astype(np.float64)
        ref = [np.sum(z * u[order % width]), np.sum(z * v[order // width]), np.sum(z)]
        np.testing.assert_allclose(sums[t], ref, rtol=1e-12)


def test_build_does_not_depend_on_the_thread_count():
    inp = panorama_inputs(num_frames=7)
    before = numba.get_num_threads()
    try:
        outs = []
        for threads in (1, min(2, numba.config.NUMBA_NUM_THREADS)):
            numba.set_num_threads(threads)
            outs.append(build_panorama(inp, 64, 32, 0.3, math.radians(60), chunk_points=400))
    finally:
        numba.set_num_threads(before)
    a, b = outs
    np.testing.assert_array_equal(a.rgb, b.rgb)
    np.testing.assert_array_equal(a.distance_m, b.distance_m)
    np.testing.assert_array_equal(a.frame_count, b.frame_count)
    np.testing.assert_array_equal(a.hull_uv, b.hull_uv)
    np.testing.assert_array_equal(a.hull_offsets, b.hull_offsets)
