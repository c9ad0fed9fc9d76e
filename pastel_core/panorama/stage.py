"""The panorama stage: a scene's training frames into a ``PanoramaArtifact``."""

import math
import time

import numpy as np
import torch
from pydantic import BaseModel, ConfigDict, Field

from pastel_core.artifacts.models import MediaType, SceneArtifact, Sim3
from pastel_core.artifacts.panorama import PanoramaArtifact, PanoramaStats, UpSource
from pastel_core.errors import ConfigError, StageError, naming_scene
from pastel_core.fileio.images import write_png
from pastel_core.fileio.store import ArtifactStore
from pastel_core.panorama.build import PanoramaInputs, build_panorama
from pastel_core.panorama.omega import OmegaReading
from pastel_core.stages import NOT_IN_CACHE_KEY


class PanoramaConfig(BaseModel):
    """Panoramic scene alignment (paper, Sec. 3.1 and 4.1)."""

    model_config = ConfigDict(frozen=True, extra="forbid")
    width_px: int = Field(2048, ge=16, le=16384, description="Panorama width w_p (paper: 2048).")
    height_px: int = Field(2048, ge=8, le=16384, description="Panorama height h_p (paper: 2048).")
    near_fraction: float = Field(0.3, ge=0.0, lt=1.0,
                                 description="Nearest fraction of each frame's points dropped for P^c (paper: 30%).")
    alpha_deg: float | None = Field(60.0, gt=0.0, lt=180.0,
                                    description="Angular step of trajectory expansion alpha; sets the search radius "
                                                "R and the expansion step. Not given in the paper; 60 is "
                                                "TrajectoryCrafter's bound on target angles; null: 360 / M, the "
                                                "angle between neighbouring directions.")
    omega: OmegaReading = Field(OmegaReading.DEPTH, description="Omega_R: 'depth' (z >= z_t(P^c) + R) or "
                                                                "'distance' (|p - P^c| >= R).")
    omega_min_frames: int = Field(1, ge=1, description="Relax R (R/2, R/4, R/8, 0, none) until this many frames "
                                                       "have a point in Omega_R.")
    use_dataset_up: bool = Field(True, description="Use the dataset's up vector; else estimate it from the cameras.")
    chunk_points: int = Field(4_000_000, ge=10_000, json_schema_extra=NOT_IN_CACHE_KEY,
                              description="Points processed at once (bounds memory; the panorama is the same "
                                          "bit for bit whatever it is, so it is not in the cache key).")
    median_stride: int = Field(8, ge=1, description="Pixel stride of the subsample the median distance is taken on.")

    def for_directions(self, num_directions: int) -> "PanoramaConfig":
        """This config with alpha resolved: ``alpha_deg=None`` reads alpha as 2 pi / M."""
        if self.alpha_deg is not None:
            return self
        if num_directions < 3:
            raise ConfigError(f"panorama.alpha_deg=null reads alpha as 360 / M, but trajectory.num_directions="
                              f"{num_directions} gives {360 / num_directions:g} degrees: expected M >= 3")
        return self.model_copy(update={"alpha_deg": 360.0 / num_directions})


def panorama_stage(scene: SceneArtifact, cfg: PanoramaConfig, store: ArtifactStore) -> PanoramaArtifact:
    """The panorama of the training frames (``cfg.alpha_deg`` resolved: ``PanoramaConfig.for_directions``)."""
    if cfg.alpha_deg is None:
        raise ConfigError("panorama.alpha_deg is null (360 / M): resolve it with PanoramaConfig.for_directions(M)")
    train = scene.splits["train"]
    if train.depth_m is None:
        raise StageError(f"scene {scene.source.name}: the panorama needs training depth, and the scene has none")
    start = time.perf_counter()
    use_up = cfg.use_dataset_up and scene.world_up is not None
    inputs = PanoramaInputs(
        depth_m=store.get_array(train.depth_m, mmap=True), rgb=store.get_array(train.rgb, mmap=True),
        cam_from_world=torch.from_numpy(store.get_array(train.cam_from_world)),
        intrinsics=torch.from_numpy(store.get_array(train.intrinsics)),
        world_up=torch.tensor(scene.world_up, dtype=torch.float64) if use_up else None,
    )
    with naming_scene(scene.source.name):
        built = build_panorama(inputs, cfg.width_px, cfg.height_px, cfg.near_fraction,
                               math.radians(cfg.alpha_deg), cfg.chunk_points, cfg.median_stride, cfg.omega,
                               cfg.omega_min_frames)
    seconds = time.perf_counter() - start
    rot = built.pano_from_world[:3, :3]
    return PanoramaArtifact(
        scene_fingerprint=scene.source.fingerprint, width_px=cfg.width_px, height_px=cfg.height_px,
        centre_in_world=tuple(built.centre_in_world.tolist()), world_up=tuple(built.world_up.tolist()),
        world_up_source=UpSource.DATASET if use_up else UpSource.CAMERAS,
        pano_from_world=Sim3(scale=1.0, rotation=tuple(map(tuple, rot.tolist())),
                             translation=tuple(built.pano_from_world[:3, 3].tolist())),
        alpha_deg=cfg.alpha_deg, median_distance_m=built.median_distance_m, search_radius_m=built.search_radius_m,
        omega=cfg.omega.value, omega_radius_m=built.omega.radius_m, omega_frames=built.omega.frames,
        omega_relaxed=built.omega.relaxed,
        rgb=store.put_file(MediaType.PNG, lambda p: write_png(p, built.rgb), "panorama RGB uint8 [H, W, 3]"),
        distance_m=store.put_array(built.distance_m, "distance to P^c float32 [H, W], metres, 0 = unobserved"),
        frame_count=store.put_array(built.frame_count, "frames observing each pixel uint16 [H, W]"),
        hull_uv=store.put_array(built.hull_uv, "M_t hull vertices int32 [K, 2] (col, row)"),
        hull_offsets=store.put_array(built.hull_offsets, "hull offsets int64 [T + 1]"),
        stats=PanoramaStats(num_points=built.num_points, observed_fraction=built.observed_fraction,
                            frames_spanning_half_width=built.frames_spanning_half_width, seconds=seconds),
    )


def split_hulls(hull_uv: np.ndarray, hull_offsets: np.ndarray) -> list[np.ndarray]:
    """Per-frame M_t hulls from the packed ``[K, 2]`` vertices and ``[T + 1]`` offsets."""
    return [hull_uv[hull_offsets[t]:hull_offsets[t + 1]] for t in range(len(hull_offsets) - 1)]


def load_hulls(panorama: PanoramaArtifact, store: ArtifactStore) -> list[np.ndarray]:
    """M_t hulls per frame from the panorama artifact."""
    return split_hulls(store.get_array(panorama.hull_uv), store.get_array(panorama.hull_offsets))
