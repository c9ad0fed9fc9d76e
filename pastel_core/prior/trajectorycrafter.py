"""``trajectorycrafter``: the paper's prior, for users with a GPU, a checkout
of TrajectoryCrafter (github.com/TrajectoryCrafter/TrajectoryCrafter) and its
weights, all at configured local paths. Nothing is downloaded: the hub
libraries are switched offline before anything is loaded.

Its input contract:
``video`` [1, 3, F, 384, 672] in [0, 1] with holes 0, ``mask_video``
[1, 1, F, 384, 672] with 255 = generate and 0 = keep, ``reference`` the first
10 source frames [1, 3, 10, 384, 672] in [0, 1], F = 4k + 1 (49), sizes
multiples of 16, 50 steps, guidance 6, bf16. ``to_contract`` letterboxes
(scales to fit, then pads; portrait DyCheck frames are never stretched), pads
time by repeating the last frame, and marks the padding "generate" (the
model never saw black bars as content; the padding is cropped away again by
``from_contract``). Videos resize bilinearly, masks by nearest neighbour.
"""

import importlib
import math
import os
import sys
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from pastel_core.errors import StageError
from pastel_core.prior.base import PriorInputs

#: Files the adapter needs, relative to each configured folder.
CHECKOUT_FILES = ("models/pipeline_trajectorycrafter.py", "models/crosstransformer3d.py")
BASE_MODEL_DIRS = ("vae", "text_encoder", "tokenizer", "scheduler")  # alibaba-pai/CogVideoX-Fun-V1.1-5b-InP
TRANSFORMER_FILES = ("config.json",)  # plus diffusion_pytorch_model*.safetensors
MIN_FREE_GIB = 24.0  # 5B transformer in bf16 (11 GB) + T5-XXL with CPU offload, with headroom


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
    reference = _letterbox(inputs.reference[:num_reference], inner, (out_h, out_w), top, left, cv2.INTER_LINEAR, 0.0)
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


def missing_files(checkout: Path | None, base_model: Path | None, transformer: Path | None) -> list[str]:
    """Every expected file or folder that is not there, by full path."""
    missing = []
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
                 steps: int = 50, guidance: float = 6.0, seed: int = 0, sample_hw: tuple[int, int] = (384, 672),
                 num_reference: int = 10, prompt: str = "", **_: object) -> None:
        self.checkout, self.base_model, self.transformer = checkout, base_model, transformer
        self.steps, self.guidance, self.seed = steps, guidance, seed
        self.sample_hw, self.num_reference, self.default_prompt = tuple(sample_hw), num_reference, prompt
        self._pipeline = None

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
        missing = missing_files(self.checkout, self.base_model, self.transformer)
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

    def fill(self, inputs: PriorInputs) -> np.ndarray:  # pragma: no cover - GPU path, see check()
        self.check()
        import torch

        if self._pipeline is None:
            self._pipeline = self._load()
        contract, layout = to_contract(inputs, self.sample_hw, self.num_reference)
        as_tensor = lambda x: torch.from_numpy(x).to("cuda", torch.bfloat16)  # noqa: E731
        generator = torch.Generator("cuda").manual_seed(self.seed)
        out = self._pipeline(
            inputs.prompt or self.default_prompt, num_frames=contract["video"].shape[2],
            height=self.sample_hw[0], width=self.sample_hw[1], video=as_tensor(contract["video"]),
            mask_video=as_tensor(contract["mask_video"]), reference=as_tensor(contract["reference"]),
            guidance_scale=self.guidance, num_inference_steps=self.steps, generator=generator)
        videos = out.videos.float().cpu().numpy() if torch.is_tensor(out.videos) else np.asarray(out.videos)
        return from_contract(videos.astype(np.float32), layout)
