"""The benchmarks run and report what they claim (on tiny inputs; the real
runs are ``pastel bench ...``)."""

import numpy as np
import pytest

from bench.coverage import scene_coverage
from bench.panorama import bench_panorama
from bench.prior import bench_prior
from bench.raster import bench_raster
from bench.synth import bench_synth
from bench.warp import bench_warp
from tests.synth.scene_files import load_depth, split_names


def test_bench_synth_reports_each_preset():
    out = bench_synth(["tiny"])
    (row,) = out["results"]
    assert row["preset"] == "tiny" and row["frames"] > 0 and row["seconds_wall"] > 0
    assert row["meets_target"] is None  # tiny has no target


@pytest.mark.e2e  # a whole benchmark, its build and its kernels timed: 6-20 s on 2 cores
def test_bench_panorama_on_the_tiny_scene(tiny_scene):
    out = bench_panorama(tiny_scene, repeats=1)
    depth = np.stack([load_depth(tiny_scene, 1, item) for item in split_names(tiny_scene, "train")])
    assert out["points"] == int((depth > 0).sum())  # every valid training pixel at 1x, counted from the files
    # the build does the kernels' work and more, so it cannot be faster than them
    assert out["build_seconds"] > out["kernel_seconds"] > 0 and out["ratio"] > 1
    assert 0 < out["rss_before_build_gib"] <= out["peak_rss_gib"] < 4
    assert set(out["meets"]) == {"ratio", "peak_memory", "planning"}


@pytest.mark.e2e  # a whole benchmark: the splatting of a trajectory and its kernels timed, 19 s on 2 cores
def test_bench_warp_on_the_tiny_scene(tiny_scene):
    out = bench_warp(tiny_scene, max_trajectories=1)
    assert out["views"] == 49 and out["points_splatted"] > 0
    assert out["splat_seconds"] > out["kernel_seconds"] > 0 and out["ratio"] > 1  # splatting includes the kernels
    assert out["static_cloud_points"] <= out["static_pixels"]


def test_bench_prior_on_the_tiny_scene(tiny_scene):
    out = bench_prior([tiny_scene])
    (row,) = out["scenes"]
    assert row["frames"] > 0 and 0 < row["invisible_fraction"] < 1
    for name in ("inpaint", "panorama"):
        assert 0 < row[name]["psnr_invisible"] < 60
        # visible pixels are warped from the frames themselves, far closer than any fill: scoring them raises PSNR
        assert row[name]["psnr_full"] > row[name]["psnr_invisible"], row


@pytest.mark.e2e  # the machine's sgemm reference and every backend, compiled and timed: 8-55 s on 2 cores
def test_bench_raster_on_a_small_case():
    out = bench_raster(cases=[(32, 24, 200)], repeats=1, peak_memory=False)
    (row,) = out["rows"]
    assert row["torch_seconds"] > 0 and row["evals"] > 0 and row["speedup_vs_dense"] > 0
    assert row["fused_seconds"] == row["fused_forward_seconds"] + row["fused_backward_seconds"] > 0
    assert 0 < row["fraction_of_flop_bound"] < 1 and out["machine"]["sgemm_flop_per_second"] > 1e9
    assert out["targets_met"] == {}  # targets are judged on their own cases only


@pytest.mark.e2e  # SfM, depth and masks of the tiny scene, each against the truth: 8 s on 2 cores
def test_bench_estimate_on_the_tiny_scene(tiny_scene):
    from bench.estimate import bench_estimate

    out = bench_estimate(tiny_scene)
    assert out["frames"] == 12 and 0 <= out["masks"]["iou_true_poses"] <= 1
    assert out["poses"]["registered"] >= 8 and out["poses"]["ate_fraction"] >= 0  # 64x48 upsampled x8 for SIFT
    # 12 frames are matched exhaustively and all mapped: no keyframes
    assert out["poses"]["by_pnp"] == 0 and out["poses"]["mapped"] == out["poses"]["registered"]
    keyed = out["poses_keyframes"]  # the same frames from keyframes (at 64x48 few matches: most are keyframes)
    assert keyed["mapped"] + keyed["by_pnp"] == keyed["registered"] >= 8 and keyed["ate_fraction"] >= 0
    assert out["depth"]["abs_rel_static"] >= 0 and set(out["meets"]) == {"ate", "depth", "mask_iou"}
    assert 0 <= out["masks"]["iou_estimated_per_frame"] <= 1 and 0 <= out["masks"]["iou_estimated_tracks"] <= 1


def test_the_planner_adds_more_coverage_than_both_baselines_on_the_tiny_scene(tiny_scene, tmp_path):
    """The planner's claim on the test scene (``pastel bench coverage`` measures it on the demo scenes too)."""
    row = scene_coverage(tiny_scene, tmp_path / "store")
    new = row["new_fraction"]
    assert set(new) == {"panorama", "linear", "cartesian-topk"}
    assert all(0 < v <= 1 - row["observed_fraction"] + 1e-9 for v in new.values())
    assert row["panorama_wins"] and row["panorama_margin"] > 0, new
