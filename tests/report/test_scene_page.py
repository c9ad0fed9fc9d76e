"""report.html of a scene's run, read as a file: what it links, what it says, what it survives.

The browser test (test_browser.py) opens the same page in Chromium."""

import json
import shutil
from html.parser import HTMLParser
from pathlib import Path

import numpy as np
from PIL import Image

from pastel_core.artifacts.report import RunReport, StageRecord, StageStatus
from pastel_core.evaluate.table import SPLIT_COLUMNS, format_metric
from pastel_core.fileio.video import read_video
from pastel_core.report.scene import write_scene_report
from tests.helpers.cli import pastel


class _Page(HTMLParser):
    """Every src and href, every tag name, and each data-metric element's attributes and text."""

    def __init__(self) -> None:
        super().__init__()
        self.links: list[str] = []
        self.tags: set[str] = set()
        self.ids: set[str] = set()
        self.metrics: list[dict] = []
        self._open: dict | None = None
        self._where: dict = {}
        self._text: list[str] = []

    def handle_starttag(self, tag, attrs):
        attrs = dict(attrs)
        self.tags.add(tag)
        self.ids |= {attrs["id"]} if "id" in attrs else set()
        self.links += [attrs[k] for k in ("src", "href") if k in attrs]
        if tag == "table":
            self._where["split"] = attrs.get("data-split")
        if tag == "tr":
            self._where["method"] = attrs.get("data-method")
        if "data-metric" in attrs:
            self._open = {**attrs, **self._where}
            self._text = []

    def handle_data(self, data):
        self._text.append(data)

    def handle_endtag(self, tag):
        if self._open is not None:
            self.metrics.append({**self._open, "shown": "".join(self._text).strip()})
            self._open = None


def parse(path: Path) -> _Page:
    page = _Page()
    page.feed(path.read_text())
    return page


def test_every_link_is_a_file_beside_the_page(tiny_cli_run):
    run = tiny_cli_run["out"]
    page = parse(run / "report.html")
    assert "link" not in page.tags  # CSS inline
    scripts = [src for src in page.links if src.endswith(".js")]  # the 4D viewer: code and data, beside the page
    assert scripts == ["report_files/viewer-data.js", "report_files/viewer-scene.js", "report_files/viewer.js"]
    images = [src for src in page.links if src.endswith(".png")]
    assert len(images) >= 8 + 3 + 8, images  # input strip, panorama figures, loss curves, validation
    assert [src for src in page.links if src.endswith(".mp4")]  # the trajectories
    anchors = [link for link in page.links if link.startswith("#")]
    assert {a[1:] for a in anchors} <= page.ids and len(anchors) == 9  # the navigation bar
    for link in (link for link in page.links if not link.startswith("#")):
        assert "://" not in link and not link.startswith("/"), link
        assert (run / link).is_file(), link
        assert (run / link).resolve().is_relative_to(run.resolve()), link


def test_metric_values_are_those_of_report_json(tiny_cli_run):
    run = tiny_cli_run["out"]
    report = json.loads((run / "report.json").read_text())
    evaluation = json.loads((run / "stages" / "evaluate.json").read_text())
    page = parse(run / "report.html")
    headline = {m["data-metric"]: m for m in page.metrics if m.get("class") == "value"}
    assert set(headline) == set(report["metrics"]) and "beyond_psnr_unseen" in headline
    for key, value in report["metrics"].items():
        shown = headline[key]
        assert shown["shown"] == format_metric(value, key)
        assert (float(shown["data-value"]) if shown["data-value"] else None) == value, key
    cells = [m for m in page.metrics if m.get("class") == "num"]
    means = {(s["method"], s["split"], k): v for s in evaluation["splits"] for k, v in s["mean"].items()}
    shown = {(s["method"], s["split"], k) for s in evaluation["splits"] for _, k in SPLIT_COLUMNS[s["split"]]
             if k in s["mean"]}
    assert len(cells) == len(shown) == 4 * (6 + 6)  # four methods, val and beyond
    for cell in cells:
        value = means[cell["method"], cell["split"], cell["data-metric"]]
        assert cell["shown"] == format_metric(value, cell["data-metric"])
        assert (float(cell["data-value"]) if cell["data-value"] else None) == value


def test_trajectories_play_every_step_side_by_side(tiny_cli_run):
    run = tiny_cli_run["out"]
    plan = json.loads((run / "stages" / "trajectory.json").read_text())
    for t in plan["trajectories"]:
        movie = read_video(run / "report_files" / f"trajectory-{t['index']}.mp4")
        assert len(movie) == len(t["source_frames"])
        # warped | prior | rendered: three panels of the novel view's aspect, enlarged by a whole factor
        # (padded to even sizes for 4:2:0 chroma)
        k = movie.shape[1] // t["height_px"]
        assert movie.shape[1] - k * t["height_px"] <= 1
        assert movie.shape[2] - (3 * k * t["width_px"] + 2 * 4) in (0, 1)


def test_a_copied_run_folder_rebuilds_without_its_store(tiny_cli_run, tmp_path):
    copy = tmp_path / "copy"
    shutil.copytree(tiny_cli_run["out"], copy)
    report = json.loads((copy / "report.json").read_text())
    report["store_root"] = str(tmp_path / "gone")
    (copy / "report.json").write_text(json.dumps(report))
    shutil.rmtree(copy / "report_files")
    (copy / "report.html").unlink()
    result = pastel("report", copy)
    assert result.returncode == 0, result.stderr
    assert result.stdout.strip() == f"report: {copy.resolve() / 'report.html'}"
    html = (copy / "report.html").read_text()
    assert "is not on this machine" in html
    page = parse(copy / "report.html")
    assert all((copy / link).is_file() for link in page.links if not link.startswith("#"))
    assert "figures/trajectory-panorama.png" in page.links and "figures/fit-loss_curve.png" in page.links


def test_a_run_that_failed_at_once_still_has_a_page_and_names_escape(tmp_path):
    """A report.json and nothing else (ingest failed): every section says why it is empty; a scene
    name that looks like markup is shown, not run."""
    name = "<img src=x onerror=alert(1)>"
    record = StageRecord(name="ingest", status=StageStatus.FAILED, seconds=0.1, cache_hit=False,
                         code_version="0" * 16, error="SceneError: /data/x: no rgb/ folder")
    report = RunReport(scene=name, scene_root="/data/x", store_root=str(tmp_path / "store"), pastel_version="0",
                       started_at="2026-12-17T00:00:00+00:00", seconds=0.1, status="failed", stages=(record,),
                       params={})
    (tmp_path / "report.json").write_text(report.model_dump_json())
    html = write_scene_report(tmp_path).read_text()
    assert name not in html and "&lt;img src=x onerror=alert(1)&gt;" in html
    assert html.count("Not available: the ingest stage failed: SceneError: /data/x: no rgb/ folder.") == 1
    # the viewer, panorama, trajectories, validation and optimisation sections
    assert html.count("did not run: the ingest stage failed: SceneError: /data/x: no rgb/ folder.") == 5
    assert "<script" not in html  # no viewer without a rendered scene
    assert "No metrics" in html
    assert not [link for link in parse(tmp_path / "report.html").links if not link.startswith("#")]


def test_the_pictures_are_the_stored_arrays(tiny_cli_run):
    """The input strip shows the ingested frames themselves (whole-factor enlargement, no resampling)."""
    run = tiny_cli_run["out"]
    scene = json.loads((run / "stages" / "estimate.json").read_text())
    store = Path(json.loads((run / "report.json").read_text())["store_root"])
    rgb = np.load(store / scene["splits"]["train"]["rgb"]["path"])
    shown = np.asarray(Image.open(run / "report_files" / "input-0000.png").convert("RGB"))
    k = shown.shape[0] // rgb.shape[1]
    assert np.array_equal(shown[::k, ::k], rgb[0])
