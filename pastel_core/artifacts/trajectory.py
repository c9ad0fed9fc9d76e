"""Manifest of the trajectory stage (paper, Sec. 3.2)."""

from typing import Literal

from pydantic import BaseModel, ConfigDict, Field

from pastel_core.artifacts.models import ArtifactRef

_FROZEN = ConfigDict(frozen=True, extra="forbid")


class CoverageReport(BaseModel):
    """Coverage of one set of trajectories, as fractions of the sphere (4 pi sr)."""

    model_config = _FROZEN
    observed_fraction: float = Field(description="Sphere observed by the input frames.")
    new_fraction: float = Field(description="Sphere newly seen by the union of all trajectories' views.")
    per_trajectory_new_fraction: tuple[float, ...] = Field(description="Newly seen sphere, per trajectory.")
    redundancy: float = Field(description="Sum of per-trajectory new fractions over the union's (1 = no overlap).")
    mean_pairwise_iou: float = Field(description="Mean IoU of two trajectories' new regions (0 = disjoint).")


class TrajectoryRecord(BaseModel):
    """One planned trajectory of L novel views."""

    model_config = _FROZEN
    index: int = Field(ge=0, description="Trajectory index m - 1.")
    direction_uv: tuple[float, float] | None = Field(description="d_m in panorama pixel space; None for random ones.")
    start_frame: int | None = Field(description="Start camera c_m (input frame index), when the planner has one.")
    source_frames: tuple[int, ...] = Field(description="Input frame t_l that step l shows.")
    cam_from_world: ArtifactRef = Field(description="npy float64 [L, 4, 4], OpenCV, world metres.")
    intrinsics: ArtifactRef = Field(description="npy float64 [L, 3, 3] at the scene's factor.")
    width_px: int = Field(gt=0, description="Novel view width.")
    height_px: int = Field(gt=0, description="Novel view height.")


class TrajectoryArtifact(BaseModel):
    """The novel-view trajectories of a scene and their coverage."""

    model_config = _FROZEN
    schema_version: Literal[1] = 1
    method: str = Field(description="Planner: panorama, linear or cartesian-topk.")
    centre_in_world: tuple[float, float, float] = Field(description="Spherical centre P^c the views look at.")
    alpha_deg: float = Field(description="Angular step alpha.")
    trajectories: tuple[TrajectoryRecord, ...] = Field(description="The M trajectories.")
    coverage: CoverageReport = Field(description="Coverage of this plan.")
    baseline_coverage: dict[str, CoverageReport] = Field(description="Coverage of the other planners, same scene.")
    planning_seconds: float = Field(ge=0, description="Time of the planner alone (no coverage, no figures).")
    figures: dict[str, ArtifactRef] = Field(description="PNG figures: panorama, coverage, top_view.")

    def refs(self) -> list[ArtifactRef]:
        out = [r for t in self.trajectories for r in (t.cam_from_world, t.intrinsics)]
        return out + list(self.figures.values())
