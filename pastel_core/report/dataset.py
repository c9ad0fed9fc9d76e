"""``OUT/report.html`` of a dataset job (and of a nightly benchmark): one row per scene, linking to
each scene's own report, its failures, and the benchmark's comparison with the paper's table."""

import os
from pathlib import Path

from pastel_core.artifacts.jobs import BenchmarkRecord, DatasetSummary, SceneOutcome
from pastel_core.evaluate.table import format_metric
from pastel_core.jobs.benchmark import comparability_lines
from pastel_core.jobs.dataset import HEADLINE, LOWER_IS_BETTER, camera_cell
from pastel_core.report.render import Metric, render_page


def _link(target: Path, page_dir: Path) -> str | None:
    """``target`` relative to the page (POSIX), when it exists."""
    return Path(os.path.relpath(target, page_dir)).as_posix() if target.is_file() else None


def _metric(metrics: dict, key: str) -> Metric:
    return Metric(key, metrics.get(key), format_metric(metrics.get(key), key))


def _scene_row(o: SceneOutcome, page_dir: Path) -> dict:
    run_dir = Path(o.run_dir)
    return {"scene": o.scene, "status": o.status.value, "seconds": f"{o.seconds:.1f}", "cached": o.cached_stages,
            "report": _link(run_dir / "report.html", page_dir),
            "thumbnail": _link(run_dir / "report_files" / "thumbnail.png", page_dir),
            "metrics": [_metric(o.metrics, k) for k in HEADLINE],
            "cameras": camera_cell(o.camera_check),
            "distrust": o.camera_check is not None and not o.camera_check.trusted,
            "error": f"{o.failed_stage}: {o.error}" if o.failed_stage else (o.error or "")}


def _comparison(record: BenchmarkRecord) -> list[dict]:
    rows = []
    for c in record.comparison:
        better = (None if c.vs_paper is None or record.not_comparable
                  else (c.vs_paper < 0) == (c.metric in LOWER_IS_BETTER))
        rows.append({"metric": c.metric, "current": _metric({c.metric: c.current}, c.metric),
                     "previous": format_metric(c.previous, c.metric),
                     "change": format_metric(c.change, c.metric, signed=True),
                     "paper": format_metric(c.paper, c.metric),
                     "vs_paper": format_metric(c.vs_paper, c.metric, signed=True),
                     "vs_paper_class": "" if better is None else "good" if better else "bad",
                     "regression": f"regression (tolerance {record.tolerance.get(c.metric, 0)})"
                                   if c.regression else ""})
    return rows


def write_dataset_report(out_dir: Path, summary: DatasetSummary, benchmark: BenchmarkRecord | None = None) -> Path:
    """Write ``out_dir/report.html`` from the job's summary (and the night's record for a benchmark)."""
    out_dir = Path(out_dir)
    name = Path(summary.root).name
    context = {
        "title": f"pastel benchmark: {benchmark.dataset} ({benchmark.preset})" if benchmark else f"pastel: {name}",
        "summary": summary, "name": name, "columns": list(HEADLINE),
        "rows": [_scene_row(o, out_dir) for o in summary.scenes],
        "mean": [_metric(summary.mean_metrics, k) for k in HEADLINE],
        "failed": [{"scene": o.scene, "stage": o.failed_stage or "", "error": o.error or ""} for o in summary.failed],
        "benchmark": benchmark, "comparison": _comparison(benchmark) if benchmark else [],
        "paper_note": comparability_lines(benchmark)[0] if benchmark else "",
    }
    return render_page("dataset.html.j2", context, out_dir / "report.html")
