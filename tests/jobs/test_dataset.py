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
