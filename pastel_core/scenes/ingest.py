"""The ingest stage: validate a scene folder and store it in pastel's
conventions as stacked arrays (one ``.npy`` per split and quantity, memory
mapped by later stages), described by a ``SceneArtifact`` manifest."""

from pathlib import Path

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from pastel_core.artifacts.models import IngestStats, SceneArtifact, SceneKind, SceneSource, SplitArtifact
from pastel_core.errors import SceneError
from pastel_core.fileio import dycheck as reader
from pastel_core.fileio import dycheck_layout as layout
from pastel_core.fileio.store import ArtifactStore
from pastel_core.scenes.dycheck import DYCHECK_EVAL_FACTOR, SplitCameras, open_dycheck
from pastel_core.scenes.perturb import perturb_training_estimates


class IngestConfig(BaseModel):
    """Configuration of the ingest stage."""

    model_config = ConfigDict(frozen=True, extra="forbid")
    factor: int = Field(DYCHECK_EVAL_FACTOR, ge=1, le=8,
                        description="Image factor to ingest (DyCheck evaluates at 2: 360x480 for iPhone scenes).")
    splits: tuple[str, ...] = Field(("train", "val", "beyond"),
                                    description="Splits to ingest; 'train' is required, others when present.")
    require_depth: bool = Field(True, description="Fail when the training frames have no depth maps.")
    depth_noise_std: float = Field(0.0, ge=0, le=1, description="Robustness study: relative Gaussian noise on the "
                                                                "training depth (0.01 = 1%).")
    pose_noise_deg: float = Field(0.0, ge=0, le=90, description="Robustness study: Gaussian noise (std, degrees "
                                                                "per axis) on the training camera orientations.")
    noise_seed: int = Field(0, description="Seed of the simulated estimation noise.")


def _stack_rgb(store: ArtifactStore, root: Path, factor: int, cams: SplitCameras):
    wh = (cams.width, cams.height)
    shape = (len(cams.item_ids), cams.height, cams.width, 3)
    with store.array_writer(shape, np.uint8, "RGB uint8 [N, H, W, 3] as captured") as (out, ref):
        for i, item in enumerate(cams.item_ids):
            out[i] = reader.read_rgb(root, factor, item, wh)
    return ref[0]


def _stack_depth(store: ArtifactStore, root: Path, factor: int, cams: SplitCameras):
    wh = (cams.width, cams.height)
    shape = (len(cams.item_ids), cams.height, cams.width)
    valid = 0
    with store.array_writer(shape, np.float32, "z-depth float32 [N, H, W], metres, 0 = invalid") as (out, ref):
        for i, item in enumerate(cams.item_ids):
            out[i] = reader.read_depth(root, factor, item, wh)
            valid += int((out[i] > 0).sum())
    return ref[0], valid / max(1, out.size)


def _stack_masks(store: ArtifactStore, paths: list[Path], cams: SplitCameras, meaning: str):
    """Stack optional masks: all present, or none (None); some is an error."""
    present = [p.is_file() for p in paths]
    if not any(present):
        return None, None
    if not all(present):
        missing = paths[present.index(False)]
        raise SceneError(missing, f"mask is missing while {sum(present)} of {len(paths)} frames have one")
    shape = (len(paths), cams.height, cams.width)
    with store.array_writer(shape, np.bool_, meaning) as (out, ref):
        for i, path in enumerate(paths):
            out[i] = reader.read_mask(path, (cams.width, cams.height))
        fraction = float(out.mean()) if out.size else 0.0
    return ref[0], fraction


def ingest_dycheck(source: SceneSource, cfg: IngestConfig, store: ArtifactStore) -> SceneArtifact:
    """Ingest a DyCheck-layout scene (real or synthetic) into the store."""
    if source.kind is not SceneKind.DYCHECK:
        raise SceneError(source.root, f"ingest_dycheck got a {source.kind.value} scene")
    root = Path(source.root)
    scene = open_dycheck(root, cfg.factor, cfg.splits)
    f = cfg.factor
    splits: dict[str, SplitArtifact] = {}
    depth_fraction = dynamic_fraction = None
    for name, cams in scene.splits.items():
        cam_ref = store.put_array(cams.cam_from_world.numpy(), "cam_from_world float64 [N, 4, 4], OpenCV, metres")
        k_ref = store.put_array(cams.intrinsics.numpy(), f"K float64 [N, 3, 3] at factor {f}, pixel centres at 0")
        rgb_ref = _stack_rgb(store, root, f, cams)
        depth_ref = None
        if name == "train":
            has_depth = any(layout.depth_path(root, g, cams.item_ids[0]).is_file() for g in (f, 1))
            if has_depth:
                depth_ref, depth_fraction = _stack_depth(store, root, f, cams)
            elif cfg.require_depth:
                raise SceneError(layout.depth_path(root, f, cams.item_ids[0]),
                                 "training depth is missing (set require_depth=False to ingest without it)")
        mask_ref, frac = _stack_masks(
            store, [layout.dynamic_mask_path(root, f, i) for i in cams.item_ids], cams,
            "dynamic mask bool [N, H, W], True = moving object")
        if name == "train":
            dynamic_fraction = frac
        covis_ref = unseen_ref = None
        if name != "train":
            covis_ref, _ = _stack_masks(
                store, [layout.covisible_path(root, f, name, i) for i in cams.item_ids], cams,
                "covisibility bool [N, H, W], True = seen by enough training frames (DyCheck)")
            unseen_ref, _ = _stack_masks(
                store, [layout.unseen_path(root, f, name, i) for i in cams.item_ids], cams,
                "unseen bool [N, H, W], True = no training frame saw this surface")
        splits[name] = SplitArtifact(
            name=name, item_ids=cams.item_ids, time_ids=cams.time_ids, camera_ids=cams.camera_ids,
            width=cams.width, height=cams.height, cam_from_world=cam_ref, intrinsics=k_ref, rgb=rgb_ref,
            depth_m=depth_ref, dynamic_mask=mask_ref, covisible=covis_ref, unseen=unseen_ref,
        )
    counts = {n: splits[n].num_frames if n in splits else 0 for n in ("train", "val", "beyond")}
    return SceneArtifact(
        source=source, factor=f, fps=scene.fps, world_up=scene.world_up,
        normalized_from_world=scene.normalized_from_world, near_m=scene.near_m, far_m=scene.far_m,
        splits=splits,
        stats=IngestStats(num_train=counts["train"], num_val=counts["val"], num_beyond=counts["beyond"],
                          depth_valid_fraction=depth_fraction, dynamic_fraction=dynamic_fraction),
    )


def ingest_scene(source: SceneSource, cfg: IngestConfig, store: ArtifactStore) -> SceneArtifact:
    """Ingest any supported scene kind (today: DyCheck layout), with the configured simulated noise."""
    scene = {SceneKind.DYCHECK: ingest_dycheck}[source.kind](source, cfg, store)
    return perturb_training_estimates(scene, cfg.depth_noise_std, cfg.pose_noise_deg, cfg.noise_seed, store)
