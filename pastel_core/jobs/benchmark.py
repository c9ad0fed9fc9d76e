"""Nightly benchmarks: tonight's dataset means against the previous night's
record and the paper's table, with regressions flagged beyond a tolerance.

Records live in ``HISTORY/<dataset>-<preset>/<UTC time>.json``; the previous
night is the newest record there before tonight's.
"""

import hashlib
import json
from pathlib import Path

from pastel_core.artifacts.jobs import BenchmarkRecord, DatasetSummary, MetricComparison, Metrics
from pastel_core.errors import ArtifactError
from pastel_core.evaluate.table import format_metric
from pastel_core.jobs.dataset import HEADLINE, LOWER_IS_BETTER
from pastel_core.jobs.paper import PUBLISHED

#: Allowed worsening before a metric is flagged: dB for PSNR, absolute for SSIM and LPIPS.
DEFAULT_TOLERANCE: dict[str, float] = {
    "psnr": 0.2, "mpsnr": 0.2, "beyond_psnr": 0.2, "beyond_psnr_unseen": 0.2, "holdout_psnr": 0.2,
    "holdout_psnr_static": 0.2,
    "ssim": 0.01, "mssim": 0.01, "lpips": 0.01, "mlpips": 0.01,
}


def params_digest(params_json: dict) -> str:
    return hashlib.sha256(json.dumps(params_json, sort_keys=True).encode()).hexdigest()


def history_folder(history: Path, dataset: str, preset: str) -> Path:
    return Path(history) / f"{dataset}-{preset}"


def previous_record(folder: Path) -> tuple[Path, BenchmarkRecord] | None:
    """The newest readable record in ``folder`` (file names are sortable UTC times).

    Raises:
        ArtifactError: naming the file, if the newest record is not a valid record.
    """
    files = sorted(Path(folder).glob("*.json")) if Path(folder).is_dir() else []
    if not files:
        return None
    try:
        return files[-1], BenchmarkRecord.model_validate_json(files[-1].read_text())
    except ValueError as exc:
        raise ArtifactError(files[-1], f"not a valid benchmark record: {str(exc).splitlines()[0]}") from None


def compare(current: Metrics, previous: Metrics | None, paper: Metrics | None,
            tolerance: dict[str, float]) -> tuple[MetricComparison, ...]:
    """One comparison per headline metric; a regression is a worsening beyond the metric's tolerance."""
    out = []
    for key in HEADLINE:
        now, before = current.get(key), (previous or {}).get(key)
        change = now - before if now is not None and before is not None else None
        worse = None if change is None else (change if key in LOWER_IS_BETTER else -change)
        out.append(MetricComparison(
            metric=key, current=now, previous=before, paper=(paper or {}).get(key), change=change,
            regression=worse is not None and worse > tolerance.get(key, 0.0)))
    return tuple(out)


def make_record(dataset: str, preset: str, params_json: dict, version: str, started_at: str,
                summary: DatasetSummary, previous: tuple[Path, BenchmarkRecord] | None,
                tolerance: dict[str, float]) -> BenchmarkRecord:
    prev_metrics = previous[1].summary.mean_metrics if previous else None
    return BenchmarkRecord(
        dataset=dataset, preset=preset, params_digest=params_digest(params_json), pastel_version=version,
        started_at=started_at, summary=summary,
        comparison=compare(summary.mean_metrics, prev_metrics, PUBLISHED.get(dataset), tolerance),
        previous=str(previous[0]) if previous else None, tolerance=tolerance,
    )


def benchmark_markdown(record: BenchmarkRecord, previous: BenchmarkRecord | None) -> str:
    s = record.summary
    lines = [f"# Benchmark {record.dataset} ({record.preset}), {record.started_at}", "",
             f"{len(s.scenes) - len(s.failed)} of {len(s.scenes)} scenes completed in {s.seconds:.0f} s; "
             f"pastel {record.pastel_version}.", ""]
    if previous is None:
        lines.append("First record: nothing to compare with.")
    else:
        same = previous.params_digest == record.params_digest
        lines.append(f"Previous: {previous.started_at} (pastel {previous.pastel_version}"
                     f"{'' if same else '; **different parameters**, not directly comparable'}).")
    if s.failed:
        lines.append(f"**Failed scenes:** {', '.join(f'{o.scene} ({o.error})' for o in s.failed)}.")
    lines += ["", "| metric | tonight | previous | change | paper | vs paper | flag |", "|---|---|---|---|---|---|---|"]
    for c in record.comparison:
        flag = f"**REGRESSION** (tolerance {record.tolerance.get(c.metric, 0)})" if c.regression else ""
        lines.append(f"| {c.metric} | {format_metric(c.current, c.metric)} | {format_metric(c.previous, c.metric)} | "
                     f"{format_metric(c.change, c.metric, True)} | {format_metric(c.paper, c.metric)} | "
                     f"{format_metric(c.vs_paper, c.metric, True)} | {flag} |")
    if record.dataset not in PUBLISHED:
        lines += ["", f"The paper publishes no table for {record.dataset!r}."]
    return "\n".join(lines) + "\n"
