"""Stage 5b, ``prior``: each trajectory's warped video filled by the
configured backend (the ``panorama`` prior by default), and each evaluation
camera's warped views filled the same way (the warp + prior predictions the
evaluation scores)."""

import time
from pathlib import Path
from typing import Literal

import cv2
import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from pastel_core.artifacts.expand import ExpandArtifact, WarpedSplit
from pastel_core.artifacts.models import ArtifactRef, MediaType, SceneArtifact, SplitArtifact
from pastel_core.artifacts.panorama import PanoramaArtifact
from pastel_core.artifacts.prior import FilledTrajectory, PriorArtifact
from pastel_core.artifacts.trajectory import TrajectoryArtifact
from pastel_core.expand.warp import paper_video
from pastel_core.fileio.images import read_png
from pastel_core.fileio.store import ArtifactStore
from pastel_core.fileio.video import write_lossless_video, write_mp4
from pastel_core.prior.base import PanoramaLookup, Prior, PriorInputs, ViewGeometry, make_prior
from pastel_core.stages import NOT_IN_CACHE_KEY


class PriorConfig(BaseModel):
    """Generative prior: backend and its options."""

    model_config = ConfigDict(frozen=True, extra="forbid")
    backend: Literal["inpaint", "panorama", "trajectorycrafter"] = Field(
        "panorama", description="inpaint | panorama (offline) | trajectorycrafter (CUDA).")
    num_reference: int = Field(10, ge=1, description="TrajectoryCrafter: source frames of each round passed as "
                                                     "reference (its demo: the clip's first 10).")
    prompt: str | None = Field(None, description="TrajectoryCrafter: the scene's text prompt (else a caption of each "
                                                 "round's middle frame by caption_model; else none).")
    inpaint_radius_px: int = Field(3, ge=1, description="OpenCV inpainting radius.")
    temporal_weight: float = Field(0.5, ge=0, lt=1, description="Weight of the previous frame's fill in a hole.")
    panorama_iterations: int = Field(4, ge=1, description="Fixed-point steps of the panorama ray lookup.")
    preview_fps: float = Field(10.0, gt=0, json_schema_extra=NOT_IN_CACHE_KEY,
                               description="Frame rate of the MP4 previews (not in the cache key).")
    # The model folders enter the cache key by content (model_files), not by path.
    trajectorycrafter_checkout: Path | None = Field(None, json_schema_extra=NOT_IN_CACHE_KEY,
                                                    description="TrajectoryCrafter code checkout.")
    trajectorycrafter_base_model: Path | None = Field(None, json_schema_extra=NOT_IN_CACHE_KEY,
                                                      description="Local CogVideoX-Fun-V1.1-5b-InP folder.")
    trajectorycrafter_transformer: Path | None = Field(None, json_schema_extra=NOT_IN_CACHE_KEY,
                                                       description="Local TrajectoryCrafter transformer folder.")
    caption_model: Path | None = Field(None, json_schema_extra=NOT_IN_CACHE_KEY,
                                       description="TrajectoryCrafter: local BLIP-2 folder (its demo uses "
                                                   "blip2-opt-2.7b) that captions a round without a prompt.")
    diffusion_steps: int = Field(50, ge=1, description="TrajectoryCrafter: denoising steps (its default 50).")
    guidance_scale: float = Field(6.0, ge=0, description="TrajectoryCrafter: classifier-free guidance (6.0).")
    seed: int = Field(0, description="Seed of stochastic backends.")

    def model_files(self) -> dict[str, Path | None]:
        """The local model files the backend reads (their content is in the cache key)."""
        if self.backend != "trajectorycrafter":
            return {}
        return {"checkout": self.trajectorycrafter_checkout, "base_model": self.trajectorycrafter_base_model,
                "transformer": self.trajectorycrafter_transformer, "caption_model": self.caption_model}

    def backend_options(self) -> dict:
        if self.backend == "trajectorycrafter":
            return {**self.model_files(), "steps": self.diffusion_steps,
                    "guidance": self.guidance_scale, "seed": self.seed, "num_reference": self.num_reference,
                    "prompt": self.prompt or ""}
        common = {"radius_px": self.inpaint_radius_px, "temporal_weight": self.temporal_weight}
        return {**common, "iterations": self.panorama_iterations} if self.backend == "panorama" else common


def panorama_lookup(panorama: PanoramaArtifact, store: ArtifactStore) -> PanoramaLookup:
    return PanoramaLookup(rgb=read_png(store.verify(panorama.rgb)), distance_m=store.get_array(panorama.distance_m),
                          pano_from_world=panorama.pano_from_world.matrix().numpy(),
                          median_distance_m=panorama.median_distance_m)


def source_frames(train_rgb: np.ndarray, frames: list[int], height: int, width: int) -> np.ndarray:
    """The input frames ``frames`` (uint8), at ``height`` x ``width``: what each frame of a warped video shows."""
    out = np.asarray(train_rgb[frames])
    if out.shape[1:3] != (height, width):
        out = np.stack([cv2.resize(f, (width, height), interpolation=cv2.INTER_AREA) for f in out])
    return out


def fill(prior: Prior, rgb: np.ndarray, valid: np.ndarray, sources: np.ndarray, geometry: ViewGeometry,
         cfg: PriorConfig) -> np.ndarray:
    """One warped video (uint8, 0 where invalid) filled by the prior, uint8."""
    filled = prior.fill(PriorInputs(paper_video(rgb, valid), valid, sources, cfg.prompt, geometry))
    return np.round(np.clip(filled, 0, 1) * 255).astype(np.uint8)


def fill_split(prior: Prior, split: SplitArtifact, train: SplitArtifact, warped: WarpedSplit,
               lookup: PanoramaLookup | None, cfg: PriorConfig, store: ArtifactStore) -> ArtifactRef:
    """A warped evaluation split filled, each evaluation camera's frames (in split order) one video; each frame's
    source is the training frame nearest its time (the one the expansion warped)."""
    rgb, valid = store.get_array(warped.rgb), store.get_array(warped.valid)
    cams, Ks = store.get_array(split.cam_from_world), store.get_array(split.intrinsics)
    train_rgb = store.get_array(train.rgb, mmap=True)
    out = np.zeros_like(rgb)
    for cam_id in sorted(set(split.camera_ids)):
        sel = [i for i, c in enumerate(split.camera_ids) if c == cam_id]
        sources = source_frames(train_rgb, [train.nearest_frame(split.time_ids[i]) for i in sel], split.height,
                                split.width)
        out[sel] = fill(prior, rgb[sel], valid[sel], sources, ViewGeometry(cams[sel], Ks[sel], lookup), cfg)
    return store.put_array(out, f"{split.name} warp + {cfg.backend} prior uint8 [N, H, W, 3]")


def prior_stage(scene: SceneArtifact, panorama: PanoramaArtifact, plan: TrajectoryArtifact,
                expanded: ExpandArtifact, cfg: PriorConfig, store: ArtifactStore) -> PriorArtifact:
    start = time.perf_counter()
    prior = make_prior(cfg.backend, **cfg.backend_options())
    train = scene.splits["train"]
    train_rgb = store.get_array(train.rgb, mmap=True)
    lookup = panorama_lookup(panorama, store) if cfg.backend == "panorama" else None
    out = []
    for record, warped in zip(plan.trajectories, expanded.trajectories, strict=True):
        rgb, valid = store.get_array(warped.rgb), store.get_array(warped.valid)
        geometry = ViewGeometry(store.get_array(record.cam_from_world), store.get_array(record.intrinsics), lookup)
        sources = source_frames(train_rgb, list(record.source_frames), record.height_px, record.width_px)
        filled = fill(prior, rgb, valid, sources, geometry, cfg)
        side_by_side = np.concatenate([np.where(valid[..., None], rgb, 0), filled], axis=2).astype(np.uint8)
        out.append(FilledTrajectory(
            index=record.index, rgb=store.put_array(filled, f"filled video uint8 [L, H, W, 3] ({cfg.backend})"),
            video=store.put_file(MediaType.MKV, lambda p, v=filled: write_lossless_video(p, v, cfg.preview_fps),
                                 "filled video, lossless"),
            preview=store.put_file(MediaType.MP4, lambda p, v=side_by_side: write_mp4(p, v, cfg.preview_fps),
                                   "warped | filled preview")))
    evaluation = {name: fill_split(prior, scene.splits[name], train, warped, lookup, cfg, store)
                  for name, warped in expanded.evaluation.items()}
    return PriorArtifact(backend=cfg.backend, trajectories=tuple(out), evaluation=evaluation,
                         seconds=time.perf_counter() - start)
