"""Dataset discovery and the summary table."""

import pytest

from pastel_core.artifacts.jobs import SceneOutcome, SceneStatus
from pastel_core.errors import SceneError
from pastel_core.jobs.dataset import discover_scenes, mean_over_scenes, select_scenes


def test_discover(tmp_path, tiny_scene):
    assert discover_scenes(tiny_scene) == [tiny_scene.resolve()]  # a scene is a dataset of one
    for name in ("b", "a", ".hidden", "_skip"):
        (tmp_path / name).mkdir()
    (tmp_path / "notes.txt").write_text("x")
    assert [p.name for p in discover_scenes(tmp_path)] == ["a", "b"]
    with pytest.raises(SceneError, match="dataset root does not exist"):
        discover_scenes(tmp_path / "nope")
    with pytest.raises(SceneError, match="no scenes in the dataset root"):
        discover_scenes(tmp_path / "a")
    scenes = discover_scenes(tmp_path)
    assert [p.name for p in select_scenes(scenes, ("b",), tmp_path)] == ["b"]
    with pytest.raises(SceneError, match="no scene named c"):
        select_scenes(scenes, ("c",), tmp_path)


def test_mean_skips_failed_and_missing():
    def outcome(status, metrics):
        return SceneOutcome(scene="s", scene_root="/s", status=status, seconds=1, run_dir="r", metrics=metrics)

    rows = [outcome(SceneStatus.COMPLETED, {"psnr": 20.0, "lpips": None}),
            outcome(SceneStatus.COMPLETED, {"psnr": 22.0, "lpips": 0.3}),
            outcome(SceneStatus.FAILED, {"psnr": 0.0})]
    assert mean_over_scenes(rows) == {"psnr": 21.0, "lpips": 0.3}


def test_the_summary_says_which_scenes_cameras_to_distrust():
    from pastel_core.artifacts.jobs import DatasetSummary
    from pastel_core.artifacts.models import CameraCheck
    from pastel_core.jobs.dataset import summary_markdown

    def check(median, used):
        relative = median / 480
        return CameraCheck(residual_px=(median,), median_px=median, relative=relative, max_relative=0.005,
                           used_fraction=used, min_used_fraction=0.3, trusted=relative <= 0.005 and used >= 0.3)

    scenes = [SceneOutcome(scene=name, scene_root=f"/{name}", status=SceneStatus.COMPLETED, seconds=1, run_dir="r",
                           metrics={"holdout_psnr": 25.0}, camera_check=c)
              for name, c in (("good", check(0.4, 0.9)), ("drifting", check(9.0, 0.9)), ("masked", check(0.4, 0.1)),
                              ("dycheck", None))]
    text = summary_markdown(DatasetSummary(root="/d", started_at="now", seconds=4, scenes=tuple(scenes),
                                           mean_metrics={"holdout_psnr": 25.0}))
    table = [line for line in text.splitlines() if line.startswith("|")]
    header = [c.strip() for c in table[0].strip("|").split("|")]
    rows = {line.split("|")[1].strip(): [c.strip() for c in line.strip("|").split("|")] for line in table[2:]}
    assert "holdout_psnr" in header and all(len(r) == len(header) for r in rows.values())  # the mean row too
    cameras = {name: rows[name][header.index("cameras")] for name in ("good", "drifting", "masked", "dycheck")}
    assert cameras == {"good": "ok (0.40 px, 90% measured)", "drifting": "DISTRUST (9.00 px, 90% measured)",
                       "masked": "DISTRUST (0.40 px, 10% measured)", "dycheck": ""}
    assert rows["**mean**"][header.index("holdout_psnr")] == "25.00"
