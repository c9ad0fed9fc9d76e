"""The tiny run's OUT/exports/, read by independent readers: the 3DGS PLY by a reader written from the PLY
format's description and by Open3D, the renders in DyCheck's layout scored back by ``pastel eval``, the
videos as H.264; and ``pastel export`` of a run folder copied away from its store."""

import json
import shutil

import numpy as np
import pytest

from pastel_core.evaluate.protocols import DYCHECK_KEYS
from pastel_core.fileio.images import read_png
from pastel_core.fileio.video import read_video
from tests.exports.test_scene4d import docs_snippet
from tests.helpers.cli import pastel
from tests.helpers.ply import read_ply

SH_C0 = 0.28209479177387814  # the degree-0 real spherical harmonic, 1 / (2 sqrt(pi))
PLY_PROPERTIES = ["x", "y", "z", "nx", "ny", "nz", "f_dc_0", "f_dc_1", "f_dc_2", "opacity",
                  "scale_0", "scale_1", "scale_2", "rot_0", "rot_1", "rot_2", "rot_3"]


@pytest.fixture(scope="module")
def exports(tiny_cli_run):
    return tiny_cli_run["out"] / "exports"


def test_report_lists_every_export(tiny_cli_run, exports):
    listed = json.loads((tiny_cli_run["out"] / "report.json").read_text())["exports"]
    for kind in ("splat_ply", "scene4d", "novel_view_val", "novel_view_beyond", "videos", "transforms"):
        assert (tiny_cli_run["out"] / listed[kind]).exists(), kind


def test_splat_ply_is_the_reference_layout_at_the_canonical_frame(exports):
    import open3d as o3d

    from pastel_core.exports.scene4d import SCHEMA

    elements, header = read_ply(exports / "splat.ply")
    assert "format binary_little_endian 1.0" in header and list(elements) == ["vertex"]
    vertex = elements["vertex"]
    assert list(vertex.dtype.names) == PLY_PROPERTIES and all(vertex.dtype[n] == "<f4" for n in PLY_PROPERTIES)
    namespace: dict = {}
    exec(docs_snippet(), namespace)  # noqa: S102  (docs/artifacts.md's NumPy code)
    with np.load(exports / "scene4d.npz") as scene:
        assert set(scene.files) == set(SCHEMA)
        means = namespace["positions_at"](exports / "scene4d.npz", int(scene["canonical_frame"]))
        opacities = np.concatenate([scene["static_opacities"], scene["dynamic_opacities"]])
        scales = np.concatenate([scene["static_scales"], scene["dynamic_scales"]])
        colors = np.concatenate([scene["static_colors"], scene["dynamic_colors"]])
    xyz = np.stack([vertex[c] for c in "xyz"], 1)
    np.testing.assert_allclose(xyz, means, atol=1e-5)
    np.testing.assert_allclose(1 / (1 + np.exp(-vertex["opacity"])), opacities, atol=1e-5)  # a logit
    np.testing.assert_allclose(np.exp(np.stack([vertex[f"scale_{i}"] for i in range(3)], 1)), scales, rtol=1e-4)
    np.testing.assert_allclose(np.stack([vertex[f"f_dc_{i}"] for i in range(3)], 1) * SH_C0 + 0.5, colors,
                               atol=1e-5)
    rot = np.stack([vertex[f"rot_{i}"] for i in range(4)], 1)
    np.testing.assert_allclose(np.linalg.norm(rot, axis=1), 1, atol=1e-5)

    cloud = o3d.t.io.read_point_cloud(str(exports / "splat.ply"))  # Open3D's 3DGS reader groups the columns
    np.testing.assert_allclose(cloud.point.positions.numpy(), xyz, atol=1e-6)
    np.testing.assert_allclose(cloud.point.opacity.numpy()[:, 0], vertex["opacity"], atol=1e-6)
    np.testing.assert_allclose(cloud.point.rot.numpy(), rot, atol=1e-6)


def test_dycheck_layout_scores_back_to_the_same_numbers(tiny_cli_run, tiny_scene, exports):
    evaluation = json.loads((tiny_cli_run["out"] / "stages" / "evaluate.json").read_text())
    report = json.loads((tiny_cli_run["out"] / "report.json").read_text())
    score = next(s for s in evaluation["splits"] if s["method"] == evaluation["primary"] and s["split"] == "val")
    folder = exports / "renders" / "novel_view" / "val"
    names = sorted(p.stem for p in folder.glob("*.png"))
    assert names == sorted(f["item_id"] for f in score["frames"])
    with np.load(folder / "metrics_dict.npz", allow_pickle=False) as metrics:
        assert list(metrics["frame_name"]) == [f["item_id"] for f in score["frames"]]
        for key in ("psnr", "ssim", "mpsnr", "mssim"):
            expected = [np.nan if f["metrics"][key] is None else f["metrics"][key] for f in score["frames"]]
            np.testing.assert_array_equal(metrics[key], expected)
    mean = json.loads((folder / "mean_metrics_dict.json").read_text())
    dycheck = [k for k in DYCHECK_KEYS if k in mean]
    assert {"psnr", "ssim", "mpsnr", "mssim"} <= set(dycheck) and list(mean)[:len(dycheck)] == dycheck
    assert mean == {k: score["mean"].get(k) for k in mean}
    image = read_png(folder / f"{names[0]}.png")
    assert image.shape == (score["height"], score["width"], 3)

    result = pastel("eval", folder, tiny_scene, "--protocol", evaluation["protocol"], "--factor",
                    report["params"]["ingest"]["factor"], "--json", env_extra=tiny_cli_run["env"],
                    cwd=tiny_cli_run["root"])
    assert result.returncode == 0, result.stderr[-2000:]
    scored = json.loads(result.stdout)
    assert [f["item_id"] for f in scored["frames"]] == [f["item_id"] for f in score["frames"]]
    for back, frame in zip(scored["frames"], score["frames"], strict=True):
        assert {k: back[k] for k in frame["metrics"]} == frame["metrics"]
    assert scored["mean"] == score["mean"]


def test_trajectory_videos_are_h264_mp4(tiny_cli_run, exports):
    plan = json.loads((tiny_cli_run["out"] / "stages" / "trajectory.json").read_text())
    for record in plan["trajectories"]:
        path = exports / "videos" / f"trajectory-{record['index']}.mp4"
        assert b"avc1" in path.read_bytes()[:4096]  # +faststart: the index, with its H.264 entry, comes first
        assert len(read_video(path)) == len(record["source_frames"])


def test_pastel_export_of_a_run_folder_copied_without_its_store(tiny_cli_run, exports, tmp_path):
    run = tmp_path / "copied-run"
    shutil.copytree(tiny_cli_run["out"], run, ignore=shutil.ignore_patterns("exports"))
    result = pastel("export", run, "--to", tmp_path / "out", "--json", env_extra=tiny_cli_run["env"],
                    cwd=tiny_cli_run["root"])
    assert result.returncode == 0, result.stderr[-2000:]
    written = json.loads(result.stdout)["exports"]
    for kind in ("splat_ply", "scene4d", "novel_view_val", "transforms", "colmap"):
        assert (tmp_path / "out" / written[kind]).exists(), kind
    for name in ("splat.ply", "scene4d.npz", "renders/novel_view/val/metrics_dict.npz", "transforms.json"):
        assert (tmp_path / "out" / name).read_bytes() == (exports / name).read_bytes(), name

    store = tiny_cli_run["work"] / "store"
    moved = tmp_path / "moved-store"
    report = json.loads((run / "report.json").read_text())
    report["store_root"] = str(tmp_path / "gone")
    (run / "report.json").write_text(json.dumps(report))
    result = pastel("export", run, "--to", tmp_path / "out2", env_extra=tiny_cli_run["env"], cwd=tiny_cli_run["root"])
    assert result.returncode != 0 and "gone" in result.stderr and "--store" in result.stderr
    moved.symlink_to(store, target_is_directory=True)
    result = pastel("export", run, "--to", tmp_path / "out2", "--store", moved, env_extra=tiny_cli_run["env"],
                    cwd=tiny_cli_run["root"])
    assert result.returncode == 0, result.stderr[-2000:]
    assert (tmp_path / "out2" / "splat.ply").read_bytes() == (exports / "splat.ply").read_bytes()
