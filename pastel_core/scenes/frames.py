"""A scene opened by a loader, before ingest stores it: cameras in pastel's
conventions and one reader per frame quantity.

Every dataset loader (DyCheck, Kubric-4D, NSFF/LLFF, plain video or image
folder) returns a ``LoadedScene``; ``store_loaded_scene`` is the one place that
reads the frames and writes them into the artifact store, so every layout is
validated and stored the same way. What a layout does not provide (a casual
video has no poses, depth or intrinsics) is ``None`` and left to the
``estimate`` stage.
"""

from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from pastel_core.artifacts.models import IngestStats, SceneArtifact, SceneSource, Sim3, SplitArtifact
from pastel_core.errors import SceneError
from pastel_core.fileio.store import ArtifactStore

FrameReader = Callable[[int], np.ndarray]  # frame index in the split -> array


@dataclass(frozen=True)
class LoadedSplit:
    """One split: frame names, times, cameras and readers (files not yet read)."""

    name: str
    item_ids: tuple[str, ...]
    time_ids: tuple[int, ...]
    camera_ids: tuple[int, ...]
    width: int
    height: int
    cam_from_world: np.ndarray | None  # [N, 4, 4] float64, OpenCV axes; None = to estimate
    intrinsics: np.ndarray | None  # [N, 3, 3] float64, pixel centres at 0; None = to estimate
    rgb: FrameReader  # i -> uint8 [H, W, 3]
    depth_m: FrameReader | None = None  # i -> float32 [H, W] z-depth, 0 = invalid
    dynamic_mask: FrameReader | None = None  # i -> bool [H, W], True = moving
    covisible: FrameReader | None = None  # i -> bool [H, W]
    unseen: FrameReader | None = None  # i -> bool [H, W]
    depth_unit: str = "metres"  # "metres" or "scene units" (arbitrary scale)

    def __post_init__(self) -> None:
        n = len(self.item_ids)
        if len(self.time_ids) != n or len(self.camera_ids) != n:
            raise ValueError(f"split {self.name}: {n} items, {len(self.time_ids)} times, "
                             f"{len(self.camera_ids)} camera ids")
        for what, arr, shape in (("cam_from_world", self.cam_from_world, (n, 4, 4)),
                                 ("intrinsics", self.intrinsics, (n, 3, 3))):
            if arr is not None and arr.shape != shape:
                raise ValueError(f"split {self.name}: {what} {arr.shape}, expected {shape}")


#: The frame rate assumed where a layout records none.
DEFAULT_FPS = 30.0


@dataclass(frozen=True)
class LoadedScene:
    """A scene in pastel's conventions, as a loader found it."""

    source: SceneSource
    factor: int
    fps: float
    world_up: tuple[float, float, float] | None  # None = estimate from the cameras
    near_m: float | None
    far_m: float | None
    splits: dict[str, LoadedSplit]
    normalized_from_world: Sim3 = field(default_factory=lambda: Sim3(scale=1.0))
    metric_scale: bool = True  # False: poses/depth are in arbitrary scene units
    missing_depth: Path | None = None  # the depth file the layout expected, named when depth is required
    ships_depth: bool = False  # the layout comes with depth (DyCheck, Kubric-4D): missing depth is an error
    fov_hint_deg: float | None = None  # the user's field of view, for when self-calibration is not confident


def _stack(store: ArtifactStore, root: str, split: LoadedSplit, reader: FrameReader, shape_tail: tuple, dtype,
           meaning: str, what: str, positive_fraction: bool = True):
    shape = (split_len := len(split.item_ids), *shape_tail)
    with store.array_writer(shape, dtype, meaning) as (out, ref):
        for i in range(split_len):
            frame = np.asarray(reader(i))
            if frame.shape != tuple(shape_tail):
                raise SceneError(f"{root} ({split.name} frame {split.item_ids[i]})",
                                 f"{what} {frame.shape} but the split expects {shape_tail}")
            out[i] = frame
        # fraction of positive values (valid depth, moving pixels); not for images, where it is unused
        stat = float((out > 0).mean()) if positive_fraction and out.size else None
    return ref[0], stat


def store_loaded_scene(scene: LoadedScene, store: ArtifactStore, require_depth: bool) -> SceneArtifact:
    """Read every frame of ``scene`` and store it as stacked arrays (one ``.npy`` per quantity)."""
    if "train" not in scene.splits or not scene.splits["train"].item_ids:
        raise SceneError(scene.source.root, "no training frames")
    f = scene.factor
    hw = lambda s: (s.height, s.width)  # noqa: E731
    splits: dict[str, SplitArtifact] = {}
    stats: dict[str, float | None] = {"depth": None, "dynamic": None}
    for name, split in scene.splits.items():
        refs: dict[str, object] = {}
        if split.cam_from_world is not None:
            refs["cam_from_world"] = store.put_array(np.ascontiguousarray(split.cam_from_world, np.float64),
                                                     "cam_from_world float64 [N, 4, 4], OpenCV, "
                                                     + ("metres" if scene.metric_scale else "scene units"))
        if split.intrinsics is not None:
            refs["intrinsics"] = store.put_array(np.ascontiguousarray(split.intrinsics, np.float64),
                                                 f"K float64 [N, 3, 3] at factor {f}, pixel centres at 0")
        refs["rgb"], _ = _stack(store, scene.source.root, split, split.rgb, (*hw(split), 3), np.uint8,
                                "RGB uint8 [N, H, W, 3] as captured", "image",
                                positive_fraction=False)
        # after the images: they fail first
        if name == "train" and require_depth and scene.ships_depth and split.depth_m is None:
            raise SceneError(scene.missing_depth or scene.source.root,
                             "training depth is missing (set require_depth=False to estimate it)")
        if split.depth_m is not None and name == "train":
            refs["depth_m"], stats["depth"] = _stack(
                store, scene.source.root, split, split.depth_m, hw(split), np.float32,
                f"z-depth float32 [N, H, W], {split.depth_unit}, 0 = invalid", "depth")
        masks = {"dynamic_mask": "dynamic mask bool [N, H, W], True = moving object",
                 "covisible": "covisibility bool [N, H, W], True = seen by enough training frames (DyCheck)",
                 "unseen": "unseen bool [N, H, W], True = no training frame saw this surface"}
        for key, meaning in masks.items():
            reader = getattr(split, key)
            if reader is None or (key != "dynamic_mask" and name == "train"):
                continue
            refs[key], frac = _stack(store, scene.source.root, split, reader, hw(split), np.bool_, meaning, key)
            if key == "dynamic_mask" and name == "train":
                stats["dynamic"] = frac
        splits[name] = SplitArtifact(name=name, item_ids=split.item_ids, time_ids=split.time_ids,
                                     camera_ids=split.camera_ids, width=split.width, height=split.height, **refs)
    counts = {n: splits[n].num_frames if n in splits else 0 for n in ("train", "val", "beyond")}
    return SceneArtifact(
        source=scene.source, factor=f, fps=scene.fps, world_up=scene.world_up,
        normalized_from_world=scene.normalized_from_world, near_m=scene.near_m, far_m=scene.far_m,
        metric_scale=scene.metric_scale, splits=splits,
        poses_method="dataset" if splits["train"].cam_from_world is not None else None,
        fov_hint_deg=scene.fov_hint_deg,
        stats=IngestStats(num_train=counts["train"], num_val=counts["val"], num_beyond=counts["beyond"],
                          depth_valid_fraction=stats["depth"], dynamic_fraction=stats["dynamic"]),
    )
