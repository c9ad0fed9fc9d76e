"""The run report (``OUT/report.json``): what each stage did, how long it
took, whether it came from the cache, and where its manifest is."""

import enum
from typing import Literal

from pydantic import BaseModel, ConfigDict, Field

from pastel_core.artifacts.evaluate import EvaluatedAs
from pastel_core.artifacts.models import CameraCheck

_FROZEN = ConfigDict(frozen=True, extra="forbid")


class StageStatus(enum.StrEnum):
    COMPLETED = "completed"
    CACHED = "cached"
    FAILED = "failed"


class StageRecord(BaseModel):
    """One stage of a run, as ``report.json`` lists it."""

    model_config = _FROZEN
    name: str = Field(description="Stage name.")
    status: StageStatus = Field(description="completed (ran), cached (reused) or failed.")
    seconds: float = Field(ge=0, description="Wall time of the stage, including cache look-up.")
    cache_hit: bool = Field(description="True if the result came from the cache.")
    manifest: str | None = Field(None, description="Path of the stage's manifest JSON, relative to the run folder.")
    code_version: str = Field(description="Digest of the stage's pastel_core code (part of its cache key).")
    error: str | None = Field(None, description="One-line reason when the stage failed.")
    queued_seconds: float = Field(0.0, ge=0, description="Part of the wall time spent waiting for a slot of the "
                                                         "heavy-stage concurrency limit (prior, fit, refine, "
                                                         "render).")
    compute_seconds: float = Field(0.0, ge=0, description="Part of the wall time spent in the stage's pastel_core "
                                                          "function (0 for a cache hit); the rest is orchestration.")
    peak_rss_gib: float | None = Field(None, ge=0, description="Peak resident memory (GiB) of the process while the "
                                                               "stage's pastel_core function ran (Linux; None for "
                                                               "a cache hit or elsewhere).")


class RunReport(BaseModel):
    """``OUT/report.json``: one scene's run."""

    model_config = _FROZEN
    schema_version: Literal[1] = 1
    scene: str = Field(description="Scene name.")
    scene_root: str = Field(description="Absolute path of the scene folder.")
    scene_fingerprint: str | None = Field(None, description="Content digest of the scene folder.")
    store_root: str = Field(description="Artifact store used by the run.")
    pastel_version: str = Field(description="pastel version that wrote the report.")
    started_at: str = Field(description="UTC start time, ISO 8601.")
    seconds: float = Field(ge=0, description="Wall time of the whole run.")
    status: Literal["completed", "failed"] = Field(description="Overall status.")
    stages: tuple[StageRecord, ...] = Field(description="Stages in pipeline order.")
    params: dict = Field(description="The ReconstructParams used, as JSON.")
    metrics: dict[str, float | None] = Field(
        default_factory=dict, description="Headline metrics of the primary method: its val means (DyCheck keys: "
                                          "psnr, ssim, lpips, mpsnr, mssim, mlpips), its beyond means prefixed "
                                          "beyond_ and its held-out-frame means prefixed holdout_.")
    until: str | None = Field(None, description="The last stage the run was asked for (``--until``); None = every "
                                                "stage.")
    exports: dict[str, str] = Field(
        default_factory=dict, description="What the run exported for other tools, by kind (transforms, colmap, "
                                          "images), as paths relative to the run folder.")
    camera_check: CameraCheck | None = Field(
        None, description="The residual-flow self-check of the estimated cameras (the estimate manifest's); "
                          "None when the cameras and depth came from the dataset.")
    evaluated_as: EvaluatedAs | None = Field(
        None, description="The protocol, split and image size of the headline metrics (None: not evaluated).")
