"""The tiny scene's report.html in headless Chromium, as a reader opens it from disk: every picture
loads, nothing is fetched from the network, the numbers are report.json's, and it looks like a page."""

import json

import numpy as np
import pytest
from PIL import Image

from pastel_core.evaluate.table import format_metric
from tests.report.browser import unavailable, view_page

pytestmark = pytest.mark.skipif(unavailable() is not None, reason=str(unavailable()))


def test_the_scene_report_in_chromium(tiny_cli_run, tmp_path):
    run = tiny_cli_run["out"]
    shot = tmp_path / "report.png"
    view = view_page(run / "report.html", screenshot=shot)
    assert not view.refused and not view.failed and not view.console_errors, view
    assert len(view.images) >= 8 + 3 + 8
    assert all(i["ok"] for i in view.images), [i for i in view.images if not i["ok"]]
    trajectories = json.loads((run / "stages" / "trajectory.json").read_text())["trajectories"]
    assert len(view.videos) == len(trajectories) and all(v["src"].endswith(".mp4") for v in view.videos)
    assert all(v["ok"] for v in view.videos), view.videos  # H.264 that Chromium decodes: readyState >= 2

    report = json.loads((run / "report.json").read_text())
    headline = {m["key"]: m for m in view.metrics if m["headline"]}
    assert set(headline) == set(report["metrics"])
    table = {m["key"]: m for m in view.metrics if m["method"] == "pastel" and m["split"] == "val"}
    assert table and set(table) <= set(headline)
    for key, value in report["metrics"].items():
        for shown in [headline[key]] + ([table[key]] if key in table else []):
            assert shown["shown"] == format_metric(value, key), key
            assert (float(shown["value"]) if shown["value"] else None) == value, key

    with Image.open(shot) as image:
        pixels = np.asarray(image.convert("RGB"))
    assert pixels.shape[1] == 1280 and pixels.shape[0] > 3000  # every section laid out, not one screen
    assert pixels.std() > 20  # pictures, not a blank page


def test_the_dataset_report_in_chromium(tiny_cli_run, tmp_path):
    """A dataset page built from a summary of the tiny run and one failed scene: the thumbnail loads,
    the link opens the scene's page, the failure is shown with its reason."""
    from pastel_core.artifacts.jobs import DatasetSummary, SceneOutcome, SceneStatus
    from pastel_core.artifacts.report import RunReport
    from pastel_core.jobs.dataset import mean_over_scenes, outcome_from_report
    from pastel_core.report.dataset import write_dataset_report

    run = tiny_cli_run["out"]
    good = outcome_from_report(RunReport.model_validate_json((run / "report.json").read_text()), run, run, 1.0)
    bad = SceneOutcome(scene="broken", scene_root="/data/broken", status=SceneStatus.FAILED, seconds=0.2,
                       run_dir=str(tmp_path / "broken"), failed_stage="ingest", error="SceneError: no rgb/")
    summary = DatasetSummary(root="/data", started_at="2026-12-17T00:00:00+00:00", seconds=2.0,
                             scenes=(good, bad), mean_metrics=mean_over_scenes([good, bad]))
    page = write_dataset_report(tmp_path, summary)
    view = view_page(page)
    assert not view.refused and not view.failed and not view.console_errors, view
    assert len(view.images) == 1 and view.images[0]["ok"]
    scene_link = next(link for link in view.links if link.endswith("report.html"))
    assert (tmp_path / scene_link).resolve() == (run / "report.html").resolve()
    html = page.read_text()
    assert "SceneError: no rgb/" in html and "1/2 completed" in html
    means = {m["key"]: m for m in view.metrics if m["scene"] == ""}
    assert means["psnr"]["shown"] == format_metric(good.metrics["psnr"], "psnr")
