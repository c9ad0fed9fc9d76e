"""Benchmark comparisons: regressions by direction and tolerance, the history folder, and whether a night is
comparable with the paper's table (its scenes, protocol and resolution)."""

import pytest

from pastel_core.artifacts.evaluate import EvaluatedAs
from pastel_core.artifacts.jobs import DatasetSummary, SceneOutcome, SceneStatus
from pastel_core.errors import ArtifactError
from pastel_core.evaluate.protocols import get_protocol
from pastel_core.jobs.benchmark import (
    DATASETS,
    DEFAULT_TOLERANCE,
    DYCHECK_SCENES,
    benchmark_markdown,
    benchmark_overrides,
    benchmark_scenes,
    compare,
    make_record,
    previous_record,
)
from pastel_core.jobs.paper import PUBLISHED
from pastel_core.params import ReconstructParams, with_overrides


def test_regression_direction_and_tolerance():
    now = {"psnr": 20.0, "lpips": 0.30, "ssim": 0.700}
    before = {"psnr": 20.5, "lpips": 0.25, "ssim": 0.705}
    by_key = {c.metric: c for c in compare(now, before, PUBLISHED["dycheck"], DEFAULT_TOLERANCE)}
    assert by_key["psnr"].regression and by_key["psnr"].change == pytest.approx(-0.5)
    assert by_key["lpips"].regression  # lower is better: 0.25 -> 0.30 is worse
    assert not by_key["ssim"].regression  # 0.005 worse, within 0.01
    assert by_key["psnr"].paper == 18.54
    better = {c.metric: c for c in compare(before, now, None, DEFAULT_TOLERANCE)}
    assert not any(c.regression for c in better.values())
    first = compare(now, None, None, DEFAULT_TOLERANCE)
    assert all(c.previous is None and not c.regression for c in first)


def test_history_and_markdown(tmp_path):
    summary = DatasetSummary(root="/d", started_at="t", seconds=1.0, scenes=(), mean_metrics={"psnr": 20.0})
    assert previous_record(tmp_path / "none") is None
    first = make_record("dycheck", "default", {"a": 1}, "0.1.0", "2026-12-13T03:00:00+00:00", summary, None,
                        DEFAULT_TOLERANCE)
    (tmp_path / "20261213T030000.000000Z.json").write_text(first.model_dump_json())
    (tmp_path / "20261212T030000.000000Z.json").write_text("{}")  # older, never read
    path, prev = previous_record(tmp_path)
    assert path.name.startswith("20261213") and prev.summary.mean_metrics["psnr"] == 20.0
    worse = summary.model_copy(update={"mean_metrics": {"psnr": 19.0}})
    tonight = make_record("dycheck", "default", {"a": 2}, "0.1.0", "t2", worse, (path, prev), DEFAULT_TOLERANCE)
    assert [c.metric for c in tonight.regressions] == ["psnr"]
    text = benchmark_markdown(tonight, prev)
    assert "**REGRESSION**" in text and "different parameters" in text and "18.54" in text
    (tmp_path / "20261214T030000.000000Z.json").write_text("{broken")
    with pytest.raises(ArtifactError, match="20261214T030000.000000Z.json: not a valid benchmark record"):
        previous_record(tmp_path)


def _night(names, size=(360, 480), protocol="dycheck", failed=()):
    outcomes = tuple(
        SceneOutcome(scene=n, scene_root=f"/d/{n}", status=SceneStatus.FAILED if n in failed else SceneStatus.COMPLETED,
                     seconds=1.0, run_dir=f"/runs/{n}", metrics={"psnr": 20.0},
                     evaluated_as=EvaluatedAs(protocol=protocol, split="val", width=size[0], height=size[1]))
        for n in names)
    return DatasetSummary(root="/d", started_at="t", seconds=1.0, scenes=outcomes, mean_metrics={"psnr": 20.0})


def test_the_tables_scenes_at_its_resolution_are_comparable():
    record = make_record("dycheck", "default", {"prior": {"backend": "panorama"}}, "0.1.0", "t",
                         _night(DYCHECK_SCENES), None, DEFAULT_TOLERANCE)
    assert record.not_comparable == () and record.paper_scenes == DYCHECK_SCENES
    text = benchmark_markdown(record, None)
    assert "Table 1 (DyCheck iPhone), protocol dycheck at 360x480, 7 scenes" in text
    assert "prior backend panorama" in text and "Not comparable" not in text


def test_a_small_synthetic_scene_is_not_put_beside_the_paper_without_saying_so():
    record = make_record("dycheck", "smoke", {}, "0.1.0", "t", _night(["tiny-seed0"], size=(32, 24)), None,
                         DEFAULT_TOLERANCE)
    reasons = " | ".join(record.not_comparable)
    assert "7 of the table's 7 scenes were not run" in reasons and "1 scenes are not the table's" in reasons
    assert "tiny-seed0 was evaluated at 32x24, the table at 360x480" in reasons
    text = benchmark_markdown(record, None)
    assert "**Not comparable with the paper's table:**" in text and "| vs paper (not comparable) |" in text
    assert "18.54" in text  # still shown, for reference


def test_missing_failed_and_other_protocol_scenes_are_named():
    names = DYCHECK_SCENES[:-1]
    record = make_record("dycheck", "default", {}, "0.1.0", "t", _night(names, failed=("apple",), protocol="som"),
                         None, DEFAULT_TOLERANCE)
    reasons = " | ".join(record.not_comparable)
    assert "1 of the table's 7 scenes were not run (wheel)" in reasons and "1 scenes failed (apple)" in reasons
    assert "block was scored under the som protocol, the table under dycheck" in reasons
    assert "apple was scored" not in reasons  # a failed scene has no metrics to compare
    synthetic = make_record("synthetic", "default", {}, "0.1.0", "t", _night(["a"]), None, DEFAULT_TOLERANCE)
    assert synthetic.not_comparable == ("the paper publishes no table for synthetic",)


def test_a_night_runs_the_tables_scenes_the_root_holds(tmp_path):
    for name in ("apple", "teddy", "extra"):
        (tmp_path / "full" / name).mkdir(parents=True)
    (tmp_path / "other" / "x").mkdir(parents=True)
    dycheck = DATASETS["dycheck"]
    assert benchmark_scenes(dycheck, tmp_path / "full", ()) == ("apple", "teddy")
    assert benchmark_scenes(dycheck, tmp_path / "full", ("extra",)) == ("extra",)
    assert benchmark_scenes(dycheck, tmp_path / "other", ()) == ()  # none of them: every scene
    assert benchmark_scenes(DATASETS["synthetic"], tmp_path / "full", ()) == ()


def test_every_datasets_protocol_and_factor_are_valid_parameters():
    for dataset in DATASETS.values():
        params = with_overrides(ReconstructParams(), benchmark_overrides(dataset))
        if dataset.protocol is not None:
            assert params.evaluate.protocol == dataset.protocol == get_protocol(dataset.protocol).name
        if dataset.table is not None:
            assert dataset.name in PUBLISHED and dataset.scenes
