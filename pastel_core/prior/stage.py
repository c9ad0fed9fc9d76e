"""The generative-prior stage: each trajectory's warped video refined by the
configured backend (the ``panorama`` prior by default)."""

import time
from pathlib import Path

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from pastel_core.artifacts.expand import ExpandArtifact
from pastel_core.artifacts.models import MediaType, SceneArtifact
from pastel_core.artifacts.panorama import PanoramaArtifact
from pastel_core.artifacts.prior import PriorArtifact, RefinedTrajectory
from pastel_core.artifacts.trajectory import TrajectoryArtifact
from pastel_core.expand.warp import paper_video
from pastel_core.fileio.images import read_png
from pastel_core.fileio.store import ArtifactStore
from pastel_core.fileio.video import write_lossless_video, write_mp4
from pastel_core.prior.base import PanoramaLookup, PriorInputs, ViewGeometry, make_prior


class PriorConfig(BaseModel):
    """Generative prior: backend and its options."""

    model_config = ConfigDict(frozen=True, extra="forbid")
    backend: str = Field("panorama", description="inpaint | panorama (offline) | trajectorycrafter (CUDA).")
    num_reference: int = Field(10, ge=1, description="Input frames passed as reference (TrajectoryCrafter: 10).")
    prompt: str | None = Field(None, description="Optional text prompt for backends that take one.")
    inpaint_radius_px: int = Field(3, ge=1, description="OpenCV inpainting radius.")
    temporal_weight: float = Field(0.5, ge=0, lt=1, description="Weight of the previous frame's fill in a hole.")
    panorama_iterations: int = Field(4, ge=1, description="Fixed-point steps of the panorama ray lookup.")
    preview_fps: float = Field(10.0, gt=0, description="Frame rate of the MP4 previews.")
    trajectorycrafter_checkout: Path | None = Field(None, description="TrajectoryCrafter code checkout.")
    trajectorycrafter_base_model: Path | None = Field(None, description="Local CogVideoX-Fun-V1.1-5b-InP folder.")
    trajectorycrafter_transformer: Path | None = Field(None, description="Local TrajectoryCrafter transformer folder.")
    diffusion_steps: int = Field(50, ge=1, description="TrajectoryCrafter: denoising steps (its default 50).")
    guidance_scale: float = Field(6.0, ge=0, description="TrajectoryCrafter: classifier-free guidance (6.0).")
    seed: int = Field(0, description="Seed of stochastic backends.")

    def backend_options(self) -> dict:
        if self.backend == "trajectorycrafter":
            return {"checkout": self.trajectorycrafter_checkout, "base_model": self.trajectorycrafter_base_model,
                    "transformer": self.trajectorycrafter_transformer, "steps": self.diffusion_steps,
                    "guidance": self.guidance_scale, "seed": self.seed, "num_reference": self.num_reference,
                    "prompt": self.prompt or ""}
        common = {"radius_px": self.inpaint_radius_px, "temporal_weight": self.temporal_weight}
        return {**common, "iterations": self.panorama_iterations} if self.backend == "panorama" else common


def panorama_lookup(panorama: PanoramaArtifact, store: ArtifactStore) -> PanoramaLookup:
    return PanoramaLookup(rgb=read_png(store.verify(panorama.rgb)), distance_m=store.get_array(panorama.distance_m),
                          pano_from_world=panorama.pano_from_world.matrix().numpy(),
                          median_distance_m=panorama.median_distance_m)


def refine_trajectories_stage(scene: SceneArtifact, panorama: PanoramaArtifact, plan: TrajectoryArtifact,
                              expanded: ExpandArtifact, cfg: PriorConfig, store: ArtifactStore) -> PriorArtifact:
    start = time.perf_counter()
    prior = make_prior(cfg.backend, **cfg.backend_options())
    train = scene.splits["train"]
    frames = store.get_array(train.rgb, mmap=True)
    reference = np.asarray(frames[: cfg.num_reference], dtype=np.float32) / 255.0
    lookup = panorama_lookup(panorama, store) if cfg.backend == "panorama" else None
    out = []
    for record, warped in zip(plan.trajectories, expanded.trajectories, strict=True):
        rgb, valid = store.get_array(warped.rgb), store.get_array(warped.valid)
        geometry = ViewGeometry(store.get_array(record.cam_from_world), store.get_array(record.intrinsics), lookup)
        refined = prior.refine(PriorInputs(paper_video(rgb, valid), valid, reference, cfg.prompt, geometry))
        refined_u8 = np.round(np.clip(refined, 0, 1) * 255).astype(np.uint8)
        side_by_side = np.concatenate([np.where(valid[..., None], rgb, 0), refined_u8], axis=2).astype(np.uint8)
        out.append(RefinedTrajectory(
            index=record.index, rgb=store.put_array(refined_u8, f"refined video uint8 [L, H, W, 3] ({cfg.backend})"),
            video=store.put_file(MediaType.MKV, lambda p, v=refined_u8: write_lossless_video(p, v, cfg.preview_fps),
                                 "refined video, lossless"),
            preview=store.put_file(MediaType.MP4, lambda p, v=side_by_side: write_mp4(p, v, cfg.preview_fps),
                                   "warped | refined preview")))
    return PriorArtifact(backend=cfg.backend, trajectories=tuple(out), seconds=time.perf_counter() - start)
