"""Manifest of the panorama stage (paper, Sec. 3.1)."""

import enum
from typing import Literal

from pydantic import BaseModel, ConfigDict, Field

from pastel_core.artifacts.models import ArtifactRef, Sim3

_FROZEN = ConfigDict(frozen=True, extra="forbid")


class UpSource(enum.StrEnum):
    DATASET = "dataset"
    CAMERAS = "cameras"


class PanoramaStats(BaseModel):
    """Measured while building the panorama."""

    model_config = _FROZEN
    num_points: int = Field(ge=0, description="Points projected (valid depth pixels of all frames).")
    observed_fraction: float = Field(ge=0, le=1, description="Sphere (solid angle) observed by at least one frame.")
    frames_spanning_half_width: int = Field(ge=0, description="Frames whose M_t hull spans over half the width.")
    seconds: float = Field(ge=0, description="Build time.")


class PanoramaArtifact(BaseModel):
    """The panorama of the training frames about the spherical centre P^c."""

    model_config = _FROZEN
    schema_version: Literal[2] = 2
    scene_fingerprint: str = Field(description="Content digest of the scene the panorama was built from.")
    width_px: int = Field(gt=0, description="Panorama width w_p (360 degrees of longitude).")
    height_px: int = Field(gt=0, description="Panorama height h_p (180 degrees of latitude).")
    centre_in_world: tuple[float, float, float] = Field(description="Spherical centre P^c, world metres.")
    world_up: tuple[float, float, float] = Field(description="Unit world up, the panorama's +z.")
    world_up_source: UpSource = Field(description="Where the up vector came from.")
    pano_from_world: Sim3 = Field(description="Rigid transform into the panorama frame (origin P^c, +z up).")
    alpha_deg: float = Field(gt=0, description="Angular step of trajectory expansion alpha.")
    median_distance_m: float = Field(gt=0, description="median(|p - P^c|) over the points.")
    search_radius_m: float = Field(ge=0, description="R = median(|p - P^c|) tan(alpha / 2).")
    omega: Literal["depth", "distance"] = Field(
        description="Reading of Omega_R: depth (z >= z_t(P^c) + R) or distance (|p - P^c| >= R).")
    omega_radius_m: float | None = Field(
        ge=0, description="Radius Omega_R was built with: R, or R relaxed; null: no constraint (every point).")
    omega_frames: int = Field(ge=0, description="Frames with at least one point in Omega_R (possible start cameras).")
    omega_relaxed: str | None = Field(description="Why the radius is smaller than R; null when it is R.")
    rgb: ArtifactRef = Field(description="PNG uint8 [H, W, 3]: colour of the point nearest to P^c; 0 = unobserved.")
    distance_m: ArtifactRef = Field(description="npy float32 [H, W]: distance to P^c in metres; 0 = unobserved.")
    frame_count: ArtifactRef = Field(description="npy uint16 [H, W]: frames that observed the pixel.")
    hull_uv: ArtifactRef = Field(description="npy int32 [K, 2]: M_t hull vertices (col, row) of all frames.")
    hull_offsets: ArtifactRef = Field(description="npy int64 [T + 1]: frame t's hull is hull_uv[off[t]:off[t+1]].")
    stats: PanoramaStats

    def refs(self) -> list[ArtifactRef]:
        return [self.rgb, self.distance_m, self.frame_count, self.hull_uv, self.hull_offsets]
