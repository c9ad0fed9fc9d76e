"""PSNR and SSIM exactly as the benchmarks compute them.

DyCheck (``dycheck/core/metrics/image.py``), which SoM and MoSca reproduce:

* Images and masks are quantised first, ``uint8(clip(x 255)) / 255`` with
  truncation (DyCheck's ``to_quantized_float32``).
* PSNR: ``-10 log10(masked_mean((a - b)^2, mask))`` with the mask broadcast to
  the 3 channels, so the denominator is 3 x the masked pixel count.
* SSIM: tf.image.ssim's formula (11-tap Gaussian, sigma 1.5, k1 0.01, k2 0.03)
  with the mask applied as a *partial convolution*, separably (along x, then
  y): ``z' = conv_valid(z m, f) 11 / conv_valid(m, ones)`` where the window
  holds a masked pixel, else 0; the next pass uses the mask ``conv_valid(m,
  ones) != 0``. "valid" mode: the map is (H - 10) x (W - 10). Variances are
  clipped at 0 and the covariance to ``sqrt(s00 s11)``. The score is the mean
  of the whole map over all channels.
  **Quirk, kept because published numbers include it:** a window with no
  masked pixel has mu = sigma = 0 and scores exactly 1, so non-covisible area
  raises mSSIM (an all-zero mask gives 1.0).

CogNVS (``eval/eval_metrics.py``): scikit-image's defaults,
``structural_similarity(..., data_range=1)``: a 7 x 7 uniform window, sample
covariance (N / (N - 1)), the map cropped by 3 pixels and averaged per
channel. ``ssim(..., window="uniform7")`` is that, unmasked.

Computed in float64 with torch convolutions (there is no library with the
partial-convolution SSIM; kornia's SSIM pads the image instead of the "valid"
crop). Tests check the results against scikit-image and against a plain
per-window implementation written from the formula.
"""

import math

import numpy as np
import torch
from torch import Tensor

SSIM_K1, SSIM_K2 = 0.01, 0.03


def quantize(image: np.ndarray) -> np.ndarray:
    """float64 in [0, 1] on the uint8 grid: uint8 input / 255, float input truncated as DyCheck does."""
    image = np.asarray(image)
    if image.dtype == np.uint8:
        return image.astype(np.float64) / 255.0
    return np.clip(image.astype(np.float64) * 255.0, 0.0, 255.0).astype(np.uint8).astype(np.float64) / 255.0


def masked_mean(x: np.ndarray, mask: np.ndarray | None) -> float:
    """DyCheck's ``masked_mean``: the [H, W] mask broadcast over x's channels, denominator at least 1e-6."""
    if mask is None:
        return float(x.mean())
    m = np.broadcast_to(mask.reshape(mask.shape[:2] + (1,) * (x.ndim - 2)), x.shape).astype(np.float64)
    return float((x * m).sum() / max(m.sum(), 1e-6))


def psnr(pred: np.ndarray, gt: np.ndarray, mask: np.ndarray | None = None) -> float:
    """PSNR in dB of quantised [H, W, 3] images over the masked pixels (all when ``mask`` is None)."""
    mse = masked_mean((quantize(pred) - quantize(gt)) ** 2, None if mask is None else quantize(mask))
    return math.inf if mse == 0 else -10.0 * math.log10(mse)


def gaussian_taps(size: int = 11, sigma: float = 1.5) -> np.ndarray:
    half = size // 2
    shift = (2 * half - size + 1) / 2
    taps = np.exp(-0.5 * ((np.arange(size) - half + shift) / sigma) ** 2)
    return taps / taps.sum()


def _conv_valid(z: Tensor, taps: Tensor, axis: int) -> Tensor:
    """[C, H, W] convolved with 1D taps along W (axis -1) or H (axis -2), "valid" mode."""
    weight = taps.reshape(1, 1, 1, -1) if axis == -1 else taps.reshape(1, 1, -1, 1)
    return torch.nn.functional.conv2d(z[:, None], weight)[:, 0]


def _partial_blur(z: Tensor, mask: Tensor, taps: Tensor) -> tuple[Tensor, Tensor]:
    """DyCheck's two-pass partial convolution of [C, H, W] ``z`` under the [H, W] ``mask``."""
    ones = torch.ones_like(taps)
    for axis in (-1, -2):  # x first, then y, as DyCheck composes its passes
        blurred = _conv_valid(z * mask, taps, axis)
        count = _conv_valid(mask[None], ones, axis)[0]
        z = torch.where(count != 0, blurred * len(taps) / torch.where(count != 0, count, 1.0), 0.0)
        mask = (count != 0).to(z.dtype)
    return z, mask


def covered_windows(mask: np.ndarray, size: int = 11) -> Tensor:
    """[H', W'] bool: the SSIM windows ("valid") that hold at least one masked pixel (the partial
    convolution's own mask after its two passes)."""
    m = torch.from_numpy(quantize(mask))
    ones = torch.ones(size, dtype=torch.float64)
    for axis in (-1, -2):
        m = (_conv_valid(m[None], ones, axis)[0] != 0).to(torch.float64)
    return m > 0


def ssim_map(pred: np.ndarray, gt: np.ndarray, mask: np.ndarray | None = None, window: str = "gaussian11") -> Tensor:
    """The SSIM map [C, H', W'] of quantised [H, W, 3] images (see the module docstring)."""
    a = torch.from_numpy(quantize(pred)).permute(2, 0, 1)
    b = torch.from_numpy(quantize(gt)).permute(2, 0, 1)
    c1, c2 = SSIM_K1**2, SSIM_K2**2
    if window == "uniform7":
        if mask is not None:
            raise ValueError("the uniform 7x7 SSIM (CogNVS) is unmasked")
        taps = torch.full((7,), 1.0 / 7, dtype=torch.float64)
        blur = lambda z: _conv_valid(_conv_valid(z, taps, -1), taps, -2)  # noqa: E731
        cov_norm = 49.0 / 48.0  # scikit-image's use_sample_covariance
        mu_a, mu_b = blur(a), blur(b)
        var_a = cov_norm * (blur(a * a) - mu_a**2)
        var_b = cov_norm * (blur(b * b) - mu_b**2)
        cov = cov_norm * (blur(a * b) - mu_a * mu_b)
    elif window == "gaussian11":
        taps = torch.from_numpy(gaussian_taps())
        m = torch.ones(a.shape[1:], dtype=torch.float64) if mask is None else torch.from_numpy(quantize(mask))
        blur = lambda z: _partial_blur(z, m, taps)[0]  # noqa: E731
        mu_a, mu_b = blur(a), blur(b)
        var_a = torch.clamp_min(blur(a * a) - mu_a**2, 0.0)
        var_b = torch.clamp_min(blur(b * b) - mu_b**2, 0.0)
        cov = blur(a * b) - mu_a * mu_b
        cov = torch.sign(cov) * torch.minimum(torch.sqrt(var_a * var_b), cov.abs())
    else:
        raise ValueError(f"unknown SSIM window {window!r}; expected gaussian11 or uniform7")
    return ((2 * mu_a * mu_b + c1) * (2 * cov + c2)) / ((mu_a**2 + mu_b**2 + c1) * (var_a + var_b + c2))


def ssim(pred: np.ndarray, gt: np.ndarray, mask: np.ndarray | None = None, window: str = "gaussian11") -> float:
    return float(ssim_map(pred, gt, mask, window).mean())
