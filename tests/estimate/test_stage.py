"""The estimate stage completes what a scene lacks, and only that."""

import numpy as np
import pytest

from pastel_core.errors import StageError
from pastel_core.estimate.accuracy import depth_abs_rel, iou, trajectory_error
from pastel_core.estimate.flow import DisFlow
from pastel_core.estimate.focal import FocalCheckConfig
from pastel_core.estimate.masks import dynamic_masks
from pastel_core.estimate.stage import EstimateConfig, estimate_stage
from pastel_core.evaluate.holdout import HoldoutConfig, rejoin_holdout
from pastel_core.fileio.store import ArtifactStore, StoreSpec
from pastel_core.scenes.casual import CasualConfig
from pastel_core.scenes.source import describe_scene
from pastel_core.scenes.stage import IngestConfig, ingest_stage
from pastel_core.synth import export


def _ingest(path, tmp_path, factor=1):
    store = ArtifactStore(StoreSpec(root=tmp_path / "store"))
    return ingest_stage(describe_scene(path), IngestConfig(factor=factor, require_depth=False), store), store


def test_a_complete_scene_comes_out_unchanged(tiny_ingested):
    scene, store = tiny_ingested
    assert estimate_stage(scene, EstimateConfig(), HoldoutConfig(), store) is scene
    assert (scene.poses_method, scene.registered_fraction, scene.camera_check) == ("dataset", None, None)


def test_flow_masks_replace_the_datasets_when_asked(tiny_ingested):
    scene, store = tiny_ingested
    out = estimate_stage(scene, EstimateConfig(dynamic_mask="flow"), HoldoutConfig(), store)
    assert out.estimated == {"dynamic_mask": "flow-dis"}
    train = out.splits["train"]
    assert train.dynamic_mask != scene.splits["train"].dynamic_mask
    masks = store.get_array(train.dynamic_mask)
    assert masks.dtype == bool and masks.shape == (train.num_frames, train.height, train.width)
    assert out.stats.dynamic_fraction == pytest.approx(float(masks.mean()))
    assert out.splits["val"] == scene.splits["val"]  # evaluation splits are never touched


@pytest.mark.e2e  # SfM of 48 frames: 30 s
def test_colmap_poses_are_scaled_to_the_datasets_metric_depth(demo_train, tmp_path):
    kubric = export.export_kubric(demo_train["root"], tmp_path / "scn00001")
    scene, store = _ingest(kubric, tmp_path)
    out = estimate_stage(scene, EstimateConfig(poses="colmap"), HoldoutConfig(), store)
    assert out.metric_scale and "scaled" in out.estimated["poses"] and "colmap (48/48 registered" in out.estimated[
        "poses"]
    err = trajectory_error(store.get_array(out.splits["train"].cam_from_world), demo_train["cam_from_world"])
    assert err.ate_fraction < 0.03 and err.scale == pytest.approx(1.0, abs=0.12)


@pytest.fixture(scope="module")
def estimated_video(demo_train, tmp_path_factory):
    """The demo scene's first 16 frames as a plain image sequence, everything estimated, frames 4 and 12 held
    out as the holdout protocol does (once per module: 30-35 s on 2 cores, so its tests are in the long tier).
    One round of cameras, depth and masks; the test of the second round runs the default two and compares."""
    tmp_path = tmp_path_factory.mktemp("video")
    images = export.export_images(demo_train["root"], tmp_path / "frames")
    store = ArtifactStore(StoreSpec(root=tmp_path / "store"))
    scene = ingest_stage(describe_scene(images), IngestConfig(casual=CasualConfig(max_frames=16)), store)
    return scene, estimate_stage(scene, EstimateConfig(mask_rounds=1), HoldoutConfig(every=8), store), store


@pytest.mark.e2e  # reads estimated_video (SfM, depth and masks of a 16-frame clip)
def test_a_video_gets_poses_depth_and_masks(estimated_video, demo_train):
    scene, out, store = estimated_video
    with pytest.raises(StageError, match="poses='dataset' but the dataset has no camera poses"):
        estimate_stage(scene, EstimateConfig(poses="dataset"), HoldoutConfig(), store)
    assert set(out.estimated) == {"poses", "intrinsics", "depth", "dynamic_mask"} and not out.metric_scale
    assert out.estimated["poses"].startswith("colmap (16/16 registered")  # the held-out frames too
    assert scene.poses_method is None and (out.poses_method, out.registered_fraction) == ("colmap", 1.0)
    check = out.camera_check  # measured over every input frame, the held-out ones too: 0.15 px
    assert check.trusted and len(check.residual_px) == 16 and check.median_px < 0.5
    assert out.estimated["dynamic_mask"] == "flow-dis, along tracks"  # from estimated depth: pooled
    # With SfM's features on the moving objects (one round) the self-calibrated focal length is 15-24% too long,
    # and which way the check goes depends on the CPU's SIFT: 174.8 px with the halves 10.6% apart (not
    # confirmed) on one machine, 189.2 px with them 3.1% apart (confident) on another (docs/inputs.md). The
    # verdict, whichever it is, is the one the manifest names.
    focal = out.focal_check
    assert focal.used == "self-calibrated" and focal.plausible and focal.spread is not None
    verdict = "confident" if focal.confident else "not confirmed"
    assert out.estimated["intrinsics"] == f"colmap ({verdict}: {focal.reason})"
    names = scene.splits["train"].item_ids
    held = out.splits["holdout"]
    assert held.item_ids == (names[4], names[12]) and held.time_ids == (4, 12)
    assert out.splits["train"].item_ids == tuple(n for i, n in enumerate(names) if i not in (4, 12))
    assert (out.stats.num_train, out.stats.num_holdout) == (14, 2)
    train = rejoin_holdout(out, store)  # every input frame again, in time order
    assert train.item_ids == names
    for key in ("rgb", "cam_from_world", "dynamic_mask"):
        whole, part = store.get_array(getattr(train, key)), store.get_array(getattr(held, key))
        np.testing.assert_array_equal(whole[[4, 12]], part)
    poses = store.get_array(train.cam_from_world)
    err = trajectory_error(poses, demo_train["cam_from_world"][:16])
    assert err.ate_fraction < 0.02, err
    depth, truth = store.get_array(train.depth_m), demo_train["depth"][:16]
    static = ~demo_train["mask"][:16]
    ok = static & (truth > 0)
    scale = float(np.median(truth[ok] / depth[ok]))  # median scaling: the estimate's unit is arbitrary
    assert depth_abs_rel(depth, truth, static, scale=scale) < 0.2  # 12.7% after one round, 4.7% after two
    masks = store.get_array(train.dynamic_mask)
    assert masks.shape == (16, 120, 160) and masks.mean() < 0.2  # the IoU: test_fully_estimated_masks_find_...


@pytest.mark.e2e  # reads estimated_video (SfM, depth and masks of a 16-frame clip)
def test_fully_estimated_masks_tolerate_the_estimated_depth(estimated_video, demo_train):
    """The plane sweep's depth explains much of a moving object's motion as parallax, and its edges do not
    follow the objects: the residual to the one rigid flow, pooled over its depth segments, finds almost
    none of them, where the stage's depth tolerance and closing find them at a high precision."""
    _, out, store = estimated_video
    train, truth = rejoin_holdout(out, store), demo_train["mask"][:16]
    masks = store.get_array(train.dynamic_mask)
    args = (store.get_array(train.rgb), store.get_array(train.depth_m), store.get_array(train.intrinsics),
            store.get_array(train.cam_from_world), DisFlow())
    rigid_only = dynamic_masks(*args, depth_tolerance=0.0, segment_fraction=0.3)
    assert iou(masks, truth) > max(2 * iou(rigid_only, truth), iou(rigid_only, truth) + 0.2)
    assert (masks & truth).sum() > 0.8 * masks.sum()  # precision: the static room stays static


@pytest.mark.e2e  # reads estimated_video
def test_fully_estimated_masks_find_the_moving_object(estimated_video, demo_train):
    """The target for the fully estimated chain: mask IoU >= 0.6 against the ground truth on a 16-frame clip.
    Per frame the masks miss about half the moving pixels (motion along the epipolar lines is explained away
    by the plane sweep's depth); pooled along the flow's tracks and snapped to colour segments they find most
    of them (docs/inputs.md)."""
    _, out, store = estimated_video
    train, truth = rejoin_holdout(out, store), demo_train["mask"][:16]
    masks = store.get_array(train.dynamic_mask)
    assert iou(masks, truth) >= 0.6
    cfg = EstimateConfig()
    per_frame = dynamic_masks(store.get_array(train.rgb), store.get_array(train.depth_m),
                              store.get_array(train.intrinsics), store.get_array(train.cam_from_world), DisFlow(),
                              depth_tolerance=cfg.mask_estimated_depth_tolerance, segment_fraction=0.0)
    assert iou(masks, truth) > iou(per_frame, truth) + 0.1  # what the tracks add


def test_dataset_masks_required_but_absent(demo_train, tmp_path):
    nsff = export.export_nsff(demo_train["root"], tmp_path / "nsff")
    scene, store = _ingest(nsff, tmp_path)
    assert scene.splits["train"].dynamic_mask is not None
    no_masks = scene.model_copy(update={"splits": {"train": scene.splits["train"].model_copy(
        update={"dynamic_mask": None})}})
    with pytest.raises(StageError, match="dynamic_mask='dataset' but the dataset has none"):
        estimate_stage(no_masks, EstimateConfig(dynamic_mask="dataset", poses="dataset"), HoldoutConfig(), store)


@pytest.mark.e2e  # a second estimate of the 16-frame clip, with the default two rounds: 45 s
def test_a_second_round_with_sfm_features_off_the_moving_regions_improves_the_cameras(estimated_video, demo_train):
    """SfM's features on the moving objects bias the cameras; the second round keeps them off the first
    round's masks (docs/inputs.md: ATE 0.99% -> 0.33% of the path, focal error 15% -> 3.5%)."""
    scene, once, store = estimated_video
    twice = estimate_stage(scene, EstimateConfig(), HoldoutConfig(every=8), store)
    assert twice.estimated["dynamic_mask"] == "flow-dis, along tracks (2 rounds with SfM)"
    assert twice.estimated["poses"].endswith("SfM features off the moving regions of round 1")
    truth = demo_train["cam_from_world"][:16]
    errors = {}
    for label, out in (("once", once), ("twice", twice)):
        train = rejoin_holdout(out, store)
        errors[label] = (trajectory_error(store.get_array(train.cam_from_world), truth).ate_fraction,
                         abs(float(store.get_array(train.intrinsics)[0, 0, 0]) - 152.0))
    assert errors["twice"][0] < 0.8 * errors["once"][0] and errors["twice"][1] < errors["once"][1], errors


@pytest.mark.e2e  # two SfM runs of a 16-frame clip: 30 s
def test_a_degenerate_focal_length_fails_loudly_or_falls_back_to_the_given_field_of_view(demo_train, tmp_path):
    """A self-calibration outside the plausible field of view (here: a plausible range the true 55.5 degrees
    misses) is an error naming the fix; with ingest.casual.fov_deg the cameras use it instead."""
    images = export.export_images(demo_train["root"], tmp_path / "frames")
    cfg = EstimateConfig(focal_check=FocalCheckConfig(min_fov_deg=80.0), mask_rounds=1)  # the focal is round 1's
    store = ArtifactStore(StoreSpec(root=tmp_path / "store"))
    scene = ingest_stage(describe_scene(images), IngestConfig(casual=CasualConfig(max_frames=16)), store)
    with pytest.raises(StageError, match=r"cannot be trusted: field of view .* outside the plausible 80 to 120 deg.*"
                                         r"ingest.casual.fov_deg"):
        estimate_stage(scene, cfg, HoldoutConfig(), store)
    hinted = ingest_stage(describe_scene(images), IngestConfig(casual=CasualConfig(max_frames=16, fov_deg=55.5)),
                          store)
    assert hinted.fov_hint_deg == 55.5
    out = estimate_stage(hinted, cfg, HoldoutConfig(), store)
    assert out.focal_check.used == "ingest.casual.fov_deg = 55.5 deg" and not out.focal_check.plausible
    K = store.get_array(out.splits["train"].intrinsics)
    assert K[0, 0, 0] == pytest.approx(152.0, rel=0.002) and K[0, 0, 2] == pytest.approx(79.5)  # true f: 152.0
    assert out.estimated["intrinsics"].startswith("ingest.casual.fov_deg = 55.5 (self-calibration: field of view")
    err = trajectory_error(store.get_array(out.splits["train"].cam_from_world), demo_train["cam_from_world"][:16])
    assert err.ate_fraction < 0.02, err
