"""A learned monocular depth model from a local folder (transformers), aligned to the SfM points.

Any ``AutoModelForDepthEstimation`` checkpoint saved with ``save_pretrained``
(Depth Anything V1/V2 and their metric variants, DPT, ZoeDepth, DepthPro):
``config.json`` plus ``model.safetensors`` (or ``pytorch_model.bin``). pastel
never downloads: the hub is set offline and a missing file is a
``BackendError`` naming it. The ``learned`` extra installs transformers.

The model's ``config.depth_estimation_type`` says what it predicts:

* ``relative`` (the default of Depth Anything, MiDaS-style DPT): affine-invariant
  inverse depth. It is aligned to the SfM points' inverse depth by least
  squares on (scale, shift), twice, the second time without the points whose
  residual exceeds three median absolute deviations (notes sec. 3.4);
* ``metric``: metres. The SfM reconstruction is scaled to it instead (median
  ratio at the sparse points), which makes the scene metric.
"""

import os
from pathlib import Path

import numpy as np

from pastel_core.errors import BackendError, StageError

_WEIGHT_FILES = ("model.safetensors", "pytorch_model.bin")
_MEAN = np.array([0.485, 0.456, 0.406], np.float32)
_STD = np.array([0.229, 0.224, 0.225], np.float32)


class LearnedDepth:
    """``model(rgb [H, W, 3] uint8) -> [H, W] float32`` (inverse depth or metres, as ``kind`` says)."""

    def __init__(self, model_dir: Path | None, device: str = "cpu", input_side: int = 518) -> None:
        if model_dir is None:
            raise BackendError("depth backend 'learned' needs estimate.depth_model_dir: a folder saved with "
                               "save_pretrained (config.json and model.safetensors)")
        model_dir = Path(model_dir)
        missing = [name for name in ("config.json",) if not (model_dir / name).is_file()]
        if not any((model_dir / name).is_file() for name in _WEIGHT_FILES):
            missing.append(" or ".join(_WEIGHT_FILES))
        if missing:
            raise BackendError(f"{model_dir}: the depth model folder lacks {', '.join(missing)}; pastel never "
                               "downloads weights")
        os.environ.setdefault("HF_HUB_OFFLINE", "1")
        os.environ.setdefault("TRANSFORMERS_OFFLINE", "1")
        try:
            import torch
            from transformers import AutoModelForDepthEstimation
        except ImportError as exc:
            raise BackendError(f"depth backend 'learned' needs transformers (pip install 'pastel[learned]'): "
                               f"{exc}") from None
        self._torch = torch
        self.model = AutoModelForDepthEstimation.from_pretrained(model_dir, local_files_only=True).eval().to(device)
        self.kind = getattr(self.model.config, "depth_estimation_type", None) or "relative"
        backbone = getattr(self.model.config, "backbone_config", None)
        self.patch = int(getattr(backbone, "patch_size", 14) or 14)
        self.device, self.input_side = device, input_side

    def __call__(self, rgb: np.ndarray) -> np.ndarray:
        import cv2

        torch = self._torch
        height, width = rgb.shape[:2]
        scale = self.input_side / max(height, width)
        size = [max(self.patch, int(round(s * scale / self.patch)) * self.patch) for s in (width, height)]
        x = (cv2.resize(rgb, tuple(size), interpolation=cv2.INTER_CUBIC).astype(np.float32) / 255.0 - _MEAN) / _STD
        pixels = torch.from_numpy(x).permute(2, 0, 1)[None].to(self.device)
        with torch.inference_mode():
            pred = self.model(pixel_values=pixels).predicted_depth
        pred = torch.nn.functional.interpolate(pred[:, None].float(), size=(height, width), mode="bilinear",
                                               align_corners=False)
        return pred[0, 0].cpu().numpy().astype(np.float32)


def _sample(image: np.ndarray, uv: np.ndarray) -> np.ndarray:
    col = np.clip(np.round(uv[:, 0]).astype(int), 0, image.shape[1] - 1)
    row = np.clip(np.round(uv[:, 1]).astype(int), 0, image.shape[0] - 1)
    return image[row, col]


def fit_disparity(p: np.ndarray, z: np.ndarray) -> tuple[float, float]:
    """(s, t) with ``s p + t ~ 1 / z`` by least squares, refitted without residuals above 3 MADs."""
    ok = z > 0
    p, target = p[ok].astype(np.float64), 1.0 / z[ok]
    if len(p) < 3:
        raise StageError(f"{len(p)} sparse points: too few to align the learned depth")
    keep = np.ones(len(p), bool)
    for _ in range(2):
        design = np.stack([p[keep], np.ones(keep.sum())], axis=1)
        (s, t), *_ = np.linalg.lstsq(design, target[keep], rcond=None)
        residual = np.abs(s * p + t - target)
        mad = np.median(np.abs(residual - np.median(residual)))
        keep = residual <= np.median(residual) + 3 * max(mad, 1e-12)
    return float(s), float(t)


def disparity_to_depth(disparity: np.ndarray, s: float, t: float, farthest: float) -> np.ndarray:
    """``1 / (s disparity + t)``, capped at twice ``farthest`` where the fit says beyond infinity."""
    inverse = s * disparity.astype(np.float64) + t
    return (1.0 / np.maximum(inverse, 1.0 / (2.0 * farthest))).astype(np.float32)


def metric_scale(depth_m: np.ndarray, uv: np.ndarray, z: np.ndarray) -> float:
    """Median of metric depth over SfM depth at the sparse points (metres per SfM unit)."""
    ok = z > 0
    d = _sample(depth_m, uv[ok])
    good = d > 0
    if not good.any():
        raise StageError("no sparse point falls on positive learned depth: cannot scale the reconstruction")
    return float(np.median(d[good] / z[ok][good]))


def align_video(disparities: list[np.ndarray], sparse: list[tuple[np.ndarray, np.ndarray]],
                min_points: int = 20) -> np.ndarray:
    """Depth of every frame from its relative prediction, aligned per frame to its sparse points; frames
    with fewer than ``min_points`` use one (s, t) fitted over all frames' points."""
    samples = [(_sample(d, uv), z) for d, (uv, z) in zip(disparities, sparse, strict=True)]
    pooled = fit_disparity(np.concatenate([p for p, _ in samples]), np.concatenate([z for _, z in samples]))
    farthest = max(float(z.max()) for _, z in sparse if len(z))
    out = []
    for d, (p, z) in zip(disparities, samples, strict=True):
        s, t = fit_disparity(p, z) if (z > 0).sum() >= min_points else pooled
        out.append(disparity_to_depth(d, s, t, farthest))
    return np.stack(out)
