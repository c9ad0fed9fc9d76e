"""Manifests of the jobs above one scene: a dataset run's summary, a nightly
benchmark's record, an ablation's table."""

import enum
from typing import Literal

from pydantic import BaseModel, ConfigDict, Field

from pastel_core.artifacts.evaluate import EvaluatedAs
from pastel_core.artifacts.models import CameraCheck

_FROZEN = ConfigDict(frozen=True, extra="forbid")

Metrics = dict[str, float | None]


class SceneStatus(enum.StrEnum):
    COMPLETED = "completed"
    FAILED = "failed"


class SceneOutcome(BaseModel):
    """One scene of a dataset job, as the summary table lists it."""

    model_config = _FROZEN
    scene: str = Field(description="Scene name (its folder's name).")
    scene_root: str = Field(description="Absolute path of the scene.")
    status: SceneStatus = Field(description="completed or failed.")
    seconds: float = Field(ge=0, description="Wall time of the scene's run.")
    run_dir: str = Field(description="The scene's run folder (report.json, stages/, metrics.md).")
    failed_stage: str | None = Field(None, description="The stage that failed, when one did.")
    error: str | None = Field(None, description="One-line reason of the failure.")
    cached_stages: int = Field(0, ge=0, description="Stages reused from the cache.")
    metrics: Metrics = Field(default_factory=dict, description="Headline metrics (see RunReport.metrics).")
    camera_check: CameraCheck | None = Field(None, description="The self-check of the estimated cameras (see "
                                                               "RunReport.camera_check).")
    evaluated_as: EvaluatedAs | None = Field(None, description="How the metrics were measured (see "
                                                               "RunReport.evaluated_as).")


class DatasetSummary(BaseModel):
    """``OUT/summary.json`` of ``reconstruct_dataset``."""

    model_config = _FROZEN
    schema_version: Literal[1] = 1
    root: str = Field(description="Dataset root.")
    started_at: str = Field(description="UTC start, ISO 8601.")
    seconds: float = Field(ge=0, description="Wall time of the job.")
    scenes: tuple[SceneOutcome, ...] = Field(description="One row per scene, in name order.")
    mean_metrics: Metrics = Field(default_factory=dict, description="Mean of each headline metric over the "
                                                                      "completed scenes that have it.")

    @property
    def failed(self) -> tuple[SceneOutcome, ...]:
        return tuple(s for s in self.scenes if s.status is SceneStatus.FAILED)


class MetricComparison(BaseModel):
    """One metric of a benchmark, against last night and against the paper."""

    model_config = _FROZEN
    metric: str = Field(description="Headline metric key (psnr, ssim, lpips, mpsnr, ...).")
    current: float | None = Field(description="Tonight's mean over the dataset.")
    previous: float | None = Field(None, description="The previous benchmark's mean (None: first run).")
    paper: float | None = Field(None, description="The paper's published number for the dataset (None: not "
                                                  "published).")
    change: float | None = Field(None, description="current - previous, in the metric's units.")
    regression: bool = Field(False, description="Worse than previous by more than the tolerance.")

    @property
    def vs_paper(self) -> float | None:
        """current - paper, in the metric's units (None when either is missing)."""
        return None if self.current is None or self.paper is None else self.current - self.paper


class BenchmarkRecord(BaseModel):
    """``history/<dataset>/<timestamp>.json``: one benchmark night."""

    model_config = _FROZEN
    schema_version: Literal[1] = 1
    dataset: str = Field(description="Benchmark name (dycheck, kubric4d, synthetic).")
    preset: str = Field(description="Fixed parameter preset the benchmark ran with.")
    params_digest: str = Field(description="SHA-256 of the parameters used (nights are comparable when equal).")
    pastel_version: str = Field(description="pastel version.")
    started_at: str = Field(description="UTC start, ISO 8601.")
    summary: DatasetSummary = Field(description="The dataset job's summary.")
    comparison: tuple[MetricComparison, ...] = Field(description="Each headline metric vs previous and paper.")
    previous: str | None = Field(None, description="File of the record compared against.")
    tolerance: dict[str, float] = Field(description="Allowed worsening per metric before it is a regression.")
    paper_table: str | None = Field(None, description="The paper's table the night is compared with (None: none).")
    protocol: str | None = Field(None, description="The evaluation protocol of that table, which the night used.")
    resolution: tuple[int, int] | None = Field(None, description="(W, H) of that table's evaluation images.")
    paper_scenes: tuple[str, ...] = Field((), description="The scenes of that table (empty: the root's scenes).")
    prior_backend: str | None = Field(None, description="The generative prior the night ran with.")
    not_comparable: tuple[str, ...] = Field(
        (), description="Why tonight's means are not comparable with the paper's table (empty: they are).")

    @property
    def regressions(self) -> tuple[MetricComparison, ...]:
        return tuple(c for c in self.comparison if c.regression)


class AblationRow(BaseModel):
    """One variant of an ablation table."""

    model_config = _FROZEN
    group: str = Field(description="Table: components, M, L, epsilon, depth noise, pose noise.")
    variant: str = Field(description="Row label, as in the paper.")
    overrides: dict[str, bool | int | float | str | None] = Field(description="Dotted parameter overrides of the row.")
    status: SceneStatus = Field(description="completed or failed.")
    error: str | None = Field(None, description="Why the variant failed.")
    run_dir: str = Field(description="The variant's run folder.")
    metrics: Metrics = Field(default_factory=dict, description="Headline metrics of the variant's run.")
    paper: Metrics = Field(default_factory=dict, description="The paper's row (DyCheck), where published.")
    reran: tuple[str, ...] = Field(description="Stages the variant computed (the others came from the cache).")


class AblationTable(BaseModel):
    """``OUT/ablation.json`` of ``ablate``."""

    model_config = _FROZEN
    schema_version: Literal[1] = 1
    scene: str = Field(description="Scene name.")
    rows: tuple[AblationRow, ...] = Field(description="Variants in table order.")
    orderings: tuple[str, ...] = Field(description="Each of the paper's orderings and whether this run reproduces "
                                                   "it.")
    markdown: str = Field(description="The tables, as Markdown.")
