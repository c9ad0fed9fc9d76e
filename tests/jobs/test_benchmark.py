"""Benchmark comparisons: regressions by direction and tolerance, the history folder."""

import pytest

from pastel_core.artifacts.jobs import DatasetSummary
from pastel_core.errors import ArtifactError
from pastel_core.jobs.benchmark import DEFAULT_TOLERANCE, benchmark_markdown, compare, make_record, previous_record
from pastel_core.jobs.paper import PUBLISHED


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
