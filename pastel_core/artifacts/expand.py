"""Manifest of the view-expansion stage (paper, Sec. 3.3)."""

from typing import Literal

from pydantic import BaseModel, ConfigDict, Field

from pastel_core.artifacts.models import ArtifactRef

_FROZEN = ConfigDict(frozen=True, extra="forbid")


class WarpedTrajectory(BaseModel):
    """One trajectory's warped video I_warped = I_static U I_moving."""

    model_config = _FROZEN
    index: int = Field(ge=0, description="Trajectory index m - 1, as in the trajectory artifact.")
    rgb: ArtifactRef = Field(description="npy uint8 [L, H, W, 3], 0 where invalid (the paper's -1: see `valid`).")
    valid: ArtifactRef = Field(description="npy bool [L, H, W], True where a point landed (~valid: invisible).")
    depth_m: ArtifactRef = Field(description="npy float32 [L, H, W], z in the novel camera, metres, 0 = invalid.")
    video: ArtifactRef = Field(description="Lossless FFV1 (.mkv) of the warped video, invalid pixels black.")
    preview: ArtifactRef = Field(description="MP4 preview of the warped video, invalid pixels black.")
    invisible_fraction: tuple[float, ...] = Field(description="Fraction of invalid pixels per step.")


class StaticCloudArtifact(BaseModel):
    """The merged static cloud (paper, Eq. 8), built once by the expand stage: its warp fills every
    trajectory and evaluation view, and the fit initialises the static Gaussians from it."""

    model_config = _FROZEN
    points: ArtifactRef = Field(description="npy float32 [N, 3]: positions, world metres.")
    rgb: ArtifactRef = Field(description="npy uint8 [N, 3]: colours.")
    spacing_m: ArtifactRef = Field(description="npy float32 [N]: the surface spacing each point stands for "
                                               "(at least the voxel; its splat footprint).")
    ply: ArtifactRef = Field(description="PLY of the same points (world metres, RGB), for viewers.")
    num_points: int = Field(ge=1, description="Points in the cloud.")
    voxel_size_m: float = Field(gt=0, description="Voxel of the merge.")

    def refs(self) -> list[ArtifactRef]:
        return [self.points, self.rgb, self.spacing_m, self.ply]


class WarpedSplit(BaseModel):
    """An evaluation split's views warped from the static cloud and the moving points of the training frame
    nearest in time (the "warp" the prior fills for the warp + prior baseline)."""

    model_config = _FROZEN
    rgb: ArtifactRef = Field(description="npy uint8 [N, H, W, 3] in split order, 0 where invalid.")
    valid: ArtifactRef = Field(description="npy bool [N, H, W], True where a point landed.")


class ExpandStats(BaseModel):
    """Sizes and time of the view expansion."""

    model_config = _FROZEN
    num_static_points: int = Field(ge=0, description="Static pixels with valid depth over all frames.")
    num_after_voxels: int = Field(ge=0, description="Merged static points after voxel downsampling.")
    num_static_cloud: int = Field(ge=0, description="Merged static points after outlier removal.")
    voxel_size_m: float = Field(gt=0, description="Voxel size of the merged static cloud.")
    points_splatted: int = Field(ge=0, description="Points projected over all views (static + moving).")
    seconds: float = Field(ge=0, description="Wall time of the stage.")


class ExpandArtifact(BaseModel):
    """The merged static cloud, the warped videos of every trajectory and the warped evaluation views."""

    model_config = _FROZEN
    schema_version: Literal[2] = 2
    static_cloud: StaticCloudArtifact = Field(description="The merged static cloud, built once.")
    trajectories: tuple[WarpedTrajectory, ...] = Field(description="One warped video per trajectory.")
    evaluation: dict[str, WarpedSplit] = Field(description="Every evaluation split with cameras, warped.")
    stats: ExpandStats

    def refs(self) -> list[ArtifactRef]:
        per_trajectory = [(t.rgb, t.valid, t.depth_m, t.video, t.preview) for t in self.trajectories]
        per_split = [(w.rgb, w.valid) for w in self.evaluation.values()]
        return self.static_cloud.refs() + [r for refs in per_trajectory + per_split for r in refs]
