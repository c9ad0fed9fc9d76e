"""LPIPS from local files: missing weights are reported, never scored; with
weights in the two checkpoint layouts (random here: the real ones cannot be
downloaded) the network loads and behaves as a masked perceptual distance."""

import numpy as np
import pytest
import torch

from pastel_core.evaluate.lpips import AlexLpips, LpipsUnavailable, load_lpips, lpips


def _write_weights(tmp_path, seed=0):
    torch.manual_seed(seed)
    model = AlexLpips()
    backbone = {}
    for conv, index in zip(model.convs, (0, 3, 6, 8, 10), strict=True):
        backbone[f"features.{index}.weight"] = torch.randn_like(conv.weight) * 0.05
        backbone[f"features.{index}.bias"] = torch.randn_like(conv.bias) * 0.05
    backbone["classifier.1.weight"] = torch.zeros(4, 4)  # torchvision's checkpoint also holds the classifier
    heads = {f"lin{k}.model.1.weight": torch.rand_like(lin.weight) for k, lin in enumerate(model.lins)}
    torch.save(backbone, tmp_path / "alexnet-owt-7be5be79.pth")
    torch.save(heads, tmp_path / "alex.pth")
    return tmp_path / "alexnet-owt-7be5be79.pth", tmp_path / "alex.pth"


def test_missing_weights_name_the_files(tmp_path, monkeypatch):
    monkeypatch.setenv("TORCH_HOME", str(tmp_path / "torch-home"))
    with pytest.raises(LpipsUnavailable, match="alexnet-owt-7be5be79.pth") as err:
        load_lpips(linear=tmp_path / "missing-alex.pth")
    assert "missing-alex.pth" in str(err.value)


def test_weights_that_do_not_match_are_rejected(tmp_path):
    alexnet, linear = _write_weights(tmp_path)
    torch.save({"lin0.model.1.weight": torch.zeros(1, 3, 1, 1)}, linear)
    with pytest.raises(LpipsUnavailable, match="do not match"):
        load_lpips(alexnet, linear)


def test_loaded_lpips_is_a_masked_perceptual_distance(tmp_path):
    model = load_lpips(*_write_weights(tmp_path))
    rng = np.random.default_rng(0)
    gt = rng.integers(0, 256, (64, 80, 3), dtype=np.uint8)
    pred = np.clip(gt.astype(int) + rng.integers(-40, 40, gt.shape), 0, 255).astype(np.uint8)
    assert lpips(model, gt, gt) == 0.0
    d = lpips(model, pred, gt)
    assert d > 0 and d == pytest.approx(lpips(model, gt, pred), rel=1e-5)  # symmetric
    assert lpips(model, pred, gt, spatial=False) > 0
    # Masked: both images are masked before the network, so pixels outside the mask do not matter.
    mask = np.zeros(gt.shape[:2], bool)
    mask[10:50, 20:70] = True
    other = pred.copy()
    other[~mask] = 255 - other[~mask]
    assert lpips(model, other, gt, mask) == pytest.approx(lpips(model, pred, gt, mask), abs=1e-7)
    assert lpips(model, other, gt) != pytest.approx(lpips(model, pred, gt))
