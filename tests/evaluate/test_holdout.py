"""The held-out-frame protocol: which frames are held out, that no stage that learns from frames reads
them, and that they are scored against the input frames they were cut from."""

import numpy as np
import pytest

from pastel_core.artifacts.models import SplitArtifact
from pastel_core.errors import StageError
from pastel_core.evaluate.holdout import (
    holdout_config,
    holdout_indices,
    rejoin_holdout,
    resolve_protocol,
    split_holdout,
)
from pastel_core.evaluate.metrics import psnr
from pastel_core.evaluate.stage import EvaluateConfig, evaluate_stage
from pastel_core.expand.stage import ExpandConfig, expand_stage
from pastel_core.fileio.store import ArtifactStore, StoreSpec
from pastel_core.panorama.stage import PanoramaConfig, panorama_stage
from pastel_core.prior.stage import PriorConfig, prior_stage
from pastel_core.scenes.source import describe_scene
from pastel_core.scenes.stage import IngestConfig, ingest_stage
from pastel_core.trajectory.stage import TrajectoryConfig, trajectory_stage


def test_held_out_frames_lie_between_training_frames():
    for n in range(1, 40):
        for every in (2, 3, 8):
            held = holdout_indices(n, every)
            train = [i for i in range(n) if i not in held]
            assert len(train) >= 2 or not held, (n, every)
            for i in held:  # both neighbours train, so a held-out frame is an interpolation
                assert 0 < i < n - 1 and i - 1 in train and i + 1 in train, (n, every)
            assert all(b - a == every for a, b in zip(held, held[1:], strict=False)), (n, every)
            if n >= every + 2:
                assert held and held[0] == every // 2, (n, every)
    assert holdout_indices(16, 8) == (4, 12)
    with pytest.raises(ValueError, match="at least 2"):
        holdout_indices(16, 1)


def test_auto_holds_out_only_where_there_are_no_evaluation_views(tiny_ingested):
    scene, _ = tiny_ingested
    assert resolve_protocol("auto", scene) == "dycheck" and holdout_config("auto", 8, scene).every is None
    plain = scene.model_copy(update={"splits": {"train": scene.splits["train"]}})
    assert resolve_protocol("auto", plain) == "holdout" and holdout_config("auto", 8, plain).every == 8
    assert resolve_protocol("cognvs", plain) == "cognvs" and holdout_config("holdout", 4, scene).every == 4


@pytest.fixture(scope="module")
def plain_tiny(tiny_scene, tmp_path_factory):
    """The tiny scene's training frames alone (as a video has them), ingested, and held out every 4th."""
    store = ArtifactStore(StoreSpec(root=tmp_path_factory.mktemp("holdout-store")))
    scene = ingest_stage(describe_scene(tiny_scene), IngestConfig(splits=("train",)), store)
    return scene, split_holdout(scene, 4, store), store


def test_the_split_moves_frames_and_rejoins_to_the_input(plain_tiny):
    scene, held, store = plain_tiny
    train, out = scene.splits["train"], held.splits["holdout"]
    assert out.item_ids == tuple(train.item_ids[i] for i in (2, 6, 10))
    assert held.splits["train"].num_frames == 9 and (held.stats.num_train, held.stats.num_holdout) == (9, 3)
    for key in ("rgb", "cam_from_world", "intrinsics", "depth_m", "dynamic_mask"):
        np.testing.assert_array_equal(store.get_array(getattr(out, key)),
                                      store.get_array(getattr(train, key))[[2, 6, 10]])
    assert rejoin_holdout(held, store) == train  # the same content: the same refs
    with pytest.raises(StageError, match="already has a 'holdout' split"):
        split_holdout(held, 4, store)
    short = scene.model_copy(update={"splits": {"train": SplitArtifact(**{
        **dict(train), "item_ids": train.item_ids[:2], "time_ids": train.time_ids[:2],
        "camera_ids": train.camera_ids[:2]})}})
    assert split_holdout(short, 4, store) is short  # too short to hold any out: unchanged


def _warp_and_fill(scene, store):
    panorama = panorama_stage(scene, PanoramaConfig(width_px=128, height_px=128), store)
    plan = trajectory_stage(scene, panorama, TrajectoryConfig(compare_baselines=False), store)
    return prior_stage(scene, panorama, plan, expand_stage(scene, plan, ExpandConfig(), store), PriorConfig(), store)


def test_held_out_frames_are_scored_and_never_learned_from(plain_tiny):
    """Up to the prior (the fit's part is the long tier's): noise in the held-out frames changes no
    prediction, and their scores are against the input frames they were cut from, over the full image and
    the static region."""
    scene, held, store = plain_tiny
    out = held.splits["holdout"]
    noise = np.random.default_rng(1).integers(0, 256, (out.num_frames, out.height, out.width, 3), dtype=np.uint8)
    noisy = held.model_copy(update={"splits": {**held.splits, "holdout": out.model_copy(
        update={"rgb": store.put_array(noise, "noise")})}})
    filled, filled_noisy = _warp_and_fill(held, store), _warp_and_fill(noisy, store)
    assert filled.evaluation["holdout"] == filled_noisy.evaluation["holdout"]

    result = evaluate_stage(held, None, filled, EvaluateConfig(), store)
    assert result.protocol == "holdout" and [s.split for s in result.splits] == ["holdout"]
    score = result.splits[0]
    pred = store.get_array(filled.evaluation["holdout"])
    truth = store.get_array(scene.splits["train"].rgb)[[2, 6, 10]]
    static = ~store.get_array(scene.splits["train"].dynamic_mask)[[2, 6, 10]]
    assert [f.item_id for f in score.frames] == list(out.item_ids)
    for i, frame in enumerate(score.frames):
        assert frame.metrics["psnr"] == pytest.approx(psnr(pred[i], truth[i]))
        assert frame.metrics["psnr_static"] == pytest.approx(psnr(pred[i], truth[i], static[i]))
    assert "PSNR static" in result.table_markdown and "interpolation" in result.table_markdown
