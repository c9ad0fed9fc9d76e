"""Kubric-4D scenes (GCD release layout, ``fileio/kubric.py``) in pastel's conventions.

The input is one view (4 by default, "the first dense low-down view" GCD
and CogNVS take as the monocular video); every other view is an evaluation
camera (split ``val``, camera id = view number). Depth is converted from
Kubric's distance to the camera centre into z-depth. Kubric-4D's objects are
all thrown into the scene, so the instance segmentation (id > 0) is the
dynamic mask. World: Kubric's, metres, z-up.
"""

from pathlib import Path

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

KUBRIC_WORLD_UP = (0.0, 0.0, 1.0)


class KubricConfig(BaseModel):
    """Which Kubric-4D views are the input and which evaluate."""

    model_config = ConfigDict(frozen=True, extra="forbid")
    input_view: int = Field(4, ge=0, description="View whose video is the monocular input (GCD/CogNVS: 4).")
    eval_views: tuple[int, ...] | None = Field(None, description="Evaluation views; None = every other view.")
    eval_time_step: int = Field(6, ge=1, description="Score every n-th time of the evaluation views.")


def _view_split(root: Path, name: str, views: list[int], factor: int, times_of) -> LoadedSplit:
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

    def depth(i):
        path = kub.depth_path(root, cams[i], times[i])
        ball = kub.read_ball_depth(path, wh_full)
        K_full = scale_intrinsics(torch.from_numpy(Ks_arr[i]), 1.0 / factor)
        return resize_depth(z_depth_from_ray_length(torch.from_numpy(ball), K_full).numpy(), wh)

    def moving(i):
        segm = kub.read_segmentation(kub.segmentation_path(root, cams[i], times[i]), wh_full)
        return resize_mask(segm > 0, wh)

    has = lambda path_of: all(path_of(root, c, t).is_file() for c, t in zip(cams, times, strict=True))  # noqa: E731
    return LoadedSplit(
        name=name, item_ids=tuple(items), time_ids=tuple(times), camera_ids=tuple(cams), width=width,
        height=height, cam_from_world=np.stack(poses), intrinsics=Ks_arr, rgb=rgb,
        depth_m=depth if name == "train" and has(kub.depth_path) else None,
        dynamic_mask=moving if has(kub.segmentation_path) else None,
    )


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
    splits = {"train": train}
    if eval_views:
        step = cfg.eval_time_step
        splits["val"] = _view_split(root, "val", eval_views, factor,
                                    lambda v: [t for t in kub.frame_times(root, v) if t % step == 0])
    fps = kub.read_view_meta(root, cfg.input_view).scene.frame_rate
    return LoadedScene(source=source, factor=factor, fps=fps, world_up=KUBRIC_WORLD_UP, near_m=None,
                       far_m=None, splits=splits, ships_depth=True,
                       missing_depth=kub.depth_path(root, cfg.input_view, train_times[0]))
