"""Kubric-4D scenes (GCD release layout, ``fileio/kubric.py``) in pastel's conventions.

The input is one view (4 by default, "the first dense low-down view" GCD
and CogNVS take as the monocular video); every other view is an evaluation
camera (split ``val``, camera id = view number). Depth is converted from
Kubric's distance to the camera centre into z-depth. Kubric-4D's objects are
all thrown into the scene, so the instance segmentation (id > 0) is the
dynamic mask. World: Kubric's, metres, z-up.

The ``val`` split gets covisibility masks (DyCheck's rule, so the masked
metrics exist) when the scene records what they are computed from: the
evaluation views' depth and segmentation and the objects' poses
(``kubric_covisibility.py``).
"""

import dataclasses
import functools
import logging
from collections.abc import Callable
from pathlib import Path

import cv2
import numpy as np
import torch
from pydantic import BaseModel, ConfigDict, Field

from pastel_core.artifacts.models import SceneSource
from pastel_core.errors import SceneError
from pastel_core.fileio import kubric as kub
from pastel_core.fileio.resample import resize_depth, resize_mask, resize_rgb
from pastel_core.geometry.camera import scale_intrinsics, scaled_image_size, z_depth_from_ray_length
from pastel_core.geometry.convert import cam_from_world_from_kubric, intrinsics_from_kubric
from pastel_core.scenes.frames import LoadedScene, LoadedSplit
from pastel_core.scenes.kubric_covisibility import KubricCovisibility, world_from_instances

log = logging.getLogger(__name__)
KUBRIC_WORLD_UP = (0.0, 0.0, 1.0)


class KubricConfig(BaseModel):
    """Which Kubric-4D views are the input and which evaluate."""

    model_config = ConfigDict(frozen=True, extra="forbid")
    input_view: int = Field(4, ge=0, description="View whose video is the monocular input (GCD/CogNVS: 4).")
    eval_views: tuple[int, ...] | None = Field(None, description="Evaluation views; None = every other view.")
    eval_time_step: int = Field(6, ge=1, description="Score every n-th time of the evaluation views.")


@dataclasses.dataclass(frozen=True)
class _Views:
    """A split and the readers covisibility needs: z-depth and segmentation ids at the split's size (None: files
    missing), z-depth at the files' size."""

    split: LoadedSplit
    depth: Callable[[int], np.ndarray] | None
    ids: Callable[[int], np.ndarray] | None
    full_depth: Callable[[int], np.ndarray]
    factor: float


def _view_split(root: Path, name: str, views: list[int], factor: int, times_of) -> _Views:
    items, times, cams, poses, Ks = [], [], [], [], []
    wh_full = None
    for view in views:
        meta = kub.read_view_meta(root, view)
        res = tuple(meta.scene.resolution)
        if wh_full is not None and res != wh_full:
            raise SceneError(kub.view_json_path(root, view), f"resolution {res} differs from view "
                                                             f"{views[0]}'s {wh_full}")
        wh_full = res
        K = scale_intrinsics(intrinsics_from_kubric(torch.tensor(meta.camera.K), *res), float(factor)).numpy()
        for t in times_of(view):
            if t >= meta.scene.num_frames:
                raise SceneError(kub.rgba_path(root, view, t), f"frame {t} but the metadata has "
                                                              f"{meta.scene.num_frames} frames")
            items.append(f"v{view}_{t:05d}")
            times.append(t)
            cams.append(view)
            poses.append(cam_from_world_from_kubric(torch.tensor(meta.camera.quaternions[t]),
                                                    torch.tensor(meta.camera.positions[t])).numpy())
            Ks.append(K)
    width, height = scaled_image_size(*wh_full, factor)
    wh = (width, height)
    Ks_arr = np.stack(Ks)

    def rgb(i):
        return resize_rgb(kub.read_rgb(kub.rgba_path(root, cams[i], times[i]), wh_full), wh)

    def full_depth(i):
        path = kub.depth_path(root, cams[i], times[i])
        ball = kub.read_ball_depth(path, wh_full)
        K_full = scale_intrinsics(torch.from_numpy(Ks_arr[i]), 1.0 / factor)
        return z_depth_from_ray_length(torch.from_numpy(ball), K_full).numpy()

    def depth(i):
        return resize_depth(full_depth(i), wh)

    def segmentation(i):
        return kub.read_segmentation(kub.segmentation_path(root, cams[i], times[i]), wh_full)

    def ids(i):
        segm = segmentation(i)
        return segm if wh == wh_full else cv2.resize(segm, wh, interpolation=cv2.INTER_NEAREST)

    def moving(i):
        return resize_mask(segmentation(i) > 0, wh)

    has = lambda path_of: all(path_of(root, c, t).is_file() for c, t in zip(cams, times, strict=True))  # noqa: E731
    has_depth, has_segmentation = has(kub.depth_path), has(kub.segmentation_path)
    return _Views(LoadedSplit(
        name=name, item_ids=tuple(items), time_ids=tuple(times), camera_ids=tuple(cams), width=width,
        height=height, cam_from_world=np.stack(poses), intrinsics=Ks_arr, rgb=rgb,
        depth_m=depth if name == "train" and has_depth else None,
        dynamic_mask=moving if has_segmentation else None,
    ), depth if has_depth else None, ids if has_segmentation else None, full_depth, float(factor))


def _with_covisibility(root: Path, train: _Views, val: _Views, meta: kub.KubricViewMeta) -> LoadedSplit:
    """``val.split`` with covisibility masks, when the scene holds what they are computed from."""
    missing = [what for what, ok in (("the input view's depth", train.depth is not None),
                                     ("the evaluation views' depth", val.depth is not None),
                                     ("the evaluation views' segmentation", val.ids is not None),
                                     ("the objects' poses (metadata 'instances')", meta.instances is not None))
               if not ok]
    if missing:
        log.info("%s: no covisibility masks (masked metrics undefined): missing %s", root, ", ".join(missing))
        return val.split
    instances = meta.instances
    poses = (world_from_instances(np.array([o.positions for o in instances]),
                                  np.array([o.quaternions for o in instances]))
             if instances else torch.zeros(meta.scene.num_frames, 0, 4, 4, dtype=torch.float64))
    t_split = train.split

    @functools.cache
    def counter() -> KubricCovisibility:
        # The training frames at the files' size, as the synthetic scenes' masks are counted: at a reduced
        # size a grazing surface changes depth by more than the tolerance from one pixel to the next.
        depth = torch.from_numpy(np.stack([train.full_depth(i) for i in range(len(t_split.item_ids))]))
        K_full = scale_intrinsics(torch.from_numpy(t_split.intrinsics[0]), 1.0 / train.factor)
        return KubricCovisibility(torch.from_numpy(t_split.cam_from_world), K_full, depth, list(t_split.time_ids),
                                  poses)

    v = val.split

    def covisible(i):
        try:
            return counter().covisible(torch.from_numpy(v.cam_from_world[i]), torch.from_numpy(v.intrinsics[i]),
                                       torch.from_numpy(val.depth(i)), torch.from_numpy(val.ids(i).astype(np.int64)),
                                       v.time_ids[i])
        except ValueError as err:
            raise SceneError(kub.segmentation_path(root, v.camera_ids[i], v.time_ids[i]), str(err)) from None

    return dataclasses.replace(v, covisible=covisible)


def load_kubric(source: SceneSource, factor: int, cfg: KubricConfig) -> LoadedScene:
    """A Kubric-4D scene folder ``scn{idx}``: the input view as ``train``, the others as ``val``."""
    root = Path(source.root)
    views = kub.view_ids(root)
    if cfg.input_view not in views:
        raise SceneError(kub.view_json_path(root, cfg.input_view),
                         f"input view {cfg.input_view} has no metadata (views present: {views})")
    train_times = kub.frame_times(root, cfg.input_view)
    if not train_times:
        raise SceneError(kub.frames_dir(root, cfg.input_view), "no rgba_*.png frames")
    train = _view_split(root, "train", [cfg.input_view], factor, lambda v: train_times)
    eval_views = [v for v in (cfg.eval_views if cfg.eval_views is not None else views) if v != cfg.input_view]
    missing = [v for v in eval_views if v not in views]
    if missing:
        raise SceneError(kub.view_json_path(root, missing[0]), f"evaluation view {missing[0]} has no metadata")
    meta = kub.read_view_meta(root, cfg.input_view)
    splits = {"train": train.split}
    if eval_views:
        step = cfg.eval_time_step
        val = _view_split(root, "val", eval_views, factor,
                          lambda v: [t for t in kub.frame_times(root, v) if t % step == 0])
        splits["val"] = _with_covisibility(root, train, val, meta)
    fps = meta.scene.frame_rate
    return LoadedScene(source=source, factor=factor, fps=fps, world_up=KUBRIC_WORLD_UP, near_m=None,
                       far_m=None, splits=splits, ships_depth=True,
                       missing_depth=kub.depth_path(root, cfg.input_view, train_times[0]))
