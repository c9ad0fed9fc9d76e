"""Prefect events for what a finished job's state does not say: a dataset job ends Completed with its
partial results written even when scenes failed (one bad scene never stops the others), and a benchmark
night ends Completed even when a metric regressed. Each failed scene and each regressed metric emits one
event that an automation can act on (docs/jobs.md, deploy/automations.yaml):

``pastel.scene.failed``
    resource ``pastel.scene.<dataset>.<scene>``; payload: the stage that failed, the one-line error, the
    run folder.
``pastel.benchmark.regression``
    resource ``pastel.benchmark.<dataset>.<preset>``; payload: the metric, tonight's and the previous
    night's means, the tolerance, the record compared against.

Emitted inside the flow run, so Prefect relates each event to that run (and its deployment) as well.
"""

from pathlib import Path

from prefect.events import emit_event

from pastel_core.artifacts.jobs import BenchmarkRecord, DatasetSummary, SceneStatus

SCENE_FAILED = "pastel.scene.failed"
BENCHMARK_REGRESSION = "pastel.benchmark.regression"


def _label(text: str) -> str:
    """A name usable inside a resource id (dots separate its parts)."""
    return "".join(c if c.isalnum() or c in "-_" else "_" for c in text) or "_"


def emit_scene_failures(summary: DatasetSummary) -> int:
    """One ``pastel.scene.failed`` per failed scene of ``summary``; returns how many."""
    dataset = Path(summary.root).name
    failed = [o for o in summary.scenes if o.status is SceneStatus.FAILED]
    for outcome in failed:
        emit_event(
            event=SCENE_FAILED,
            resource={"prefect.resource.id": f"pastel.scene.{_label(dataset)}.{_label(outcome.scene)}",
                      "prefect.resource.name": outcome.scene, "pastel.dataset": summary.root},
            payload={"scene": outcome.scene, "scene_root": outcome.scene_root, "stage": outcome.failed_stage,
                     "error": outcome.error, "run_dir": outcome.run_dir},
        )
    return len(failed)


def emit_regressions(record: BenchmarkRecord) -> int:
    """One ``pastel.benchmark.regression`` per regressed metric of ``record``; returns how many."""
    for c in record.regressions:
        emit_event(
            event=BENCHMARK_REGRESSION,
            resource={"prefect.resource.id": f"pastel.benchmark.{_label(record.dataset)}.{_label(record.preset)}",
                      "prefect.resource.name": f"{record.dataset} benchmark ({record.preset})",
                      "pastel.dataset": record.summary.root},
            payload={"metric": c.metric, "current": c.current, "previous": c.previous, "change": c.change,
                     "tolerance": record.tolerance.get(c.metric), "previous_record": record.previous,
                     "started_at": record.started_at},
        )
    return len(record.regressions)
