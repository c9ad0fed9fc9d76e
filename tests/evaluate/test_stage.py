"""The evaluate stage on the tiny synthetic scene, and ``pastel eval`` on a
folder of predictions: stored numbers equal a recomputation from the stored
predictions, bad prediction folders give typed errors naming the file."""

import json
import subprocess
import sys

import cv2
import numpy as np
import pytest

from pastel_core.errors import SceneError
from pastel_core.evaluate.folder import evaluate_folder
from pastel_core.evaluate.metrics import psnr, ssim
from pastel_core.evaluate.stage import EvaluateConfig, evaluate_stage
from pastel_core.fileio.images import read_png
from pastel_core.prior.stage import PriorConfig, prior_stage


def test_the_stage_scores_val_and_beyond(tiny_expanded):
    scene, store = tiny_expanded.scene, tiny_expanded.store
    filled = prior_stage(scene, tiny_expanded.panorama, tiny_expanded.plan, tiny_expanded.expanded, PriorConfig(),
                         store)
    result = evaluate_stage(scene, None, filled, EvaluateConfig(), store)
    val, beyond = result.splits
    assert (val.split, beyond.split) == ("val", "beyond") and result.protocol == "dycheck"
    assert val.method == result.primary == "warp + panorama prior"  # no 4D scene renders given
    assert len(val.frames) == scene.splits["val"].num_frames
    assert val.predictions == filled.evaluation["val"]  # the prior stage's fill, scored as stored
    pred, gt = store.get_array(val.predictions), store.get_array(scene.splits["val"].rgb)
    covisible = store.get_array(scene.splits["val"].covisible)
    first = val.frames[0].metrics
    assert first["psnr"] == pytest.approx(psnr(pred[0], gt[0]))
    assert first["mssim"] == pytest.approx(ssim(pred[0], gt[0], covisible[0]))
    assert first["lpips"] is None and "LPIPS weights missing" in result.lpips_unavailable
    assert val.mean["psnr"] == pytest.approx(np.mean([f.metrics["psnr"] for f in val.frames]))
    assert beyond.mean["psnr_unseen"] is not None and 5 < beyond.mean["psnr_unseen"] < 40
    mean_json = json.loads(store.get_bytes(result.mean_metrics))
    assert list(mean_json) == ["psnr", "ssim", "lpips", "mpsnr", "mssim", "mlpips"] and mean_json["lpips"] is None
    error_map = read_png(store.verify(beyond.frames[0].error_map))
    assert error_map.shape == (beyond.height, beyond.width, 3)
    assert "| warp + panorama prior |" in result.table_markdown and "LPIPS unavailable" in result.table_markdown


def _write_noisy(folder, gt, sigma=12.0, seed=0):
    folder.mkdir()
    rng = np.random.default_rng(seed)
    noisy = np.clip(gt.astype(np.float64) + rng.normal(0, sigma, gt.shape), 0, 255).astype(np.uint8)
    for i, image in enumerate(noisy):
        cv2.imwrite(str(folder / f"{i:05d}.png"), image[..., ::-1])
    return noisy


def test_a_folder_of_predictions_is_scored_like_the_stage(tiny_ingested, tmp_path):
    scene, store = tiny_ingested
    gt = store.get_array(scene.splits["val"].rgb)
    noisy = _write_noisy(tmp_path / "method", gt)
    out = evaluate_folder(tmp_path / "method", scene, "val", EvaluateConfig(), store)
    assert out["method"] == "method" and len(out["frames"]) == len(gt)
    assert out["frames"][2]["psnr"] == pytest.approx(psnr(noisy[2], gt[2]))
    assert out["mean"]["psnr"] == pytest.approx(np.mean([psnr(p, g) for p, g in zip(noisy, gt, strict=True)]))
    cognvs = evaluate_folder(tmp_path / "method", scene, "val", EvaluateConfig(protocol="cognvs"), store)
    assert "mpsnr" not in cognvs["mean"] and cognvs["mean"]["ssim"] != out["mean"]["ssim"]

    (tmp_path / "method" / "00003.png").unlink()
    with pytest.raises(SceneError, match="prediction images but the split has"):
        evaluate_folder(tmp_path / "method", scene, "val", EvaluateConfig(), store)
    cv2.imwrite(str(tmp_path / "method" / "00003.png"), np.zeros((5, 7, 3), np.uint8))
    with pytest.raises(SceneError, match=r"00003.png: size 7x5"):
        evaluate_folder(tmp_path / "method", scene, "val", EvaluateConfig(), store)


def test_pastel_eval_cli(tiny_scene, tiny_ingested, tmp_path):
    scene, store = tiny_ingested
    _write_noisy(tmp_path / "preds", store.get_array(scene.splits["val"].rgb))
    result = subprocess.run([sys.executable, "-m", "flows.cli", "eval", str(tmp_path / "preds"), str(tiny_scene),
                             "--protocol", "dycheck", "--json", "--work", str(tmp_path / "work")],
                            capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stderr[-2000:]
    payload = json.loads(result.stdout)
    assert payload["protocol"] == "dycheck" and 20 < payload["mean"]["mpsnr"] < 35
