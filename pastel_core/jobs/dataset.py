"""A dataset job's scenes and its summary table."""

import math
from pathlib import Path
from typing import Literal

from pydantic import BaseModel, ConfigDict, Field, field_validator

from pastel_core.artifacts.evaluate import EvaluationArtifact
from pastel_core.artifacts.jobs import DatasetSummary, Metrics, SceneOutcome, SceneStatus
from pastel_core.artifacts.models import CameraCheck
from pastel_core.artifacts.report import RunReport, StageStatus
from pastel_core.errors import SceneError
from pastel_core.evaluate.table import format_metric
from pastel_core.scenes.casual import VIDEO_SUFFIXES
from pastel_core.scenes.source import detect_kind
from pastel_core.stages import require_stage

#: The headline metrics, in table order.
HEADLINE = ("psnr", "ssim", "lpips", "mpsnr", "mssim", "mlpips", "beyond_psnr", "beyond_psnr_unseen",
            "holdout_psnr", "holdout_psnr_static")
#: Metrics where lower is better.
LOWER_IS_BETTER = frozenset({"lpips", "mlpips", "beyond_lpips", "beyond_lpips_unseen"})


def discover_scenes(root: Path) -> list[Path]:
    """The scenes of a dataset root, by name: the root itself when it is one scene, else every non-hidden
    sub-folder and video file (a sub-folder that is not a valid scene fails on its own in the job, the
    others go on).

    Raises:
        SceneError: if ``root`` is not a folder or holds no sub-folder.
    """
    root = Path(root).resolve()
    if not root.is_dir():
        raise SceneError(root, "dataset root does not exist" if not root.exists() else "dataset root is not a folder")
    try:
        detect_kind(root)
        return [root]
    except SceneError:
        pass
    scenes = sorted(p for p in root.iterdir() if not p.name.startswith((".", "_"))
                    and (p.is_dir() or p.suffix.lower() in VIDEO_SUFFIXES))
    if not scenes:
        raise SceneError(root, "no scenes in the dataset root (expected one sub-folder or video file per scene)")
    return scenes


def confined_scene(scene: Path, root: Path) -> Path:
    """``scene`` resolved, when it lies inside the dataset ``root`` (a symbolic link out of it is an error)."""
    resolved = Path(scene).resolve()
    if not resolved.is_relative_to(Path(root).resolve()):
        raise SceneError(scene, f"symbolic link leaves the dataset root {Path(root).resolve()} (to {resolved})")
    return resolved


def headline_metrics(scores: EvaluationArtifact) -> Metrics:
    """The primary method's val means, and its beyond means as ``beyond_<key>``."""
    out: Metrics = {}
    for split in scores.splits:
        if split.method != scores.primary:
            continue
        prefix = "" if split.split == "val" else f"{split.split}_"
        out.update({f"{prefix}{k}": v for k, v in sorted(split.mean.items())})
    return out


def outcome_from_report(report: RunReport | None, scene: Path, run_dir: Path, seconds: float,
                        error: str | None = None) -> SceneOutcome:
    """A summary row from a scene's ``report.json`` (None: the run died before writing one)."""
    if report is None:
        return SceneOutcome(scene=scene.name, scene_root=str(scene), status=SceneStatus.FAILED, seconds=seconds,
                            run_dir=str(run_dir), error=error or "the run wrote no report")
    failed = next((s for s in report.stages if s.status is StageStatus.FAILED), None)
    return SceneOutcome(
        scene=report.scene, scene_root=report.scene_root,
        status=SceneStatus.FAILED if report.status == "failed" else SceneStatus.COMPLETED,
        seconds=report.seconds, run_dir=str(run_dir), failed_stage=failed.name if failed else None,
        error=(failed.error if failed else error) if report.status == "failed" else None,
        cached_stages=sum(s.cache_hit for s in report.stages), metrics=report.metrics,
        camera_check=report.camera_check, evaluated_as=report.evaluated_as,
    )


def mean_over_scenes(outcomes: list[SceneOutcome] | tuple[SceneOutcome, ...]) -> Metrics:
    """Each metric's mean over the completed scenes where it is defined."""
    keys = dict.fromkeys(k for o in outcomes for k in o.metrics)
    out: Metrics = {}
    for key in keys:
        values = [o.metrics[key] for o in outcomes
                  if o.status is SceneStatus.COMPLETED and o.metrics.get(key) is not None]
        out[key] = math.fsum(values) / len(values) if values else None
    return out


def camera_cell(check: CameraCheck | None) -> str:
    """A scene's camera self-check in a table cell: empty when the cameras came from the dataset."""
    if check is None:
        return ""
    figure = "no static pixel" if check.median_px is None else f"{check.median_px:.2f} px"
    return f"{'ok' if check.trusted else 'DISTRUST'} ({figure}, {check.used_fraction:.0%} measured)"


def summary_rows(summary: DatasetSummary) -> list[dict[str, str]]:
    """The summary as table rows (Prefect's table artifact, the Markdown file, the terminal)."""
    rows = []
    for o in summary.scenes:
        row = {"scene": o.scene, "status": o.status.value, "time (s)": f"{o.seconds:.1f}",
               "cached stages": str(o.cached_stages)}
        row.update({key: format_metric(o.metrics.get(key), key) for key in HEADLINE})
        row["cameras"] = camera_cell(o.camera_check)
        row["error"] = f"{o.failed_stage}: {o.error}" if o.failed_stage else (o.error or "")
        rows.append(row)
    return rows


def summary_markdown(summary: DatasetSummary) -> str:
    rows = summary_rows(summary)
    header = list(rows[0]) if rows else ["scene"]
    lines = [f"# Dataset job: {summary.root}", "",
             f"{len(summary.scenes) - len(summary.failed)} of {len(summary.scenes)} scenes completed in "
             f"{summary.seconds:.1f} s.", "",
             "| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(r[h].replace("|", "\\|") for h in header) + " |" for r in rows]
    if summary.scenes:
        lines += ["| **mean** | | | | " + " | ".join(format_metric(summary.mean_metrics.get(k), k) for k in HEADLINE)
                  + " | | |"]
    return "\n".join(lines) + "\n"


#: The global concurrency limit every pastel flow's heavy stages share by default (flows/limits.py).
HEAVY_LIMIT = "pastel-heavy"


class DatasetJobConfig(BaseModel):
    """How a dataset job runs its scenes (what it computes is ``ReconstructParams``)."""

    model_config = ConfigDict(frozen=True, extra="forbid")
    scenes_at_once: int = Field(2, ge=1, le=64, description="Scenes whose pipelines run at the same time.")
    heavy_at_once: int | None = Field(None, ge=1, le=64,
                                      description="Slots of the heavy-stage limit (one per GPU): the limit is set to "
                                                  "this many. None: it keeps its size (1 when this job creates it).")
    heavy_limit: str | None = Field(HEAVY_LIMIT, pattern=r"^[A-Za-z0-9:_.-]+$",
                                    description="The Prefect global concurrency limit the heavy stages (prior, fit, "
                                                "refine, render) take slots of, shared by every pastel flow of one "
                                                "Prefect server (one per machine or Docker host); created when "
                                                "missing. None: a limit private to this job (a Kubernetes pod's "
                                                "own GPUs).")
    only: tuple[str, ...] = Field((), description="Run only these scene names (empty: every scene of the root).")
    runner: Literal["thread", "process", "dask", "ray"] = Field(
        "thread", description="Where scenes run: threads of the flow's process, a local process pool, a Dask "
                              "cluster (prefect-dask) or a Ray cluster (prefect-ray). Every runner but thread needs "
                              "a Prefect server its workers share: the CLI starts one, a deployment has one.")
    workers: int = Field(0, ge=0, le=64, description="Worker processes of the process pool or of a local Dask / Ray "
                                                     "cluster (0: scenes_at_once); with --workers N alone the CLI "
                                                     "picks the process runner.")
    dask_address: str | None = Field(None, description="An existing Dask scheduler (tcp://host:8786); None: a local "
                                                       "cluster of `workers` processes on loopback.")
    ray_address: str | None = Field(None, description="An existing Ray cluster ('auto' or ray://head:10001); None: "
                                                      "a local Ray of `workers` CPUs.")
    until: str | None = Field(None, description="The last stage every scene runs (e.g. estimate: cameras only); "
                                                "None: every stage.")

    _a_stage = field_validator("until")(require_stage)

    @property
    def worker_count(self) -> int:
        return self.workers or self.scenes_at_once


def select_scenes(scenes: list[Path], only: tuple[str, ...], root: Path) -> list[Path]:
    """``scenes`` restricted to the names in ``only``; an unknown name is an error naming the root."""
    if not only:
        return scenes
    names = {p.name: p for p in scenes}
    missing = sorted(set(only) - set(names))
    if missing:
        raise SceneError(root, f"no scene named {', '.join(missing)} (found: {', '.join(sorted(names))})")
    return [names[n] for n in sorted(set(only))]
