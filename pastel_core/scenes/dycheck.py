"""DyCheck iPhone scenes in pastel's conventions.

Cameras become ``cam_from_world`` (OpenCV, raw Record3D world in metres) and
intrinsics at the requested factor with pixel centres at integers; the
``scene.json`` normalisation is recorded as ``normalized_from_world`` (a
Sim(3)) rather than applied, so depth stays in metres. DyCheck evaluates at
factor 2 (360x480 for the iPhone scenes), the default here.
"""

from dataclasses import dataclass
from pathlib import Path

import torch
from jaxtyping import Float
from torch import Tensor

from pastel_core.artifacts.models import SceneSource, Sim3
from pastel_core.errors import ConventionError, SceneError
from pastel_core.fileio import dycheck as reader
from pastel_core.fileio import dycheck_layout as layout
from pastel_core.geometry.camera import scale_intrinsics, scaled_image_size
from pastel_core.geometry.convert import cam_from_world_from_nerfies, intrinsics_from_nerfies
from pastel_core.scenes.frames import LoadedScene, LoadedSplit

DYCHECK_EVAL_FACTOR = 2


@dataclass(frozen=True)
class SplitCameras:
    """The cameras of one split, at the scene's factor."""

    name: str
    item_ids: tuple[str, ...]
    time_ids: tuple[int, ...]
    camera_ids: tuple[int, ...]
    cam_from_world: Float[Tensor, "N 4 4"]
    intrinsics: Float[Tensor, "N 3 3"]
    width: int
    height: int


@dataclass(frozen=True)
class DycheckScene:
    """A DyCheck scene folder opened at one image factor (files not yet read)."""

    root: Path
    factor: int
    fps: float
    world_up: tuple[float, float, float]
    normalized_from_world: Sim3
    near_m: float
    far_m: float
    splits: dict[str, SplitCameras]


def _split_cameras(root: Path, split: reader.DycheckSplit, name: str, factor: int) -> SplitCameras:
    poses, intrinsics, sizes = [], [], set()
    for item in split.frame_names:
        cam = reader.read_camera(root, item)
        try:
            poses.append(cam_from_world_from_nerfies(
                torch.tensor(cam.orientation, dtype=torch.float64), torch.tensor(cam.position, dtype=torch.float64)))
        except ConventionError as exc:
            raise SceneError(layout.camera_path(root, item), str(exc)) from None
        if any(abs(d) > 1e-6 for d in (*cam.radial_distortion, *cam.tangential_distortion)):
            raise SceneError(layout.camera_path(root, item), "lens distortion is not supported; "
                             "expected undistorted images (radial/tangential all 0)")
        intrinsics.append(intrinsics_from_nerfies(cam.focal_length, cam.principal_point, cam.skew,
                                                  cam.pixel_aspect_ratio))
        sizes.add(scaled_image_size(cam.image_size[0], cam.image_size[1], factor))
    if len(sizes) > 1:
        raise SceneError(root / "camera", f"split {name!r} mixes image sizes {sorted(sizes)}; expected one")
    width, height = sizes.pop() if sizes else (1, 1)
    K = torch.stack(intrinsics) if intrinsics else torch.zeros(0, 3, 3, dtype=torch.float64)
    return SplitCameras(
        name=name, item_ids=split.frame_names, time_ids=split.time_ids, camera_ids=split.camera_ids,
        cam_from_world=torch.stack(poses) if poses else torch.zeros(0, 4, 4, dtype=torch.float64),
        intrinsics=scale_intrinsics(K, float(factor)), width=width, height=height,
    )


def open_dycheck(root: Path, factor: int = DYCHECK_EVAL_FACTOR,
                 splits: tuple[str, ...] = ("train", "val", "beyond")) -> DycheckScene:
    """Read and validate a DyCheck scene's metadata and cameras.

    ``train`` is required; ``val`` and ``beyond`` are read when their split
    file exists. Raises ``SceneError`` naming the first bad file.
    """
    root = Path(root)
    dataset = reader.read_model(layout.dataset_json_path(root), reader.DycheckDataset)
    scene_json = reader.read_model(layout.scene_json_path(root), reader.DycheckSceneJson)
    extra = reader.read_model(layout.extra_json_path(root), reader.DycheckExtra)
    if dataset.count != len(dataset.ids):
        raise SceneError(layout.dataset_json_path(root), f"count {dataset.count} but {len(dataset.ids)} ids")
    up = torch.tensor(extra.up, dtype=torch.float64)
    if up.norm() < 1e-6:
        raise SceneError(layout.extra_json_path(root), "'up' is the zero vector")
    up = up / up.norm()
    result: dict[str, SplitCameras] = {}
    for name in splits:
        if name != "train" and not layout.split_path(root, name).exists():
            continue
        split = reader.read_split(root, name)
        expected = {"train": dataset.train_ids, "val": dataset.val_ids}.get(name)
        if expected is not None and tuple(expected) != split.frame_names:
            raise SceneError(layout.split_path(root, name),
                             f"{len(split.frame_names)} frames disagree with dataset.json's {name}_ids "
                             f"({len(expected)} ids)")
        result[name] = _split_cameras(root, split, name, factor)
    if not result["train"].item_ids:
        raise SceneError(layout.split_path(root, "train"), "no training frames")
    scale = scene_json.scale
    center = torch.tensor(scene_json.center, dtype=torch.float64)
    return DycheckScene(
        root=root, factor=factor, fps=extra.fps, world_up=tuple(up.tolist()),
        normalized_from_world=Sim3(scale=scale, translation=tuple((-scale * center).tolist())),
        near_m=scene_json.near / scale, far_m=scene_json.far / scale, splits=result,
    )


def _optional_masks(paths: list[Path], wh: tuple[int, int]):
    """A reader when every frame has a mask, None when none has; some is an error."""
    present = [p.is_file() for p in paths]
    if not any(present):
        return None
    if not all(present):
        raise SceneError(paths[present.index(False)],
                         f"mask is missing while {sum(present)} of {len(paths)} frames have one")
    return lambda i: reader.read_mask(paths[i], wh)


def _loaded_split(root: Path, factor: int, cams: SplitCameras) -> LoadedSplit:
    name, wh, items = cams.name, (cams.width, cams.height), cams.item_ids
    depth = None
    if name == "train" and any(layout.depth_path(root, g, items[0]).is_file() for g in (factor, 1)):
        depth = lambda i: reader.read_depth(root, factor, items[i], wh)  # noqa: E731
    evaluation = name != "train"
    return LoadedSplit(
        name=name, item_ids=items, time_ids=cams.time_ids, camera_ids=cams.camera_ids,
        width=cams.width, height=cams.height, cam_from_world=cams.cam_from_world.numpy(),
        intrinsics=cams.intrinsics.numpy(), rgb=lambda i: reader.read_rgb(root, factor, items[i], wh),
        depth_m=depth,
        dynamic_mask=_optional_masks([layout.dynamic_mask_path(root, factor, i) for i in items], wh),
        covisible=_optional_masks([layout.covisible_path(root, factor, name, i) for i in items], wh)
        if evaluation else None,
        unseen=_optional_masks([layout.unseen_path(root, factor, name, i) for i in items], wh)
        if evaluation else None,
    )


def load_dycheck(source: SceneSource, factor: int, splits: tuple[str, ...]) -> LoadedScene:
    """A DyCheck-layout scene (real or synthetic) with its frame readers."""
    root = Path(source.root)
    scene = open_dycheck(root, factor, splits)
    loaded = {name: _loaded_split(root, factor, cams) for name, cams in scene.splits.items()}
    return LoadedScene(source=source, factor=factor, fps=scene.fps, world_up=scene.world_up,
                       near_m=scene.near_m, far_m=scene.far_m, splits=loaded,
                       normalized_from_world=scene.normalized_from_world,
                       missing_depth=layout.depth_path(root, factor, loaded["train"].item_ids[0]),
                       ships_depth=True)
