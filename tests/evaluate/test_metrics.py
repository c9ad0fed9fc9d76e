"""PSNR and SSIM against scikit-image on real images, the masked SSIM against
a plain per-window implementation written from DyCheck's formula, and the
protocol's quirks (truncating quantisation, empty windows scoring 1)."""

import math
from pathlib import Path

import cv2
import numpy as np
import pytest
from skimage.metrics import peak_signal_noise_ratio, structural_similarity

from pastel_core.evaluate.metrics import gaussian_taps, psnr, quantize, ssim, ssim_map
from pastel_core.evaluate.protocols import frame_metrics, get_protocol, mean_metrics, region_ssim

DATA = Path(__file__).resolve().parents[1] / "data" / "rgbd"


def _rgb(name: str) -> np.ndarray:
    return cv2.cvtColor(cv2.imread(str(DATA / name), cv2.IMREAD_COLOR), cv2.COLOR_BGR2RGB)


@pytest.fixture(scope="module")
def pair():
    return _rgb("00001.jpg"), _rgb("00000.jpg")  # prediction, ground truth: consecutive real frames


@pytest.fixture(scope="module")
def distorted():
    gt = _rgb("TUM_color.png")
    noisy = gt.astype(np.float64) + np.random.default_rng(0).normal(0, 8, gt.shape)
    return np.clip(cv2.GaussianBlur(noisy, (5, 5), 1.0), 0, 255).astype(np.uint8), gt


def test_psnr_matches_scikit_image(pair, distorted):
    for pred, gt in (pair, distorted):
        expected = peak_signal_noise_ratio(gt.astype(np.float64) / 255, pred.astype(np.float64) / 255, data_range=1)
        assert psnr(pred, gt) == pytest.approx(expected, abs=1e-6)


def test_gaussian_ssim_matches_scikit_image(pair, distorted):
    for pred, gt in (pair, distorted):
        expected = structural_similarity(gt / 255.0, pred / 255.0, data_range=1, channel_axis=2, gaussian_weights=True,
                                         sigma=1.5, use_sample_covariance=False)
        assert ssim(pred, gt) == pytest.approx(expected, abs=1e-4)


def test_uniform_ssim_is_scikit_images_default_as_cognvs_uses_it(pair, distorted):
    for pred, gt in (pair, distorted):
        expected = structural_similarity(gt / 255.0, pred / 255.0, data_range=1, channel_axis=2)
        assert ssim(pred, gt, window="uniform7") == pytest.approx(expected, abs=1e-9)


def _plain_masked_ssim(a: np.ndarray, b: np.ndarray, m: np.ndarray) -> float:
    """DyCheck's masked SSIM written out window by window (two partial-convolution passes, x then y)."""
    f = gaussian_taps()
    n = len(f)

    def partial(z, mask):
        h, w = z.shape
        z1, m1 = np.zeros((h, w - n + 1)), np.zeros((h, w - n + 1))
        for r in range(h):
            for c in range(w - n + 1):
                count = mask[r, c:c + n].sum()
                if count:
                    z1[r, c] = (z[r, c:c + n] * mask[r, c:c + n] * f).sum() * n / count
                    m1[r, c] = 1
        z2, m2 = np.zeros((h - n + 1, w - n + 1)), np.zeros((h - n + 1, w - n + 1))
        for r in range(h - n + 1):
            for c in range(w - n + 1):
                count = m1[r:r + n, c].sum()
                if count:
                    z2[r, c] = (z1[r:r + n, c] * m1[r:r + n, c] * f).sum() * n / count
                    m2[r, c] = 1
        return z2

    scores = []
    for ch in range(3):
        x, y = a[..., ch], b[..., ch]
        mx, my = partial(x, m), partial(y, m)
        vx = np.maximum(0, partial(x * x, m) - mx**2)
        vy = np.maximum(0, partial(y * y, m) - my**2)
        cxy = partial(x * y, m) - mx * my
        cxy = np.sign(cxy) * np.minimum(np.sqrt(vx * vy), np.abs(cxy))
        scores.append(((2 * mx * my + 1e-4) * (2 * cxy + 9e-4)) / ((mx**2 + my**2 + 1e-4) * (vx + vy + 9e-4)))
    return float(np.mean(scores))


def test_masked_ssim_matches_the_plain_implementation(distorted):
    pred, gt = (x[200:232, 300:340] for x in distorted)
    yy, xx = np.mgrid[:32, :40]
    mask = ((yy - 10) ** 2 + (xx - 25) ** 2 < 90) | (xx < 6)  # a blob and a strip; most windows partly masked
    expected = _plain_masked_ssim(quantize(pred), quantize(gt), mask.astype(np.float64))
    assert ssim(pred, gt, mask) == pytest.approx(expected, abs=1e-12)
    assert ssim(pred, gt, np.ones_like(mask)) == pytest.approx(ssim(pred, gt), abs=1e-12)


def test_protocol_quirks(distorted):
    pred, gt = distorted
    # An empty mask gives mSSIM 1 (every window is empty), as DyCheck's published numbers include.
    assert ssim(pred, gt, np.zeros(gt.shape[:2], bool)) == 1.0
    # Quantisation truncates, as DyCheck's to_uint8: 0.9999 / 255 becomes 0, 254.9 / 255 becomes 254.
    assert quantize(np.array([0.9999 / 255, 254.9 / 255]))[0] == 0.0
    assert quantize(np.array([254.9 / 255]))[0] == pytest.approx(254 / 255)
    # mPSNR divides by 3 x the masked pixels: an offset of 10 levels inside the mask only.
    mask = np.zeros(gt.shape[:2], bool)
    mask[100:200, 100:300] = True
    shifted = gt.copy().astype(np.int32)
    shifted[mask] = np.clip(shifted[mask] + 10, 0, 255)
    exact = np.where(mask[..., None], (shifted - gt.astype(np.int32)) / 255.0, 0) ** 2
    assert psnr(shifted.astype(np.uint8), gt, mask) == pytest.approx(-10 * math.log10(exact.sum() / (3 * mask.sum())))
    assert psnr(gt, gt) == math.inf


def test_frame_metrics_and_means(distorted):
    pred, gt = distorted
    covisible = np.zeros(gt.shape[:2], bool)
    covisible[:, :320] = True
    unseen = ~covisible
    frame = frame_metrics(pred, gt, get_protocol("dycheck"), covisible, {"unseen": unseen})
    assert frame["lpips"] is None and frame["mlpips"] is None  # no weights given: unavailable, not a number
    assert frame["mpsnr"] == pytest.approx(psnr(pred, gt, covisible))
    assert frame["ssim_unseen"] == pytest.approx(region_ssim(pred, gt, unseen))
    # The region SSIM leaves out windows with no region pixel, so it is not inflated like mSSIM.
    values = ssim_map(pred, gt, unseen)
    assert frame["ssim_unseen"] < float(values.mean()) or np.isclose(frame["ssim_unseen"], float(values.mean()))
    cognvs = frame_metrics(pred, gt, get_protocol("cognvs"), covisible)
    assert "mpsnr" not in cognvs and cognvs["ssim"] == pytest.approx(ssim(pred, gt, window="uniform7"))
    mean = mean_metrics([frame, {**frame, "psnr": frame["psnr"] + 2, "mpsnr": None}])
    assert mean["psnr"] == pytest.approx(frame["psnr"] + 1) and mean["mpsnr"] == pytest.approx(frame["mpsnr"])
    with pytest.raises(ValueError, match="unknown evaluation protocol"):
        get_protocol("nerf")
