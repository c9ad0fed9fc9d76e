"""The held-out-frame protocol: a quality figure for a scene without evaluation views.

A plain video, an image folder or a COLMAP project has no second camera to validate against. Under the
``holdout`` protocol (what ``evaluate.protocol="auto"`` picks for a scene without a ``val`` or ``beyond``
split), every k-th input frame (``evaluate.holdout_every``, default 8, as LLFF and Mip-NeRF 360 hold out)
is moved out of the ``train`` split into a ``holdout`` split at the end of the estimate stage:

* what learns from frames never sees them: the fit, the refinement, the panorama and the view expansion
  read ``train`` only, and the plane-sweep depth of a training frame matches against training frames only;
* what needs every frame still uses them: structure from motion registers all frames (a held-out frame
  needs its camera to be rendered at), and the dynamic masks compare flow across all of them (a held-out
  frame's mask marks the static region it is scored on);
* the render stage renders the 4D scene at the held-out frames' estimated cameras, and the evaluate stage
  scores them: PSNR, SSIM and LPIPS over the full image and over the static region.

The held-out frames are ``k // 2, k // 2 + k, ...``, never the last frame, so that each lies between two
training frames. What this measures is interpolation between the input views in time and space, not the
beyond-view rendering the method is for.
"""

import logging

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from pastel_core.artifacts.models import SceneArtifact, SceneKind, SplitArtifact
from pastel_core.errors import StageError
from pastel_core.fileio.store import ArtifactStore

log = logging.getLogger(__name__)

HOLDOUT = "holdout"
#: What the numbers measure, shown beside them wherever they are reported.
CAVEAT = ("held-out input frames measure interpolation between the input views in time and space, "
          "not rendering beyond them")
_FRAME_REFS = ("cam_from_world", "intrinsics", "rgb", "depth_m", "dynamic_mask")


#: The protocol ``auto`` picks for a scene with evaluation views, by the dataset it comes from (dycheck for
#: the others, the synthetic scenes among them).
DATASET_PROTOCOLS = {SceneKind.KUBRIC4D: "kubric4d", SceneKind.NSFF: "nvidia"}


def resolve_protocol(name: str, scene: SceneArtifact) -> str:
    """``name``, with ``auto`` resolved: for a scene with evaluation views (a ``val`` or ``beyond`` split with
    images) its dataset's protocol (kubric4d, nvidia; else dycheck), else ``holdout``."""
    if name != "auto":
        return name
    has_views = any(n in scene.splits and scene.splits[n].rgb is not None for n in ("val", "beyond"))
    return DATASET_PROTOCOLS.get(scene.source.kind, "dycheck") if has_views else HOLDOUT


class HoldoutConfig(BaseModel):
    """The frames the estimate stage holds out of training, resolved from the evaluate config for one scene
    (``holdout_config``): only what changes the estimate is in its cache key."""

    model_config = ConfigDict(frozen=True, extra="forbid")
    every: int | None = Field(None, ge=2, description="Hold every k-th input frame out; None: none.")


def holdout_config(protocol: str, every: int, scene: SceneArtifact) -> HoldoutConfig:
    """What the estimate stage holds out of ``scene`` under ``protocol`` (none unless it resolves to holdout)."""
    return HoldoutConfig(every=every if resolve_protocol(protocol, scene) == HOLDOUT else None)


def holdout_indices(num_frames: int, every: int) -> tuple[int, ...]:
    """Indices of the held-out frames among ``num_frames``: ``every // 2``, then every ``every``-th, never the
    last; none when fewer than two training frames would remain."""
    if every < 2:
        raise ValueError(f"holdout_every must be at least 2, got {every}")
    picks = tuple(range(every // 2, num_frames - 1, every))
    return picks if num_frames - len(picks) >= 2 else ()


def _subset(split: SplitArtifact, name: str, index: list[int], store: ArtifactStore) -> SplitArtifact:
    refs = {}
    for key in _FRAME_REFS:
        ref = getattr(split, key)
        if ref is not None:
            refs[key] = store.put_array(np.ascontiguousarray(store.get_array(ref, mmap=True)[index]), ref.meaning)
    return SplitArtifact(name=name, item_ids=tuple(split.item_ids[i] for i in index),
                         time_ids=tuple(split.time_ids[i] for i in index),
                         camera_ids=tuple(split.camera_ids[i] for i in index),
                         width=split.width, height=split.height, **refs)


def split_holdout(scene: SceneArtifact, every: int, store: ArtifactStore) -> SceneArtifact:
    """``scene`` with its held-out frames moved from ``train`` into the ``holdout`` split (cameras, images,
    depth and masks alike); unchanged, with a warning, when the clip is too short to hold any out."""
    if HOLDOUT in scene.splits:
        raise StageError(f"scene {scene.source.name}: it already has a '{HOLDOUT}' split")
    train = scene.splits["train"]
    held = holdout_indices(train.num_frames, every)
    if not held:
        log.warning("scene %s: %d frames are too few to hold every %d-th out; it gets no held-out-frame "
                    "figure", scene.source.name, train.num_frames, every)
        return scene
    kept = [i for i in range(train.num_frames) if i not in set(held)]
    splits = {**scene.splits, "train": _subset(train, "train", kept, store),
              HOLDOUT: _subset(train, HOLDOUT, list(held), store)}
    stats = scene.stats.model_copy(update={"num_train": len(kept), "num_holdout": len(held)})
    return scene.model_copy(update={"splits": splits, "stats": stats})


def rejoin_holdout(scene: SceneArtifact, store: ArtifactStore, keys: tuple[str, ...] = _FRAME_REFS) -> SplitArtifact:
    """The input frames as one ``train`` split again, training and held-out frames in time order, with the
    quantities ``keys`` (the store is content-addressed: the arrays are those the estimate stage had before
    it split them)."""
    train = scene.splits["train"]
    held = scene.splits.get(HOLDOUT)
    if held is None:
        return train
    parts = [(train, i) for i in range(train.num_frames)] + [(held, i) for i in range(held.num_frames)]
    parts.sort(key=lambda part: part[0].time_ids[part[1]])  # stable: train first at an equal time
    refs = {}
    for key in keys:
        ref = getattr(train, key)
        if ref is None or getattr(held, key) is None:
            continue
        arrays = {id(s): store.get_array(getattr(s, key), mmap=True) for s in (train, held)}
        refs[key] = store.put_array(np.stack([arrays[id(s)][i] for s, i in parts]), ref.meaning)
    return SplitArtifact(name="train", item_ids=tuple(s.item_ids[i] for s, i in parts),
                         time_ids=tuple(s.time_ids[i] for s, i in parts),
                         camera_ids=tuple(s.camera_ids[i] for s, i in parts),
                         width=train.width, height=train.height, **refs)
