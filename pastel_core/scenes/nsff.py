"""NSFF / Nvidia Dynamic Scenes (LLFF layout, ``fileio/llff.py``) in pastel's conventions.

Poses are in LLFF's world (arbitrary scale: the release's COLMAP
reconstruction), so ``metric_scale`` is false and depth is left to the
estimate stage (the shipped ``disp/`` is relative MiDaS disparity). Frames are
the training split in file order, time = index.

The evaluation split is the Nvidia Dynamic Scenes protocol of DynamicNeRF
(Gao et al. 2021), which the literature's Nvidia / NSFF tables use: the
training video takes frame ``i`` from rig camera ``i mod 12 + 1``, and the
evaluation views are rig camera 1 (``eval_cameras``) at every time, from the
release's ``mv_images/{t:05d}/cam01.jpg``. The rig is static, so camera
``k``'s pose is that of training frame ``k - 1``. A scene without
``mv_images/`` has no evaluation split (the holdout protocol then scores it).
"""

from pathlib import Path

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from pastel_core.artifacts.models import SceneSource
from pastel_core.errors import SceneError
from pastel_core.fileio import llff
from pastel_core.fileio.images import read_scene_mask, read_scene_rgb
from pastel_core.fileio.resample import resize_mask, resize_rgb
from pastel_core.geometry.camera import intrinsics_matrix, scaled_image_size
from pastel_core.scenes.frames import LoadedScene, LoadedSplit

NSFF_FPS = 30.0  # not recorded in the layout; the Nvidia rig films at 30 fps


class NsffConfig(BaseModel):
    """Which rig cameras of an Nvidia Dynamic Scenes release evaluate."""

    model_config = ConfigDict(frozen=True, extra="forbid")
    eval_cameras: tuple[int, ...] = Field((1,), description="Rig cameras (1-based, as mv_images/ names them) "
                                                            "scored at every time (DynamicNeRF: camera 1).")


def _multiview_split(root: Path, train: LoadedSplit, cameras: tuple[int, ...]) -> LoadedSplit | None:
    """The rig cameras at every time ``mv_images/`` holds, or None when it holds none of them."""
    items, times, cams, files = [], [], [], []
    for t in llff.multiview_times(root):
        for k in cameras:
            if t < len(train.item_ids) and (path := llff.multiview_image(root, t, k)) is not None:
                items.append(f"cam{k:02d}_{t:05d}")
                times.append(t)
                cams.append(k)
                files.append(path)
    if not items:
        return None
    too_many = [k for k in cameras if k > len(train.item_ids)]
    if too_many:
        raise SceneError(llff.scene_dir(root) / "mv_images", f"rig camera {too_many[0]} but only "
                                                             f"{len(train.item_ids)} training frames give poses")
    wh = (train.width, train.height)

    def rgb(i):
        return resize_rgb(read_scene_rgb(files[i]), wh)

    poses = np.stack([train.cam_from_world[k - 1] for k in cams])
    Ks = np.stack([train.intrinsics[k - 1] for k in cams])
    return LoadedSplit(name="val", item_ids=tuple(items), time_ids=tuple(times), camera_ids=tuple(cams),
                       width=train.width, height=train.height, cam_from_world=poses, intrinsics=Ks, rgb=rgb)


def load_nsff(source: SceneSource, factor: int, cfg: NsffConfig = NsffConfig()) -> LoadedScene:  # noqa: B008
    root = Path(source.root)
    base = llff.scene_dir(root)
    poses_path = base / "poses_bounds.npy"
    world_from_llff, hwf, near_far = llff.read_poses_bounds(poses_path)
    folder, k = llff.images_dir(root, factor)
    files = llff.image_files(folder)
    if len(files) != len(world_from_llff):
        raise SceneError(folder, f"{len(files)} images but {poses_path.name} has {len(world_from_llff)} poses")
    full_h, full_w, focal = (float(x) for x in hwf[0])
    first = read_scene_rgb(files[0])
    folder_wh = (first.shape[1], first.shape[0])
    # Output size: the scene's factor relative to the full-size images.
    width, height = scaled_image_size(int(round(full_w)), int(round(full_h)), factor)
    if k is None:  # a sized folder: use it at its own size
        width, height = folder_wh
    # LLFF's principal point is the image centre, W / 2 from the corner: (W - 1) / 2 in pastel's pixels.
    K = intrinsics_matrix(focal * width / full_w, focal * height / full_h, (width - 1) / 2,
                          (height - 1) / 2).numpy()
    n = len(files)
    wh = (width, height)

    def rgb(i):
        return resize_rgb(read_scene_rgb(files[i], folder_wh), wh)

    mask_dir = base / "motion_masks"
    masks = llff.image_files(mask_dir) if mask_dir.is_dir() else []
    if masks and len(masks) != n:
        raise SceneError(mask_dir, f"{len(masks)} masks for {n} images")

    def moving(i):
        mask = read_scene_mask(masks[i])
        if mask.shape != first.shape[:2]:
            raise SceneError(masks[i], f"mask {mask.shape[1]}x{mask.shape[0]} but the images are "
                                       f"{folder_wh[0]}x{folder_wh[1]}")
        return resize_mask(mask, wh)

    train = LoadedSplit(
        name="train", item_ids=tuple(p.stem for p in files), time_ids=tuple(range(n)), camera_ids=(0,) * n,
        width=width, height=height, cam_from_world=llff.cam_from_world_from_llff(world_from_llff),
        intrinsics=np.repeat(K[None], n, axis=0), rgb=rgb, dynamic_mask=moving if masks else None,
        depth_unit="scene units",
    )
    splits = {"train": train}
    if (val := _multiview_split(root, train, cfg.eval_cameras)) is not None:
        splits["val"] = val
    return LoadedScene(source=source, factor=factor, fps=NSFF_FPS, world_up=None,
                       near_m=float(near_far[:, 0].min()), far_m=float(near_far[:, 1].max()),
                       splits=splits, metric_scale=False)
