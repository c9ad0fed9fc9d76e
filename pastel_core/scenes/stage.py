"""The ingest stage: validate a scene (DyCheck iPhone, Kubric-4D, NSFF/LLFF,
a plain video or an image folder) and store it in pastel's conventions as
stacked arrays (one ``.npy`` per split and quantity, memory mapped by later
stages), described by a ``SceneArtifact`` manifest."""

from pydantic import BaseModel, ConfigDict, Field

from pastel_core.artifacts.models import SceneArtifact, SceneKind, SceneSource
from pastel_core.fileio.store import ArtifactStore
from pastel_core.scenes.casual import CasualConfig, load_casual
from pastel_core.scenes.colmap_project import load_colmap_project
from pastel_core.scenes.dycheck import DYCHECK_EVAL_FACTOR, load_dycheck
from pastel_core.scenes.frames import LoadedScene, store_loaded_scene
from pastel_core.scenes.kubric import KubricConfig, load_kubric
from pastel_core.scenes.nsff import NsffConfig, load_nsff
from pastel_core.scenes.perturb import perturb_training_estimates
from pastel_core.scenes.transforms import load_transforms


class IngestConfig(BaseModel):
    """Configuration of the ingest stage."""

    model_config = ConfigDict(frozen=True, extra="forbid")
    factor: int = Field(DYCHECK_EVAL_FACTOR, ge=1, le=8,
                        description="Image downscale factor of DyCheck, Kubric-4D and NSFF scenes (DyCheck "
                                    "evaluates at 2: 360x480 for iPhone scenes; videos use casual.max_side_px).")
    splits: tuple[str, ...] = Field(("train", "val", "beyond"),
                                    description="Splits to ingest; 'train' is required, others when present.")
    require_depth: bool = Field(True, description="Fail when a layout that ships depth (DyCheck, Kubric-4D) has "
                                                  "none for the training frames; false lets the estimate stage "
                                                  "compute it. Videos, image folders and NSFF never ship it.")
    depth_noise_std: float = Field(0.0, ge=0, le=1, description="Robustness study: relative Gaussian noise on the "
                                                                "training depth (0.01 = 1%).")
    pose_noise_deg: float = Field(0.0, ge=0, le=90, description="Robustness study: Gaussian noise (std, degrees "
                                                                "per axis) on the training camera orientations.")
    noise_seed: int = Field(0, description="Seed of the simulated estimation noise.")
    kubric: KubricConfig = Field(KubricConfig(), description="Kubric-4D: input and evaluation views.")
    nsff: NsffConfig = Field(NsffConfig(), description="NSFF / Nvidia Dynamic Scenes: evaluation rig cameras.")
    casual: CasualConfig = Field(CasualConfig(), description="Plain videos and image folders: frame selection, "
                                                             "size, optional intrinsics.")


def open_scene(source: SceneSource, cfg: IngestConfig) -> LoadedScene:
    """Open a scene of any supported layout (files not yet read)."""
    if source.kind is SceneKind.DYCHECK:
        return load_dycheck(source, cfg.factor, cfg.splits)
    if source.kind is SceneKind.KUBRIC4D:
        return load_kubric(source, cfg.factor, cfg.kubric)
    if source.kind is SceneKind.NSFF:
        return load_nsff(source, cfg.factor, cfg.nsff)
    if source.kind is SceneKind.TRANSFORMS:
        return load_transforms(source, cfg.factor)
    if source.kind is SceneKind.COLMAP:
        return load_colmap_project(source, cfg.factor)
    return load_casual(source, cfg.casual)


def ingest_stage(source: SceneSource, cfg: IngestConfig, store: ArtifactStore) -> SceneArtifact:
    """Ingest a scene of any supported layout, with the configured simulated noise."""
    scene = store_loaded_scene(open_scene(source, cfg), store, cfg.require_depth)
    return perturb_training_estimates(scene, cfg.depth_noise_std, cfg.pose_noise_deg, cfg.noise_seed, store)
