"""The 4D viewer's data without a browser: the quantisation's error bounds, the buffer's layout, and the
renders that measure its cost (test_viewer.py opens the page)."""

import numpy as np
import torch

from pastel_core.exports.scene4d import scene4d_arrays
from pastel_core.gaussians.model import GaussianScene, GaussianSet
from pastel_core.gaussians.motion import MotionBases
from pastel_core.report.viewer import dequantise, pack, scene_from_arrays, section


def _random_scene(seed: int, num_static: int = 300, num_dynamic: int = 80, num_bases: int = 4,
                  num_frames: int = 6) -> GaussianScene:
    g = torch.Generator().manual_seed(seed)
    rand = lambda *shape: torch.randn(*shape, generator=g, dtype=torch.float64)  # noqa: E731

    def gset(n: int) -> GaussianSet:
        return GaussianSet(rand(n, 3) * 2 + torch.tensor([0.0, 0.0, 4.0], dtype=torch.float64), rand(n, 4),
                           rand(n, 3) * 0.7 - 3.0, rand(n), rand(n, 3))

    angles = rand(num_bases, num_frames, 3) * 0.2
    rotations = torch.linalg.matrix_exp(torch.stack([
        torch.stack([torch.zeros_like(angles[..., 0]), -angles[..., 2], angles[..., 1]], -1),
        torch.stack([angles[..., 2], torch.zeros_like(angles[..., 0]), -angles[..., 0]], -1),
        torch.stack([-angles[..., 1], angles[..., 0], torch.zeros_like(angles[..., 0])], -1)], -2))
    bases = MotionBases(num_bases, num_frames, 2, translations=rand(num_bases, num_frames, 3) * 0.1,
                        rotations=rotations)
    return GaussianScene(gset(num_static), gset(num_dynamic), rand(num_dynamic, num_bases) * 2, bases)


def test_dequantised_values_are_within_half_a_step():
    arrays = scene4d_arrays(_random_scene(0), tuple(range(6)))
    meta, buffer = pack(arrays, {})
    out = dequantise(meta, buffer)
    for prefix in ("static", "dynamic"):
        r = meta["ranges"][prefix]
        step = (np.array(r["position_hi"]) - np.array(r["position_lo"])) / 65535
        assert np.all(np.abs(out[f"{prefix}_means"] - arrays[f"{prefix}_means"]) <= step / 2 + 1e-6)
        log_step = (r["log_scale_hi"] - r["log_scale_lo"]) / 255
        assert np.all(np.abs(np.log(out[f"{prefix}_scales"]) - np.log(arrays[f"{prefix}_scales"]))
                      <= log_step / 2 + 1e-5)
        for key in ("colors", "opacities"):
            assert np.all(np.abs(out[f"{prefix}_{key}"] - arrays[f"{prefix}_{key}"]) <= 0.5 / 255 + 1e-7)
        # Orientation: q and -q are the same rotation; each component off by at most 1/254 before normalising.
        cos = np.abs((out[f"{prefix}_quats_wxyz"] * arrays[f"{prefix}_quats_wxyz"]).sum(1))
        assert np.all(cos > np.cos(2 * np.arcsin(2 * 0.5 / 127))), cos.min()
        assert np.allclose(np.linalg.norm(out[f"{prefix}_quats_wxyz"], axis=1), 1, atol=1e-6)
    assert np.allclose(out["motion_weights"].sum(1), 1, atol=1e-6)
    w, k = arrays["motion_weights"], arrays["motion_weights"].shape[1]
    # Each weight off by half a step, then divided by their sum, itself within k/2 steps of 1.
    bound = (0.5 + 0.5 * k * w) / 255 / (1 - 0.5 * k / 255)
    assert np.all(np.abs(out["motion_weights"] - w) <= bound + 1e-7)
    assert np.array_equal(out["basis_rot6d"], arrays["basis_rot6d"])  # float32, as stored
    assert np.array_equal(out["basis_translations"], arrays["basis_translations"])


def test_sections_are_aligned_and_extra_arrays_round_trip():
    arrays = scene4d_arrays(_random_scene(1, num_static=7, num_dynamic=3), tuple(range(6)))
    image = np.arange(2 * 5 * 3, dtype=np.uint8).reshape(2, 5, 3)  # 30 bytes: the next section needs padding
    meta, buffer = pack(arrays, {"panorama_rgb": image, "after": np.array([1.5], np.float32)})
    assert all(s["offset"] % 4 == 0 for s in meta["sections"].values())
    assert np.array_equal(section(meta, buffer, "panorama_rgb"), image)
    assert section(meta, buffer, "after")[0] == 1.5
    assert section(meta, buffer, "static_position").dtype == np.uint16


def test_a_scene_built_from_its_arrays_renders_like_the_scene():
    """``scene_from_arrays`` is what the quantisation cost is measured with: on unquantised arrays it must
    render the model it came from, at a frame and between two."""
    model = _random_scene(2).float()
    rebuilt = scene_from_arrays(scene4d_arrays(model, tuple(range(6))), model.bases.canonical_t)
    cam = torch.eye(4)
    K = torch.tensor([[60.0, 0, 31.5], [0, 60.0, 23.5], [0, 0, 1]])
    with torch.no_grad():
        for t in (0, 2.5, 5):
            a, b = model.render(t, cam[None], K[None], 64, 48), rebuilt.render(t, cam[None], K[None], 64, 48)
            assert a.alpha.max() > 0.5
            np.testing.assert_allclose(b.rgb.numpy(), a.rgb.numpy(), atol=2e-5)
            np.testing.assert_allclose(b.alpha.numpy(), a.alpha.numpy(), atol=2e-5)


def test_pastel_view_opens_the_viewer_and_refuses_a_page_without_one(tiny_cli_run, tmp_path, capsys):
    from flows.cli import main

    run = tiny_cli_run["out"]
    assert main(["view", str(run), "--print"]) == 0
    assert capsys.readouterr().out == f"viewer: {(run / 'report.html').resolve().as_uri()}#viewer\n"
    assert main(["view", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert str(tmp_path / "report.html") in err and "is missing" in err and err.count("\n") == 1
    (tmp_path / "report.html").write_text("<html>an older page</html>")
    assert main(["view", str(tmp_path)]) == 2
    assert "has no 4D viewer" in capsys.readouterr().err


def test_a_viewer_that_cannot_be_written_leaves_the_rest_of_the_page(tiny_cli_run, tmp_path, monkeypatch, caplog):
    import shutil

    from pastel_core.report import scene

    run = tmp_path / "run"
    shutil.copytree(tiny_cli_run["out"], run, ignore=shutil.ignore_patterns("report_files"))

    def broken(*_):
        raise RuntimeError("no space left on device")

    monkeypatch.setattr(scene, "write_viewer", broken)
    html = scene.write_scene_report(run).read_text()
    assert "Not available: its data could not be written (RuntimeError: no space left on device)." in html
    assert "<script" not in html and 'data-metric="psnr"' in html  # the rest of the page is there
    assert "the 4D viewer was not written" in caplog.text
