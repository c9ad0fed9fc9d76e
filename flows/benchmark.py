"""``benchmark``: the nightly DyCheck / Kubric-4D benchmark.

Runs a dataset with a fixed preset (and the protocol and factor of the
paper's table for it, on the table's scenes: ``jobs/benchmark.py``) through
``reconstruct_dataset``, then
compares the dataset means with the previous night's record and with the
paper's table, flags regressions beyond a tolerance, writes tonight's record
into the history folder, publishes the comparison as a Markdown artifact and
emits one ``pastel.benchmark.regression`` event per regressed metric.
Its deployment's cron schedule is in ``deploy/prefect.yaml``.
"""

import datetime as dt
import json
from pathlib import Path
from typing import Literal

from prefect import flow, get_run_logger
from prefect.artifacts import create_markdown_artifact

import pastel_core
from flows.dataset import reconstruct_dataset
from flows.events import emit_regressions
from flows.runner import publish_page
from pastel_core.artifacts.jobs import BenchmarkRecord
from pastel_core.fileio.atomic import atomic_write_text
from pastel_core.fileio.store import StoreSpec
from pastel_core.jobs.benchmark import (
    DEFAULT_TOLERANCE,
    benchmark_markdown,
    benchmark_overrides,
    benchmark_scenes,
    get_dataset,
    history_folder,
    make_record,
    previous_record,
)
from pastel_core.jobs.dataset import DatasetJobConfig
from pastel_core.jobs.presets import preset_params
from pastel_core.params import with_overrides
from pastel_core.report.dataset import write_dataset_report
from tasks.publish import artifact_key


@flow(name="benchmark", flow_run_name="benchmark-{dataset}-{preset}", validate_parameters=True, retries=1,
      retry_delay_seconds=60)
def benchmark(
    root: Path, out: Path, store: StoreSpec,
    dataset: Literal["dycheck", "kubric4d", "nsff", "synthetic"] = "dycheck",
    preset: str = "default",
    history: Path | None = None,
    tolerance: dict[str, float] | None = None,
    job: DatasetJobConfig = DatasetJobConfig(),  # noqa: B008
) -> BenchmarkRecord:
    """Tonight's record (also written to ``history/<dataset>-<preset>/<UTC time>.json``)."""
    logger = get_run_logger()
    pinned = get_dataset(dataset)
    params = with_overrides(preset_params(preset), benchmark_overrides(pinned), origin=f"the {dataset} benchmark")
    folder = history_folder(history or Path(out) / "history", dataset, preset)
    previous = previous_record(folder)
    now = dt.datetime.now(dt.UTC)
    scenes = benchmark_scenes(pinned, Path(root), job.only)
    if pinned.scenes and not job.only and not scenes:
        logger.warning("%s holds none of the %s table's scenes: running every scene, not comparable with the paper",
                       root, dataset)
    job = job.model_copy(update={"only": scenes})
    summary = reconstruct_dataset(root=root, out=Path(out) / "runs", store=store, params=params, job=job)
    record = make_record(dataset, preset, params.model_dump(mode="json"), pastel_core.__version__,
                         now.isoformat(timespec="seconds"), summary, previous,
                         {**DEFAULT_TOLERANCE, **(tolerance or {})})
    atomic_write_text(folder / f"{now.strftime('%Y%m%dT%H%M%S.%fZ')}.json",
                      json.dumps(record.model_dump(mode="json"), indent=2, sort_keys=True))
    markdown = benchmark_markdown(record, previous[1] if previous else None)
    atomic_write_text(Path(out) / "benchmark.md", markdown)
    create_markdown_artifact(markdown=markdown, key=artifact_key("benchmark", dataset, preset),
                             description=f"nightly {dataset} benchmark ({preset})")
    publish_page(lambda: write_dataset_report(Path(out), record.summary, record), f"{dataset} benchmark ({preset})",
                 artifact_key("benchmark", dataset, preset, "page"), store.results_url)
    for c in record.regressions:
        logger.warning("regression: %s %.4f -> %.4f", c.metric, c.previous, c.current)
    emit_regressions(record)
    return record
