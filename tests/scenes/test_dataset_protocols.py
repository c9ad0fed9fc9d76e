"""Every dataset's evaluation split and protocol: Kubric-4D's covisibility from the multi-view depth (an
analytic case, and the generator's own masks as the reference), the Nvidia rig camera of NSFF scenes, and
the protocol each dataset gets by default."""

import json
import shutil

import numpy as np
import pytest
import torch

from pastel_core.artifacts.models import SceneKind
from pastel_core.errors import SceneError
from pastel_core.evaluate.holdout import resolve_protocol
from pastel_core.fileio import kubric as kub
from pastel_core.fileio.images import write_png
from pastel_core.fileio.store import ArtifactStore, StoreSpec
from pastel_core.geometry.camera import intrinsics_matrix
from pastel_core.scenes.dycheck import load_dycheck
from pastel_core.scenes.kubric import KubricConfig
from pastel_core.scenes.kubric_covisibility import KubricCovisibility
from pastel_core.scenes.source import describe_scene
from pastel_core.scenes.stage import IngestConfig, ingest_stage
from pastel_core.synth import export


@pytest.fixture(scope="module")
def exported(tiny_scene, tmp_path_factory):
    out = tmp_path_factory.mktemp("protocol-layouts")
    return {"kubric4d": export.export_kubric(tiny_scene, out / "scn00003"),
            "nsff": export.export_nsff(tiny_scene, out / "nsff")}


def _ingest(path, tmp_path, factor=2, **cfg):
    store = ArtifactStore(StoreSpec(root=tmp_path / "store"))
    return ingest_stage(describe_scene(path), IngestConfig(factor=factor, require_depth=False, **cfg), store), store


def _moving_square(num_frames=12, step_m=0.25):
    """A static camera at the origin looking down +z at a wall 5 m away, and a 0.4 m square 4 m away that
    moves ``step_m`` along x per frame (4 px: whole pixels, so that no pixel of the square straddles its edge
    at another time): the training depth maps, the square's poses and the camera."""
    width, height, f = 96, 48, 64.0
    K = intrinsics_matrix(f, f, (width - 1) / 2, (height - 1) / 2).double()
    us = np.arange(width)
    depth, poses = [], []
    for s in range(num_frames):
        x = (s - num_frames / 2) * step_m
        frame = np.full((height, width), 5.0, np.float32)
        u_lo, u_hi = f * (x - 0.2) / 4 + K[0, 2].item(), f * (x + 0.2) / 4 + K[0, 2].item()
        v_lo, v_hi = -f * 0.2 / 4 + K[1, 2].item(), f * 0.2 / 4 + K[1, 2].item()
        cols = (us >= u_lo) & (us <= u_hi)
        frame[int(np.ceil(v_lo)):int(np.floor(v_hi)) + 1, cols] = 4.0
        depth.append(frame)
        pose = torch.eye(4, dtype=torch.float64)
        pose[:3, 3] = torch.tensor([x, 0.0, 4.0])
        poses.append(pose)
    return torch.from_numpy(np.stack(depth)), torch.stack(poses)[:, None], K


def test_a_moving_object_is_seen_where_it_has_moved_to():
    """The square's pixels at time t are seen by every training frame once they move with the square, and by
    almost none if they are taken to stay where they were; the wall the square never covers is seen by all."""
    depth, poses, K = _moving_square()
    num = depth.shape[0]
    cams = torch.eye(4, dtype=torch.float64).expand(num, 4, 4)
    t = 3
    ids = torch.from_numpy((depth[t].numpy() == 4.0).astype(np.int64))
    moving = KubricCovisibility(cams, K, depth, list(range(num)), poses).counts(torch.eye(4), K, depth[t], ids, t)
    frozen = KubricCovisibility(cams, K, depth, list(range(num)), poses[t:t + 1].expand(num, 1, 4, 4))
    still = frozen.counts(torch.eye(4), K, depth[t], ids, t)
    on_square = ids.bool()
    assert on_square.sum() > 10
    assert (moving[on_square] == num).all()
    assert still[on_square].float().mean() <= 2  # the square is there at time t, and a frame or so either side
    never_covered = (depth != 5.0).sum(0) == 0
    assert (moving[never_covered] == num).all()
    covisible = KubricCovisibility(cams, K, depth, list(range(num)), poses).covisible(torch.eye(4), K, depth[t],
                                                                                       ids, t)
    assert covisible[on_square.numpy()].all()
    # The background's counts, kept from the first time, are those a fresh count of another time gives.
    ids_later = torch.from_numpy((depth[8].numpy() == 4.0).astype(np.int64))
    reused = KubricCovisibility(cams, K, depth, list(range(num)), poses)
    reused.counts(torch.eye(4), K, depth[t], ids, t)
    fresh = KubricCovisibility(cams, K, depth, list(range(num)), poses)
    assert torch.equal(reused.counts(torch.eye(4), K, depth[8], ids_later, 8),
                       fresh.counts(torch.eye(4), K, depth[8], ids_later, 8))


def test_kubric_covisibility_matches_the_generators_masks(exported, tiny_scene, tmp_path):
    """Computed from the exported depth, segmentation and object poses, the masks agree with the ones the
    generator computed from the analytic scene (at 2x, as DyCheck's are)."""
    scene, store = _ingest(exported["kubric4d"], tmp_path, kubric=KubricConfig(eval_time_step=1))
    val = scene.splits["val"]
    assert val.covisible is not None and (val.width, val.height) == (32, 24)
    ours = store.get_array(val.covisible)
    truth = load_dycheck(describe_scene(tiny_scene), 2, ("train", "val", "beyond"))
    reference = {(c, t): split.covisible(i) for split in (truth.splits["val"], truth.splits["beyond"])
                 for i, (c, t) in enumerate(zip(split.camera_ids, split.time_ids, strict=True))}
    cameras = sorted({c for c, _ in reference})
    views = sorted(set(val.camera_ids))  # the exporter numbers the evaluation cameras in order, skipping 4
    want = np.stack([reference[(cameras[views.index(c)], t)] for c, t in zip(val.camera_ids, val.time_ids,
                                                                              strict=True)])
    agree = (ours == want).mean(axis=(1, 2))
    assert agree.mean() >= 0.95 and agree.min() >= 0.9, agree
    assert abs(ours.mean() - want.mean()) < 0.03


def test_kubric_without_object_poses_has_no_covisibility(exported, tmp_path):
    root = shutil.copytree(exported["kubric4d"], tmp_path / "copy" / exported["kubric4d"].name)
    for view in kub.view_ids(root):
        path = kub.view_json_path(root, view)
        meta = json.loads(path.read_text())
        meta.pop("instances")
        path.write_text(json.dumps(meta))
    scene, _ = _ingest(root, tmp_path)
    assert scene.splits["val"].covisible is None and scene.splits["val"].rgb is not None


def test_an_object_id_without_a_pose_names_the_file(exported, tmp_path):
    root = shutil.copytree(exported["kubric4d"], tmp_path / "copy" / exported["kubric4d"].name)
    view = next(v for v in kub.view_ids(root) if v != 4)
    t = kub.frame_times(root, view)[0]
    write_png(kub.segmentation_path(root, view, t), np.full((48, 64), 99, np.uint8))
    with pytest.raises(SceneError, match="segmentation id 99") as err:
        _ingest(root, tmp_path, kubric=KubricConfig(eval_views=(view,)))
    assert str(kub.segmentation_path(root, view, t)) in str(err.value)


def test_nsff_scores_the_first_rig_camera_at_every_time(exported, tmp_path):
    scene, store = _ingest(exported["nsff"], tmp_path, factor=1)
    train, val = scene.splits["train"], scene.splits["val"]
    assert val.time_ids == train.time_ids and set(val.camera_ids) == {1}
    cams = store.get_array(val.cam_from_world)
    np.testing.assert_array_equal(cams, np.repeat(store.get_array(train.cam_from_world)[:1], len(cams), 0))
    # At time 0 rig camera 1 is the training frame itself; later the objects have moved.
    rgb, train_rgb = store.get_array(val.rgb), store.get_array(train.rgb)
    np.testing.assert_array_equal(rgb[0], train_rgb[0])
    assert np.abs(rgb[-1].astype(int) - train_rgb[0].astype(int)).max() > 50
    assert resolve_protocol("auto", scene) == "nvidia"


def test_nsff_without_multiview_images_is_scored_on_held_out_frames(exported, tmp_path):
    root = shutil.copytree(exported["nsff"], tmp_path / "plain")
    shutil.rmtree(root / "mv_images")
    scene, _ = _ingest(root, tmp_path, factor=1)
    assert set(scene.splits) == {"train"} and resolve_protocol("auto", scene) == "holdout"


def test_each_dataset_gets_its_own_protocol(exported, tiny_ingested, tmp_path):
    scene, _ = _ingest(exported["kubric4d"], tmp_path)
    assert scene.source.kind is SceneKind.KUBRIC4D and resolve_protocol("auto", scene) == "kubric4d"
    assert resolve_protocol("auto", tiny_ingested[0]) == "dycheck"
    assert resolve_protocol("som", scene) == "som"


@pytest.mark.parametrize("layout", ["kubric4d", "nsff"])
def test_another_methods_predictions_are_scored_under_the_datasets_protocol(exported, layout, tmp_path):
    """``pastel eval``'s path on each layout: noise of +-8 levels scores the PSNR it implies, full-image and
    (Kubric-4D) over the covisible pixels."""
    from pastel_core.evaluate.folder import evaluate_folder
    from pastel_core.evaluate.stage import EvaluateConfig

    scene, store = _ingest(exported[layout], tmp_path, factor=1)
    val = scene.splits["val"]
    rng = np.random.default_rng(0)
    truth = store.get_array(val.rgb).astype(int)
    noisy = np.clip(truth + rng.integers(-8, 9, size=truth.shape), 0, 255).astype(np.uint8)
    preds = tmp_path / "preds"
    for item, image in zip(val.item_ids, noisy, strict=True):
        write_png(preds / f"{item}.png", image)
    result = evaluate_folder(preds, scene, "val", EvaluateConfig(), store)
    clipped = ((noisy.astype(int) - truth) ** 2).mean()  # clipping at 0 and 255 lowers (17^2 - 1) / 12 = 24
    expected = 10 * np.log10(255**2 / clipped)
    assert result["protocol"] == {"kubric4d": "kubric4d", "nsff": "nvidia"}[layout]
    assert result["mean"]["psnr"] == pytest.approx(expected, abs=0.3)
    if layout == "kubric4d":
        assert result["mean"]["mpsnr"] == pytest.approx(expected, abs=0.5)
    else:
        assert "mpsnr" not in result["mean"]
