"""The TrajectoryCrafter adapter on CPU: its conversions both ways, its errors, and its contract with the
pipeline, driven against a stand-in that records every call (the diffusion itself needs a GPU and the
weights: not run here).

What the stand-in checks is TrajectoryCrafter's demo as written in its repository
(github.com/TrajectoryCrafter/TrajectoryCrafter: ``demo.py``, ``TrajCrafter.infer_gradual``, and the defaults of
``inference.py``):
- one ``TrajCrafter_Pipeline`` call per clip of ``video_length`` = 49 frames, ``height, width`` = 384, 672
  (``sample_size``), ``num_inference_steps`` = 50, ``guidance_scale`` = 6.0, ``num_frames`` = the clip's length;
- ``video``: the warped frames [1, 3, F, H, W] in [0, 1] (``(warped + 1) / 2`` of its [-1, 1] warp), holes 0;
- ``mask_video``: ``(1 - mask) * 255`` of the warper's mask (1 where a point landed): 255 = generate, 0 = keep;
- ``reference``: ``frames[:, :, :10]``, the first 10 source frames of the same clip [1, 3, 10, H, W] in [0, 1];
- the prompt: a BLIP-2 caption of ``frames[video_length // 2]`` plus ``refine_prompt``; ``negative_prompt``:
  inference.py's default; the frames returned in the order given (``.videos`` [1, 3, F, H, W]).
"""

from dataclasses import replace

import numpy as np
import pytest
import torch

from pastel_core.errors import StageError
from pastel_core.prior.base import PriorInputs, make_prior
from pastel_core.prior.trajectorycrafter import (
    BASE_MODEL_DIRS,
    CHECKOUT_FILES,
    NEGATIVE_PROMPT,
    QUALITY_SUFFIX,
    Sampling,
    from_contract,
    missing_files,
    refine_rounds,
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
    sources = np.round(video * 255).astype(np.uint8)
    return PriorInputs(warped, valid, sources), video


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
    assert (contract["reference"][0, :, :, :, :192] == 0).all()  # letterboxed like the video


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
    assert (prior.checkout, prior.sampling.steps, prior.sampling.guidance, prior.default_prompt) == (
        tmp_path, 7, 6.0, "a room")


class _Pipeline:
    """Stands in for ``TrajCrafter_Pipeline``: records each call and returns the video it was given (so that what
    comes back shows which frames went where)."""

    def __init__(self):
        self.calls = []

    def __call__(self, prompt, **kwargs):
        self.calls.append({"prompt": prompt, **kwargs})
        return type("Output", (), {"videos": torch.from_numpy(kwargs["video"]).float()})()


def _numbered(num, height=24, width=40, hole_every=3):
    """A video whose frame t is the grey level t (a frame's number is readable after any resize), its source
    frames the grey level 200 - t, and holes in every ``hole_every``-th frame's left quarter."""
    levels = np.arange(num, dtype=np.float32)
    video = np.broadcast_to((levels / 255.0)[:, None, None, None], (num, height, width, 3)).astype(np.float32)
    valid = np.ones((num, height, width), bool)
    valid[::hole_every, :, : width // 4] = False
    warped = np.where(valid[..., None], video, -1.0).astype(np.float32)
    sources = np.broadcast_to((200 - levels).astype(np.uint8)[:, None, None, None], (num, height, width, 3)).copy()
    return PriorInputs(warped, valid, sources), levels


def test_the_pipeline_is_called_as_the_demo_calls_it_round_by_round():
    """A 120-frame trajectory: rounds [0, 49), [49, 98), [98, 120), each a call with its own frames, reference and
    caption, the last padded to 4k + 1 = 25 frames; what comes back is the input video, in order."""
    inputs, levels = _numbered(120)
    pipeline, captioned = _Pipeline(), []

    def captioner(frame):
        captioned.append(int(frame[0, 0, 0]))
        return f"  frame {200 - int(frame[0, 0, 0])} "

    out = refine_rounds(pipeline, inputs, Sampling(), to_device=np.ascontiguousarray, generator=lambda: "seeded",
                        captioner=captioner)
    assert [c["num_frames"] for c in pipeline.calls] == [49, 49, 25]
    for call, (start, stop) in zip(pipeline.calls, [(0, 49), (49, 98), (98, 120)], strict=True):
        count = stop - start
        sizes = (call["height"], call["width"], call["num_inference_steps"], call["guidance_scale"])
        assert sizes == (384, 672, 50, 6.0)
        assert call["negative_prompt"] == NEGATIVE_PROMPT and call["generator"] == "seeded"
        video, mask, reference = call["video"], call["mask_video"], call["reference"]
        frames = call["num_frames"]
        assert video.shape == (1, 3, frames, 384, 672) and mask.shape == (1, 1, frames, 384, 672)
        assert 0 <= video.min() and video.max() <= 1 and set(np.unique(mask)) <= {0.0, 255.0}
        # frame order: frame f of the call is trajectory frame start + f (the padding repeats the last)
        centre = video[0, 0, :, 300, 400] * 255  # source column 24: right of every hole
        expected = np.minimum(np.arange(call["num_frames"]), count - 1) + start
        np.testing.assert_allclose(centre, levels[expected], atol=1e-3)
        # mask polarity: the holes (every third trajectory frame, left quarter) are 255, the rest of the image 0
        holes = ~inputs.valid[expected]
        x = lambda col: 16 + 16 * col + 8  # noqa: E731  (24x40 letterboxed: scale 16, 640 wide, 16 px each side)
        np.testing.assert_array_equal(mask[0, 0, :, 192, x(5)] == 255, holes[:, 12, 5])
        assert holes[:, 12, 5].any() and (mask[0, 0, :, 192, x(30)] == 0).all()
        assert (mask[0, 0, :, :, :16] == 255).all()  # the letterbox's padding: generate
        # reference: the round's own first 10 source frames, in order
        assert reference.shape == (1, 3, 10, 384, 672)
        np.testing.assert_allclose(reference[0, 0, :, 192, x(19)] * 255, 200 - np.arange(start, start + 10), atol=1e-3)
        # the prompt: the caption of the round's middle source frame (49 // 2 = 24 into a full round)
        assert call["prompt"] == f"frame {start + count // 2}" + QUALITY_SUFFIX
    assert captioned == [200 - (s + (e - s) // 2) for s, e in [(0, 49), (49, 98), (98, 120)]]
    assert out.shape == (120, 24, 40, 3)
    np.testing.assert_allclose(out[:, 12, 30, 0] * 255, levels, atol=0.5)  # all 120 frames back, in order


def test_a_scene_prompt_replaces_the_caption():
    inputs, _ = _numbered(10)
    pipeline = _Pipeline()
    refine_rounds(pipeline, replace(inputs, prompt="a cockatoo on a perch"), Sampling(), np.ascontiguousarray,
                  lambda: None, captioner=lambda frame: pytest.fail("a scene prompt needs no caption"))
    assert [c["prompt"] for c in pipeline.calls] == ["a cockatoo on a perch" + QUALITY_SUFFIX]
    refine_rounds(pipeline, inputs, Sampling(), np.ascontiguousarray, lambda: None)  # neither: the suffix alone
    assert pipeline.calls[-1]["prompt"] == "The video is of high quality" + QUALITY_SUFFIX.split("high quality", 1)[1]
