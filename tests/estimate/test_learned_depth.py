"""The learned-depth backend: loading a local model, refusing to download, aligning to SfM points."""

import numpy as np
import pytest

from pastel_core.errors import BackendError
from pastel_core.estimate.learned_depth import LearnedDepth, align_video, fit_disparity, metric_scale
from pastel_core.estimate.stage import EstimateConfig, estimate_stage
from pastel_core.evaluate.holdout import HoldoutConfig
from pastel_core.fileio.store import ArtifactStore, StoreSpec
from pastel_core.scenes.casual import CasualConfig
from pastel_core.scenes.source import describe_scene
from pastel_core.scenes.stage import IngestConfig, ingest_stage
from pastel_core.synth import export


@pytest.fixture(scope="module")
def tiny_model(tmp_path_factory):
    """A randomly initialised Depth Anything of 137 k parameters, saved as a user would stage real weights."""
    transformers = pytest.importorskip("transformers")
    backbone = transformers.Dinov2Config(hidden_size=32, num_hidden_layers=4, num_attention_heads=2,
                                         intermediate_size=64, patch_size=14, image_size=56,
                                         out_features=["stage1", "stage2", "stage3", "stage4"],
                                         reshape_hidden_states=False)
    config = transformers.DepthAnythingConfig(backbone_config=backbone, reassemble_hidden_size=32,
                                              neck_hidden_sizes=[8, 16, 32, 32], fusion_hidden_size=16,
                                              head_hidden_size=8, depth_estimation_type="relative")
    folder = tmp_path_factory.mktemp("weights") / "depth-anything-tiny"
    transformers.DepthAnythingForDepthEstimation(config).save_pretrained(folder)
    return folder


def test_missing_weights_name_the_files(tmp_path):
    with pytest.raises(BackendError, match="needs estimate.depth_model_dir"):
        LearnedDepth(None)
    (tmp_path / "config.json").write_text("{}")
    with pytest.raises(BackendError, match="lacks model.safetensors or pytorch_model.bin; pastel never downloads"):
        LearnedDepth(tmp_path)


def test_a_local_model_predicts_at_the_frame_size(tiny_model):
    model = LearnedDepth(tiny_model, input_side=70)
    assert model.kind == "relative"
    out = model(np.random.default_rng(0).integers(0, 255, (48, 64, 3), dtype=np.uint8))
    assert out.shape == (48, 64) and np.isfinite(out).all()


def test_relative_prediction_is_aligned_to_the_sparse_points_despite_outliers():
    rng = np.random.default_rng(3)
    ys, xs = np.mgrid[0:48, 0:64]
    depth = (2.0 + 0.03 * xs + 0.02 * ys).astype(np.float32)  # a slanted plane, 2-3.9 units
    disparity = 0.7 / depth + 0.1  # affine in inverse depth, as a relative model predicts
    frames, sparse = [], []
    for k in range(3):
        idx = rng.choice(48 * 64, 60 if k < 2 else 5, replace=False)  # frame 2: too few points of its own
        uv = np.stack([xs.ravel()[idx], ys.ravel()[idx]], axis=1).astype(np.float64)
        z = depth.ravel()[idx].astype(np.float64)
        z[:4] *= 3.0  # gross outliers
        frames.append(disparity)
        sparse.append((uv, z))
    aligned = align_video(frames, sparse)
    np.testing.assert_allclose(aligned, np.repeat(depth[None], 3, 0), rtol=1e-4)
    s, t = fit_disparity(np.array([1.0, 2.0, 3.0]), 1.0 / np.array([3.0, 5.0, 7.0]))
    assert (s, t) == pytest.approx((2.0, 1.0))


def test_metric_scale_is_the_median_ratio():
    depth = np.full((10, 10), 6.0, np.float32)
    uv = np.array([[1.0, 1.0], [5.0, 5.0], [8.0, 2.0]])
    assert metric_scale(depth, uv, np.array([2.0, 2.0, 3.0])) == pytest.approx(3.0)


def test_stage_with_learned_depth(demo_train, tiny_model, tmp_path):
    frames = export.export_images(demo_train["root"], tmp_path / "frames")
    store = ArtifactStore(StoreSpec(root=tmp_path / "store"))
    # 8 frames and one round: SfM is what this costs, and a longer clip or a second round (SfM with its features off
    # the masks) is the same for every depth backend
    scene = ingest_stage(describe_scene(frames), IngestConfig(casual=CasualConfig(max_frames=8)), store)
    cfg = EstimateConfig(depth="learned", depth_model_dir=tiny_model, mask_rounds=1)
    out = estimate_stage(scene, cfg, HoldoutConfig(), store)
    assert out.estimated["depth"] == "learned (depth-anything-tiny, relative, aligned to SfM)"
    depth = store.get_array(out.splits["train"].depth_m)
    assert depth.shape == (8, 120, 160) and (depth > 0).all() and not out.metric_scale
