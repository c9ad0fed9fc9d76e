"""The TrajectoryCrafter adapter's conversions both ways and its errors, on
CPU (the diffusion call itself needs a GPU and the weights: not run here)."""

import numpy as np
import pytest
import torch

from pastel_core.errors import StageError
from pastel_core.prior.base import PriorInputs, make_prior
from pastel_core.prior.trajectorycrafter import (
    BASE_MODEL_DIRS,
    CHECKOUT_FILES,
    from_contract,
    missing_files,
    to_contract,
)


def _inputs(num=12, height=480, width=360, hole=True):
    v, u = np.mgrid[0:height, 0:width]
    frame = np.stack([u / width, v / height, np.full_like(u, 0.5, dtype=float)], -1)  # smooth
    video = np.stack([frame * 0.9 + 0.1 * t / num for t in range(num)]).astype(np.float32)
    valid = np.ones((num, height, width), bool)
    if hole:
        valid[:, 100:200, 50:150] = False
    warped = np.where(valid[..., None], video, -1.0).astype(np.float32)
    return PriorInputs(warped, valid, video[:10]), video


@pytest.mark.parametrize(("num", "frames"), [(12, 13), (49, 49), (50, 53), (1, 1)])
def test_frames_are_padded_to_4k_plus_1(num, frames):
    contract, layout = to_contract(_inputs(num=num, height=48, width=36)[0])
    assert contract["video"].shape == (1, 3, frames, 384, 672) and layout.num_frames == num
    np.testing.assert_array_equal(contract["video"][:, :, -1], contract["video"][:, :, min(num, frames) - 1])


def test_portrait_frames_are_letterboxed_not_stretched_and_the_mask_says_generate():
    inputs, _ = _inputs()
    contract, layout = to_contract(inputs)
    assert (layout.inner_h, layout.inner_w, layout.top, layout.left) == (384, 288, 0, 192)  # scale 0.8
    mask = contract["mask_video"][0, 0]
    assert set(np.unique(mask)) == {0.0, 255.0}
    assert (mask[:, :, :192] == 255).all() and (mask[:, :, 192 + 288:] == 255).all()  # padding: generate
    hole = mask[:, 80:160, 192 + 40:192 + 120]  # the hole [100:200, 50:150] scaled by 0.8
    assert (hole == 255).all()
    assert (mask[:, 300:380, 192 + 200:192 + 280] == 0).all()  # valid content: keep
    video = contract["video"][0]
    assert video.min() >= 0 and video.max() <= 1 and (video[:, :, 80:160, 192 + 40:192 + 120] == 0).all()
    assert contract["reference"].shape == (1, 3, 10, 384, 672)


def test_round_trip_returns_the_input_video():
    inputs, video = _inputs(hole=False)
    contract, layout = to_contract(inputs)
    back = from_contract(contract["video"], layout)
    assert back.shape == video.shape
    assert np.abs(back - video)[:, 2:-2, 2:-2].max() < 0.02  # two bilinear resizes of a smooth video
    with pytest.raises(ValueError, match=r"\[1, 3, F, H, W\]"):
        from_contract(contract["video"][0], layout)
    with pytest.raises(ValueError, match="multiples of 16"):
        to_contract(inputs, sample_hw=(380, 672))


def test_missing_files_are_named(tmp_path):
    checkout, base, transformer = tmp_path / "tc", tmp_path / "cogvideox", tmp_path / "transformer"
    missing = missing_files(checkout, base, None)
    assert str(checkout / CHECKOUT_FILES[0]) in missing and str(base / BASE_MODEL_DIRS[0]) in missing
    assert "<TrajectoryCrafter transformer folder: not configured>" in missing
    for name in CHECKOUT_FILES:
        (checkout / name).parent.mkdir(parents=True, exist_ok=True)
        (checkout / name).write_text("")
    for name in BASE_MODEL_DIRS:
        (base / name).mkdir(parents=True)
    transformer.mkdir()
    (transformer / "config.json").write_text("{}")
    assert missing_files(checkout, base, transformer) == [str(transformer / "diffusion_pytorch_model*.safetensors")]
    (transformer / "diffusion_pytorch_model.safetensors").write_bytes(b"")
    assert missing_files(checkout, base, transformer) == []


@pytest.mark.skipif(torch.cuda.is_available(), reason="checks the CPU-only error")
def test_without_cuda_the_error_says_so():
    prior = make_prior("trajectorycrafter")  # constructing it imports nothing heavy
    with pytest.raises(StageError, match="needs a CUDA GPU"):
        prior.check()
    with pytest.raises(StageError, match="needs a CUDA GPU"):
        prior.fill(_inputs(num=2, height=16, width=16)[0])


def test_config_reaches_the_backend(tmp_path):
    from pastel_core.prior.stage import PriorConfig

    cfg = PriorConfig(backend="trajectorycrafter", trajectorycrafter_checkout=tmp_path, diffusion_steps=7,
                      prompt="a room")
    prior = make_prior(cfg.backend, **cfg.backend_options())
    assert (prior.checkout, prior.steps, prior.guidance, prior.default_prompt) == (tmp_path, 7, 6.0, "a room")
