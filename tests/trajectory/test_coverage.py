import numpy as np
import pytest
import torch

from pastel_core.geometry.camera import intrinsics_matrix
from pastel_core.geometry.se3 import look_at, se3_inverse
from pastel_core.panorama.frame import pano_from_world
from pastel_core.trajectory.coverage import coverage_proxy, coverage_report, seen_by_cameras

F64 = torch.float64
UP = torch.tensor([0.0, 0.0, 1.0], dtype=F64)


def _proxy(observed_cols):
    """A 2 m sphere around the origin; the panorama columns in ``observed_cols`` observed."""
    W = H = 64
    dist = np.zeros((H, W), np.float32)
    count = np.zeros((H, W), np.uint16)
    dist[:, observed_cols] = 2.0
    count[:, observed_cols] = 1
    pano_T = pano_from_world(torch.zeros(3, dtype=F64), UP, torch.tensor([1.0, 0.0, 0.0], dtype=F64))
    return coverage_proxy(dist, count, se3_inverse(pano_T), 2.0, 32)


def test_a_camera_at_the_centre_sees_its_frustum_of_the_sphere():
    proxy = _proxy(slice(0, 0))
    K = intrinsics_matrix(16.0, 16.0, 15.5, 15.5)  # 90 deg field of view on 32 x 32
    cam = look_at(torch.zeros(3, dtype=F64), torch.tensor([1.0, 0.0, 0.0], dtype=F64), UP)[None]
    seen = seen_by_cameras(proxy, cam, K, 32, 32)
    report = coverage_report(proxy, [seen])
    # a 90 x 90 deg frustum covers 4 pi / 6 of the sphere
    assert report.new_fraction == pytest.approx(1 / 6, abs=0.02)
    assert report.observed_fraction == 0.0 and report.redundancy == pytest.approx(1.0)


def test_observed_regions_are_not_new_and_overlap_is_measured():
    proxy = _proxy(slice(28, 36))  # a band around theta = 0 is observed
    K = intrinsics_matrix(16.0, 16.0, 15.5, 15.5)
    ahead = look_at(torch.zeros(3, dtype=F64), torch.tensor([1.0, 0.0, 0.0], dtype=F64), UP)[None]
    behind = look_at(torch.zeros(3, dtype=F64), torch.tensor([-1.0, 0.0, 0.0], dtype=F64), UP)[None]
    s_ahead, s_behind = seen_by_cameras(proxy, ahead, K, 32, 32), seen_by_cameras(proxy, behind, K, 32, 32)
    both = coverage_report(proxy, [s_ahead, s_behind])
    assert both.per_trajectory_new_fraction[0] < both.per_trajectory_new_fraction[1]  # ahead is partly observed
    assert both.mean_pairwise_iou == 0.0 and both.redundancy == pytest.approx(1.0)
    same = coverage_report(proxy, [s_behind, s_behind])
    assert same.mean_pairwise_iou == pytest.approx(1.0) and same.redundancy == pytest.approx(2.0)


def test_occluded_points_are_not_seen():
    proxy = _proxy(slice(0, 0))
    K = intrinsics_matrix(16.0, 16.0, 15.5, 15.5)
    outside = look_at(torch.tensor([-5.0, 0.0, 0.0], dtype=F64), torch.zeros(3, dtype=F64), UP)[None]
    seen = seen_by_cameras(proxy, outside, K, 32, 32)
    x = proxy.points_in_world[seen][:, 0]
    # Without the occlusion test both hemispheres would be "seen" about equally; sampling gaps at the
    # limb let a few far-side points through.
    assert (x > 0).sum() < 0.25 * (x < 0).sum()


def test_one_pixel_gaps_count_as_observed_at_their_neighbours_distance():
    """Closing of the observed mask on a 32 x 16 proxy (the fine panorama at the same size): a hole inside an
    observed block and a column gap across the longitude seam are filled; a wide unobserved band is not."""
    W, H = 32, 16
    dist = np.zeros((H, W), np.float32)
    dist[4:12, 8:16] = 3.0
    dist[7, 11] = 0.0  # a hole of one pixel
    dist[4:12, 29:32] = 4.0
    dist[4:12, 1:3] = 4.0  # column 0 is a gap across the seam
    count = (dist > 0).astype(np.uint16)
    pano_T = pano_from_world(torch.zeros(3, dtype=F64), UP, torch.tensor([1.0, 0.0, 0.0], dtype=F64))
    proxy = coverage_proxy(dist, count, se3_inverse(pano_T), 2.0, W)
    observed = proxy.observed.reshape(H, W)
    radius = proxy.points_in_world.norm(dim=-1).reshape(H, W)
    assert observed[7, 11] and float(radius[7, 11]) == pytest.approx(3.0)
    assert observed[4:12, 0].all() and torch.allclose(radius[4:12, 0], torch.tensor(4.0, dtype=F64))
    assert not observed[:, 17:28].any() and torch.allclose(radius[:, 17:28], torch.tensor(2.0, dtype=F64))
    assert not observed[:4].any() and not observed[12:].any()  # closing never grows a region
    assert int(observed.sum()) == 8 * 8 + 8 * 6
