"""Nightly benchmarks: tonight's dataset means against the previous night's
record and the paper's table, with regressions flagged beyond a tolerance.

Records live in ``HISTORY/<dataset>-<preset>/<UTC time>.json``; the previous
night is the newest record there before tonight's.

Each benchmark dataset pins what its paper table used (``DATASETS``): the
scenes, the evaluation protocol and the resolution. A night scores the pinned
scenes it finds in the root (all of the root's scenes when it holds none of
them), and its record says whether its means are comparable with the table,
and if not why: scenes missing, failed or not the table's, another
resolution or protocol.
"""

import hashlib
import json
from dataclasses import dataclass
from pathlib import Path

from pastel_core.artifacts.jobs import BenchmarkRecord, DatasetSummary, MetricComparison, Metrics, SceneStatus
from pastel_core.errors import ArtifactError
from pastel_core.evaluate.protocols import get_protocol
from pastel_core.evaluate.table import format_metric
from pastel_core.jobs.dataset import HEADLINE, LOWER_IS_BETTER, discover_scenes
from pastel_core.jobs.paper import PUBLISHED


@dataclass(frozen=True)
class BenchmarkDataset:
    """What the paper's table of a dataset used, which a night must match to be compared with it."""

    name: str
    protocol: str | None  # the evaluation protocol (evaluate.protocol; None: the scene's own, auto)
    factor: int | None  # the ingest factor that gives the table's resolution (None: the preset's)
    scenes: tuple[str, ...]  # the table's scenes (empty: no table)
    table: str | None  # which table of the paper


#: The seven DyCheck iPhone sequences with multi-camera validation views (the ones with covisibility masks,
#: which Table 1's masked columns need; the scenes MoSca and Shape of Motion report).
DYCHECK_SCENES = ("apple", "block", "paper-windmill", "space-out", "spin", "teddy", "wheel")
#: Kubric-4D's test scenes scn02900-scn02919 (GCD's ``kubric_test20``, which CogNVS reports and Table 2
#: compares with).
KUBRIC4D_SCENES = tuple(f"scn{i:05d}" for i in range(2900, 2920))
#: The seven Nvidia Dynamic Scenes of DynamicNeRF's evaluation (the supplementary Nvidia table's rows).
NVIDIA_SCENES = ("Balloon1", "Balloon2", "Jumping", "Playground", "Skating", "Truck", "Umbrella")

DATASETS: dict[str, BenchmarkDataset] = {
    "dycheck": BenchmarkDataset("dycheck", "dycheck", 2, DYCHECK_SCENES, "Table 1 (DyCheck iPhone)"),
    "kubric4d": BenchmarkDataset("kubric4d", "kubric4d", 1, KUBRIC4D_SCENES, "Table 2 (Kubric-4D)"),
    "nsff": BenchmarkDataset("nsff", "nvidia", 2, NVIDIA_SCENES, "the supplementary Nvidia table"),
    "synthetic": BenchmarkDataset("synthetic", None, None, (), None),
}


def benchmark_overrides(dataset: BenchmarkDataset) -> dict[str, object]:
    """The parameters a night of ``dataset`` sets on top of its preset: the table's protocol and factor."""
    out: dict[str, object] = {}
    if dataset.protocol is not None:
        out["evaluate.protocol"] = dataset.protocol
    if dataset.factor is not None:
        out["ingest.factor"] = dataset.factor
    return out


def get_dataset(name: str) -> BenchmarkDataset:
    if name not in DATASETS:
        raise ValueError(f"unknown benchmark dataset {name!r}; expected one of {', '.join(DATASETS)}")
    return DATASETS[name]


def benchmark_scenes(dataset: BenchmarkDataset, root: Path, only: tuple[str, ...]) -> tuple[str, ...]:
    """The scenes a night runs: ``only`` when given, else the table's scenes the root holds, else (none of
    them there) every scene of the root (empty tuple)."""
    if only or not dataset.scenes:
        return tuple(only)
    present = {p.name for p in discover_scenes(root)}
    return tuple(s for s in dataset.scenes if s in present)


def not_comparable(dataset: BenchmarkDataset, summary: DatasetSummary) -> tuple[str, ...]:
    """Why the night's means are not comparable with the paper's table (empty: they are)."""
    if dataset.table is None or dataset.protocol is None or dataset.name not in PUBLISHED:
        return (f"the paper publishes no table for {dataset.name}",)
    reasons = []
    names = [o.scene for o in summary.scenes]
    missing = [s for s in dataset.scenes if s not in names]
    if missing:
        reasons.append(f"{len(missing)} of the table's {len(dataset.scenes)} scenes were not run "
                       f"({', '.join(missing)})")
    extra = [s for s in names if s not in dataset.scenes]
    if extra:
        reasons.append(f"{len(extra)} scenes are not the table's ({', '.join(extra)})")
    if summary.failed:
        reasons.append(f"{len(summary.failed)} scenes failed ({', '.join(o.scene for o in summary.failed)})")
    protocol = get_protocol(dataset.protocol)
    for o in summary.scenes:
        facts = o.evaluated_as
        if o.status is not SceneStatus.COMPLETED or facts is None:
            continue
        if facts.protocol != protocol.name:
            reasons.append(f"{o.scene} was scored under the {facts.protocol} protocol, the table under "
                           f"{protocol.name}")
        elif protocol.resolution is not None and (facts.width, facts.height) != protocol.resolution:
            reasons.append(f"{o.scene} was evaluated at {facts.width}x{facts.height}, the table at "
                           f"{protocol.resolution[0]}x{protocol.resolution[1]}")
    return tuple(reasons)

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
    pinned = get_dataset(dataset)
    return BenchmarkRecord(
        dataset=dataset, preset=preset, params_digest=params_digest(params_json), pastel_version=version,
        started_at=started_at, summary=summary,
        comparison=compare(summary.mean_metrics, prev_metrics, PUBLISHED.get(dataset), tolerance),
        previous=str(previous[0]) if previous else None, tolerance=tolerance, paper_table=pinned.table,
        protocol=pinned.protocol, paper_scenes=pinned.scenes,
        resolution=None if pinned.protocol is None else get_protocol(pinned.protocol).resolution,
        not_comparable=not_comparable(pinned, summary), prior_backend=params_json.get("prior", {}).get("backend"),
    )


def comparability_lines(record: BenchmarkRecord) -> list[str]:
    """What the paper column is compared with, and whether the comparison holds (Markdown)."""
    if record.paper_table is None:
        return [f"The paper publishes no table for {record.dataset!r}."]
    size = f" at {record.resolution[0]}x{record.resolution[1]}" if record.resolution else ""
    lines = [f"Paper column: {record.paper_table}, protocol {record.protocol}{size}, "
             f"{len(record.paper_scenes)} scenes; renders of the 4D scene alone (no panorama background), as the "
             f"paper renders. Tonight: preset {record.preset}, prior backend "
             f"{record.prior_backend or 'unknown'} (the paper: TrajectoryCrafter)."]
    if record.not_comparable:
        lines += ["", "**Not comparable with the paper's table:** " + "; ".join(record.not_comparable) + ". "
                  "The paper's numbers are shown for reference only."]
    return lines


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
    lines += [""] + comparability_lines(record)
    vs = "vs paper (not comparable)" if record.not_comparable else "vs paper"
    lines += ["", f"| metric | tonight | previous | change | paper | {vs} | flag |", "|---|---|---|---|---|---|---|"]
    for c in record.comparison:
        flag = f"**REGRESSION** (tolerance {record.tolerance.get(c.metric, 0)})" if c.regression else ""
        lines.append(f"| {c.metric} | {format_metric(c.current, c.metric)} | {format_metric(c.previous, c.metric)} | "
                     f"{format_metric(c.change, c.metric, True)} | {format_metric(c.paper, c.metric)} | "
                     f"{format_metric(c.vs_paper, c.metric, True)} | {flag} |")
    return "\n".join(lines) + "\n"
