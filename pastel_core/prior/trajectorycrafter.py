"""``trajectorycrafter``: the paper's prior, for users with a GPU, a checkout
of TrajectoryCrafter (github.com/TrajectoryCrafter/TrajectoryCrafter) and its
weights, all at configured local paths. Nothing is downloaded: the hub
libraries are switched offline before anything is loaded.

How its demo refines a clip (``demo.py``, ``TrajCrafter.infer_gradual``, with
``inference.py``'s defaults), which this adapter follows:

* one call per clip of 49 frames (``video_length``), at 384 x 672
  (``sample_size``), 50 DDIM steps, guidance 6;
* ``video`` [1, 3, F, H, W] in [0, 1], the warped frames with holes 0;
  ``mask_video`` [1, 1, F, H, W], 255 where the warp left nothing (generate)
  and 0 where it did (keep); ``reference`` [1, 3, 10, H, W] in [0, 1], the
  first 10 source frames of the same clip;
* the prompt is a BLIP-2 caption of the clip's middle source frame
  (``video_length // 2``) followed by a fixed quality suffix
  (``QUALITY_SUFFIX``), with a fixed negative prompt (``NEGATIVE_PROMPT``).

pastel's trajectories can be longer than 49 views; the paper then runs
"multiple rounds of diffusion refinement". ``refine_rounds`` splits a video
into rounds of 49 frames (the last one shorter), each conditioned on its own
source frames and its own caption, and concatenates what they return.

Where this adapter departs from the demo, and why:

* sizes: frames are letterboxed into 384 x 672 (scaled to fit, then padded,
  the padding marked "generate" and cropped away again), where the demo
  stretches them: portrait DyCheck frames would be distorted;
* time: a round of F frames is padded to 4k + 1 by repeating its last frame
  (the demo's clips are always 49 = 4 * 12 + 1);
* the prompt: ``prior.prompt`` when the scene has one; else a caption by a
  local BLIP-2 folder (``prior.caption_model``); else the suffix alone;
* the seed: ``prior.seed`` (default 0; the demo's is 43).

Videos resize bilinearly, masks by nearest neighbour.
"""

import importlib
import math
import os
import sys
from collections.abc import Callable
from dataclasses import dataclass, replace
from pathlib import Path

import cv2
import numpy as np

from pastel_core.errors import StageError
from pastel_core.prior.base import PriorInputs

#: Files the adapter needs, relative to each configured folder.
CHECKOUT_FILES = ("models/pipeline_trajectorycrafter.py", "models/crosstransformer3d.py")
BASE_MODEL_DIRS = ("vae", "text_encoder", "tokenizer", "scheduler")  # alibaba-pai/CogVideoX-Fun-V1.1-5b-InP
TRANSFORMER_FILES = ("config.json",)  # plus diffusion_pytorch_model*.safetensors
CAPTION_FILES = ("config.json",)  # a local BLIP-2 folder (the demo's: Salesforce/blip2-opt-2.7b)
MIN_FREE_GIB = 24.0  # 5B transformer in bf16 (11 GB) + T5-XXL with CPU offload, with headroom
#: Frames per diffusion call (the demo's video_length).
ROUND_FRAMES = 49
#: The demo's prompts (inference.py's defaults): appended to every caption, and the negative prompt.
QUALITY_SUFFIX = (". The video is of high quality, and the view is very clear. High quality, masterpiece, best "
                  "quality, highres, ultra-detailed, fantastic.")
NEGATIVE_PROMPT = ("The video is not of a high quality, it has a low resolution. Watermark present in each frame. "
                   "The background is solid. Strange body and strange trajectory. Distortion.")


@dataclass(frozen=True)
class Layout:
    """How ``to_contract`` placed the video, so ``from_contract`` can undo it."""

    num_frames: int
    height: int
    width: int
    top: int
    left: int
    inner_h: int
    inner_w: int


def _letterbox(frames: np.ndarray, inner: tuple[int, int], size: tuple[int, int], top: int, left: int,
               interpolation: int, fill: float) -> np.ndarray:
    out = np.full((len(frames), *size, *frames.shape[3:]), fill, np.float32)
    for i, frame in enumerate(frames):
        resized = cv2.resize(frame.astype(np.float32), (inner[1], inner[0]), interpolation=interpolation)
        out[i, top:top + inner[0], left:left + inner[1]] = resized.reshape(inner[0], inner[1], *frames.shape[3:])
    return out


def to_contract(inputs: PriorInputs, sample_hw: tuple[int, int] = (384, 672), num_reference: int = 10):
    """Arrays in TrajectoryCrafter's layout ([B, C, F, H, W]) and the ``Layout`` to undo it."""
    out_h, out_w = sample_hw
    if out_h % 16 or out_w % 16:
        raise ValueError(f"TrajectoryCrafter needs sizes that are multiples of 16, got {out_h}x{out_w}")
    num, height, width = inputs.valid.shape
    frames = 4 * math.ceil((num - 1) / 4) + 1  # F = 4k + 1 >= T
    scale = min(out_h / height, out_w / width)
    inner = (min(out_h, round(height * scale)), min(out_w, round(width * scale)))
    top, left = (out_h - inner[0]) // 2, (out_w - inner[1]) // 2
    video01 = np.where(inputs.valid[..., None], inputs.warped, 0.0)  # holes 0, as its warper leaves them
    generate = (~inputs.valid).astype(np.float32)[..., None]
    pad_t = np.arange(frames).clip(max=num - 1)  # repeat the last frame
    video = _letterbox(video01[pad_t], inner, (out_h, out_w), top, left, cv2.INTER_LINEAR, 0.0)
    mask = _letterbox(generate[pad_t], inner, (out_h, out_w), top, left, cv2.INTER_NEAREST, 1.0)
    first = inputs.sources[:num_reference].astype(np.float32) / 255.0  # the clip's own first source frames
    reference = _letterbox(first, inner, (out_h, out_w), top, left, cv2.INTER_LINEAR, 0.0)
    as_bcfhw = lambda x: np.ascontiguousarray(x.transpose(3, 0, 1, 2)[None])  # noqa: E731
    contract = {"video": as_bcfhw(video.clip(0, 1)), "mask_video": as_bcfhw(np.round(mask) * 255.0),
                "reference": as_bcfhw(reference.clip(0, 1))}
    return contract, Layout(num, height, width, top, left, *inner)


def from_contract(videos: np.ndarray, layout: Layout) -> np.ndarray:
    """TrajectoryCrafter's ``.videos`` [1, 3, F, H, W] in [0, 1] back to [T, H, W, 3] at the input size."""
    if videos.ndim != 5 or videos.shape[1] != 3:
        raise ValueError(f"expected videos [1, 3, F, H, W], got {videos.shape}")
    frames = videos[0].transpose(1, 2, 3, 0)[: layout.num_frames]
    crop = frames[:, layout.top:layout.top + layout.inner_h, layout.left:layout.left + layout.inner_w]
    out = np.stack([cv2.resize(f.astype(np.float32), (layout.width, layout.height), interpolation=cv2.INTER_LINEAR)
                    for f in crop])
    return out.clip(0, 1)


def rounds(num_frames: int, size: int = ROUND_FRAMES) -> list[tuple[int, int]]:
    """``[start, stop)`` of each diffusion round of a ``num_frames`` video: ``size`` frames each, the last shorter."""
    return [(start, min(start + size, num_frames)) for start in range(0, num_frames, size)]


def round_prompt(inputs: PriorInputs, captioner: Callable[[np.ndarray], str] | None) -> str:
    """The demo's prompt for one round: the scene's prompt, else a caption of the round's middle source frame,
    then the quality suffix."""
    text = (inputs.prompt or (captioner(inputs.sources[len(inputs.sources) // 2]) if captioner else "")).strip()
    return text + QUALITY_SUFFIX if text else QUALITY_SUFFIX.removeprefix(". ")


@dataclass(frozen=True)
class Sampling:
    """What one diffusion call is given besides the videos (the demo's defaults but the seed)."""

    steps: int = 50
    guidance: float = 6.0
    sample_hw: tuple[int, int] = (384, 672)
    num_reference: int = 10


def refine_rounds(pipeline, inputs: PriorInputs, sampling: Sampling, to_device: Callable[[np.ndarray], object],
                  generator: Callable[[], object], captioner: Callable[[np.ndarray], str] | None = None) -> np.ndarray:
    """The filled video [T, H, W, 3] in [0, 1]: one ``pipeline`` call per round (``rounds``), each conditioned on
    its own source frames and prompt. ``pipeline`` is called as the demo calls ``TrajCrafter_Pipeline``;
    ``to_device`` moves a contract array to the model, ``generator`` makes each call's seeded generator."""
    out = []
    for start, stop in rounds(len(inputs.valid)):
        part = replace(inputs, warped=inputs.warped[start:stop], valid=inputs.valid[start:stop],
                       sources=inputs.sources[start:stop])
        contract, layout = to_contract(part, sampling.sample_hw, sampling.num_reference)
        result = pipeline(round_prompt(part, captioner), num_frames=contract["video"].shape[2],
                          negative_prompt=NEGATIVE_PROMPT, height=sampling.sample_hw[0],
                          width=sampling.sample_hw[1], generator=generator(), guidance_scale=sampling.guidance,
                          num_inference_steps=sampling.steps, video=to_device(contract["video"]),
                          mask_video=to_device(contract["mask_video"]), reference=to_device(contract["reference"]))
        videos = result.videos
        videos = videos.float().cpu().numpy() if hasattr(videos, "cpu") else np.asarray(videos)
        out.append(from_contract(videos.astype(np.float32), layout))
    return np.concatenate(out)


def missing_files(checkout: Path | None, base_model: Path | None, transformer: Path | None,
                  caption_model: Path | None = None) -> list[str]:
    """Every expected file or folder that is not there, by full path (the caption model only when configured)."""
    missing = [str(Path(caption_model) / n) for n in CAPTION_FILES
               if caption_model is not None and not (Path(caption_model) / n).exists()]
    for root, names, what in ((checkout, CHECKOUT_FILES, "TrajectoryCrafter checkout"),
                              (base_model, BASE_MODEL_DIRS, "CogVideoX-Fun-V1.1-5b-InP folder"),
                              (transformer, TRANSFORMER_FILES, "TrajectoryCrafter transformer folder")):
        if root is None:
            missing.append(f"<{what}: not configured>")
            continue
        missing += [str(Path(root) / n) for n in names if not (Path(root) / n).exists()]
    if transformer is not None and Path(transformer).is_dir() and not list(Path(transformer).glob("*.safetensors")):
        missing.append(str(Path(transformer) / "diffusion_pytorch_model*.safetensors"))
    return missing


class TrajectoryCrafterPrior:
    name = "trajectorycrafter"

    def __init__(self, checkout: Path | None = None, base_model: Path | None = None, transformer: Path | None = None,
                 caption_model: Path | None = None, steps: int = 50, guidance: float = 6.0, seed: int = 0,
                 sample_hw: tuple[int, int] = (384, 672), num_reference: int = 10, prompt: str = "",
                 **_: object) -> None:
        self.checkout, self.base_model, self.transformer = checkout, base_model, transformer
        self.caption_model, self.seed, self.default_prompt = caption_model, seed, prompt
        self.sampling = Sampling(steps, guidance, tuple(sample_hw), num_reference)
        self._pipeline = self._captioner = None

    def check(self) -> None:
        """Raise a ``StageError`` naming what is missing: CUDA, GPU memory, files."""
        try:
            import torch
        except ImportError as err:  # pragma: no cover - torch is a core dependency
            raise StageError("trajectorycrafter: torch is not importable") from err
        if not torch.cuda.is_available():
            raise StageError("trajectorycrafter needs a CUDA GPU; none is visible (use backend 'panorama' or "
                             "'inpaint' on CPU)")
        free_gib = torch.cuda.mem_get_info()[0] / 2**30
        if free_gib < MIN_FREE_GIB:
            raise StageError(f"trajectorycrafter needs about {MIN_FREE_GIB:.0f} GiB of free GPU memory, "
                             f"{free_gib:.1f} GiB are free")
        missing = missing_files(self.checkout, self.base_model, self.transformer, self.caption_model)
        if missing:
            raise StageError("trajectorycrafter: missing " + ", ".join(missing))

    def _load(self):  # pragma: no cover - needs a GPU, the checkout and ~25 GB of weights
        os.environ["HF_HUB_OFFLINE"] = os.environ["TRANSFORMERS_OFFLINE"] = "1"
        import torch

        if str(self.checkout) not in sys.path:
            sys.path.insert(0, str(self.checkout))
        pipeline_mod = importlib.import_module("models.pipeline_trajectorycrafter")
        cross = importlib.import_module("models.crosstransformer3d")
        transformer = cross.CrossTransformer3DModel.from_pretrained(str(self.transformer), torch_dtype=torch.bfloat16)
        pipe = pipeline_mod.TrajCrafter_Pipeline.from_pretrained(str(self.base_model), transformer=transformer,
                                                                torch_dtype=torch.bfloat16, local_files_only=True)
        pipe.enable_model_cpu_offload()
        return pipe

    def _load_captioner(self):  # pragma: no cover - needs a GPU and the BLIP-2 weights
        import torch
        from PIL import Image
        from transformers import AutoProcessor, Blip2ForConditionalGeneration

        processor = AutoProcessor.from_pretrained(str(self.caption_model), local_files_only=True)
        model = Blip2ForConditionalGeneration.from_pretrained(str(self.caption_model), torch_dtype=torch.float16,
                                                              local_files_only=True).to("cuda")

        def caption(frame: np.ndarray) -> str:
            batch = processor(images=Image.fromarray(frame), return_tensors="pt").to("cuda", torch.float16)
            return processor.batch_decode(model.generate(**batch), skip_special_tokens=True)[0].strip()

        return caption

    def fill(self, inputs: PriorInputs) -> np.ndarray:  # pragma: no cover - GPU path, see check()
        self.check()
        import torch

        if self._pipeline is None:
            self._pipeline = self._load()
        if self.caption_model is not None and self._captioner is None:
            self._captioner = self._load_captioner()
        if not inputs.prompt and self.default_prompt:
            inputs = replace(inputs, prompt=self.default_prompt)
        with torch.no_grad():
            return refine_rounds(self._pipeline, inputs, self.sampling,
                                 to_device=lambda x: torch.from_numpy(x).to("cuda", torch.bfloat16),
                                 generator=lambda: torch.Generator("cuda").manual_seed(self.seed),
                                 captioner=self._captioner)
