"""Write a generated scene in the other layouts pastel reads: Kubric-4D (GCD
release), NSFF/LLFF, a plain video file and an image folder.

Each exporter reads the DyCheck-layout scene at 1x through ``load_dycheck``
and writes exactly the files its format's readers expect, so every loader is
tested on a scene whose ground truth is known. What a format cannot hold is
dropped and said here: LLFF has no principal point (it is the image centre);
Kubric-4D has no covisibility masks (its loader computes them from what the
export writes, which the generator's own masks then check); a video holds
only the training frames.

Kubric-4D and NSFF hold more than the DyCheck layout does: every view's depth,
the objects' ids and poses (Kubric-4D), and every camera at every time
(``mv_images/``, NSFF). For those the exporter rebuilds the scene from its
provenance (``pastel_synth.json``: the generator's config and seed) and
renders them.
"""

import json
from pathlib import Path

import numpy as np
import torch

from pastel_core.artifacts.models import SceneKind, SceneSource
from pastel_core.fileio import dycheck_layout as layout
from pastel_core.fileio import kubric as kub
from pastel_core.fileio.atomic import atomic_open
from pastel_core.fileio.dycheck_writer import staging_dir, write_json
from pastel_core.fileio.images import write_png
from pastel_core.fileio.video import write_lossless_video, write_mp4
from pastel_core.geometry.camera import ray_directions
from pastel_core.geometry.se3 import rotmat_to_quat, se3_inverse
from pastel_core.scenes.dycheck import load_dycheck
from pastel_core.scenes.frames import LoadedScene, LoadedSplit
from pastel_core.synth.config import SynthConfig
from pastel_core.synth.generate import _draw, _to_u8
from pastel_core.synth.render import CameraRays, SceneShader, ViewRender, ViewRenderer
from pastel_core.synth.scene import SynthScene

LAYOUTS = ("dycheck", "kubric4d", "nsff", "video", "images")


def _open(dycheck_root: Path) -> LoadedScene:
    source = SceneSource(kind=SceneKind.DYCHECK, name=Path(dycheck_root).name, root=str(Path(dycheck_root).resolve()),
                         fingerprint="0" * 64, num_files=0, total_bytes=0)
    return load_dycheck(source, 1, ("train", "val", "beyond"))


class _Geometry:
    """The generated scene rebuilt from its provenance: what a view shows (depth, object ids) at any time."""

    def __init__(self, provenance: dict) -> None:
        self.cfg = SynthConfig.model_validate(provenance["config"])
        self.scene: SynthScene = _draw(self.cfg, int(provenance["seed"]))[0]
        self.shader = SceneShader(self.scene)

    @staticmethod
    def of(dycheck_root: Path) -> "_Geometry | None":
        """The scene's geometry, or None when it has no provenance (not a generated scene)."""
        path = layout.synth_json_path(dycheck_root)
        return _Geometry(json.loads(path.read_text())) if path.is_file() else None

    def view(self, cam_from_world: np.ndarray, K: np.ndarray, width: int, height: int, t: int,
             colour: bool = False) -> ViewRender:
        rays = CameraRays(torch.from_numpy(K).float(), width, height, supersample=1 if not colour else
                          self.cfg.supersample)
        renderer = ViewRenderer(self.shader, torch.from_numpy(cam_from_world).float(), rays,
                                octaves=self.cfg.noise_octaves if colour else 1, chunk_rays=self.cfg.chunk_rays,
                                colour=colour)
        return renderer.render(t)

    def moving_ids(self, view: ViewRender) -> np.ndarray:
        """Object ids where a moving object is seen, 0 elsewhere (static objects count as background)."""
        ids = view.object_index.numpy()
        return np.where(self.scene.moving().numpy()[ids], ids, 0).astype(np.uint8)

    def instances(self, num_frames: int) -> list[dict]:
        """Kubric's ``instances``: objects 1..K in segmentation order, their world pose per frame."""
        poses = self.scene.world_from_object(torch.arange(num_frames))  # [T, K, 4, 4], object 0 = the room
        out = []
        for k in range(1, poses.shape[1]):
            out.append({"positions": poses[:, k, :3, 3].tolist(),
                        "quaternions": rotmat_to_quat(poses[:, k, :3, :3]).tolist()})
        return out


def _kubric_camera(cam_from_world: np.ndarray) -> tuple[list[float], list[float]]:
    """Blender camera-to-world (OpenGL axes) as a (w, x, y, z) quaternion and a position."""
    world_from_cam = se3_inverse(torch.from_numpy(cam_from_world))
    world_from_gl = world_from_cam[:3, :3] * torch.tensor([1.0, -1.0, -1.0], dtype=torch.float64)
    return rotmat_to_quat(world_from_gl).tolist(), world_from_cam[:3, 3].tolist()


def _kubric_K(K: np.ndarray, width: int, height: int) -> list[list[float]]:
    """Kubric's normalised intrinsics with Blender's sign flips (``PerspectiveCamera.intrinsics``)."""
    fx, fy = K[0, 0] / width, K[1, 1] / height
    px, py = (K[0, 2] + 0.5) / width, (K[1, 2] + 0.5) / height  # corner origin, normalised
    return [[fx, 0.0, -px], [0.0, -fy, -py], [0.0, 0.0, -1.0]]


def export_kubric(dycheck_root: Path, out_dir: Path, fps: float = 24.0) -> Path:
    """``out_dir`` (named ``scn{idx:05d}``) in the GCD Kubric-4D layout: training frames as view 4,
    every evaluation camera as another view; returns ``out_dir``.

    A generated scene (one with provenance) also gets what real Kubric-4D scenes hold: every view's depth,
    the moving objects' ids as segmentation and the objects' poses (``instances``). Without provenance the
    evaluation views have no depth and the segmentation is the dynamic mask (0/1).
    """
    scene = _open(dycheck_root)
    geometry = _Geometry.of(dycheck_root)
    train = scene.splits["train"]
    num_frames = max(train.time_ids) + 1
    eval_cams: dict[int, tuple[LoadedSplit, list[int]]] = {}
    for split in (s for n, s in scene.splits.items() if n != "train"):
        for cam in sorted(set(split.camera_ids)):
            eval_cams[cam] = (split, [i for i, c in enumerate(split.camera_ids) if c == cam])
    view_of = dict(zip(sorted(eval_cams), [v for v in range(len(eval_cams) + 1) if v != 4], strict=False))
    with staging_dir(out_dir) as root:
        name = Path(out_dir).name

        def write_view(view: int, split: LoadedSplit, indices: list[int], is_train: bool) -> None:
            poses = {split.time_ids[i]: split.cam_from_world[i] for i in indices}
            K = split.intrinsics[indices[0]]
            rays = ray_directions(torch.from_numpy(K), split.height, split.width).norm(dim=-1).numpy()
            quats, positions = [], []
            for t in range(num_frames):
                nearest = min(poses, key=lambda s, t=t: abs(s - t))  # static views: one pose for every time
                q, p = _kubric_camera(poses[nearest])
                quats.append(q)
                positions.append(p)
            for i in indices:
                t = split.time_ids[i]
                rgba = np.concatenate([split.rgb(i), np.full((split.height, split.width, 1), 255, np.uint8)], -1)
                write_png(kub.rgba_path(root, view, t), rgba)
                shown = None if geometry is None else geometry.view(split.cam_from_world[i], split.intrinsics[i],
                                                                    split.width, split.height, t)
                if shown is not None:
                    write_png(kub.segmentation_path(root, view, t), geometry.moving_ids(shown))
                elif split.dynamic_mask is not None:
                    write_png(kub.segmentation_path(root, view, t), split.dynamic_mask(i).astype(np.uint8))
                depth = split.depth_m(i) if is_train and split.depth_m is not None else (
                    None if shown is None else shown.depth_m.numpy())
                if depth is not None:
                    kub.write_ball_depth(kub.depth_path(root, view, t), depth * rays)
            meta = {"scene": {"resolution": [split.width, split.height], "num_frames": num_frames,
                              "frame_rate": fps},
                    "camera": {"K": _kubric_K(K, split.width, split.height), "quaternions": quats,
                               "positions": positions}}
            if geometry is not None:
                meta["instances"] = geometry.instances(num_frames)
            write_json(root / f"{name}_p0_v{view}.json", meta)

        write_view(4, train, list(range(len(train.item_ids))), is_train=True)
        for cam, (split, indices) in eval_cams.items():
            write_view(view_of[cam], split, indices, is_train=False)
    return Path(out_dir)


def export_nsff(dycheck_root: Path, out_dir: Path, cameras: tuple[int, ...] = (1,)) -> Path:
    """``out_dir`` in the NSFF/LLFF layout: poses_bounds.npy, images/, motion_masks/; for a generated scene
    also the Nvidia release's ``mv_images/{t:05d}/cam{k:02d}.png``: the views from training frame ``k - 1``'s
    camera at every time (the rig cameras of the Nvidia protocol)."""
    scene = _open(dycheck_root)
    geometry = _Geometry.of(dycheck_root)
    train = scene.splits["train"]
    with staging_dir(out_dir) as root:
        if geometry is not None:
            for t in train.time_ids:
                for k in cameras:
                    shown = geometry.view(train.cam_from_world[k - 1], train.intrinsics[k - 1], train.width,
                                          train.height, t, colour=True)
                    write_png(root / "mv_images" / f"{t:05d}" / f"cam{k:02d}.png", _to_u8(shown.rgb))
        rows = []
        for i in range(len(train.item_ids)):
            world_from_cam = np.linalg.inv(train.cam_from_world[i])
            right, down, forward, centre = (world_from_cam[:3, j] for j in range(4))
            K = train.intrinsics[i]
            hwf = np.array([train.height, train.width, K[0, 0]])
            pose = np.stack([down, right, -forward, centre, hwf], axis=1)  # LLFF [down, right, back | t | hwf]
            depth = train.depth_m(i) if train.depth_m is not None else np.ones(1)
            valid = depth[depth > 0]
            rows.append(np.concatenate([pose.reshape(-1), [valid.min() * 0.9, valid.max() * 1.1]]))
            write_png(root / "images" / f"{i:05d}.png", train.rgb(i))
            if train.dynamic_mask is not None:
                write_png(root / "motion_masks" / f"{i:05d}.png", np.where(train.dynamic_mask(i), 255, 0)
                          .astype(np.uint8))
        with atomic_open(root / "poses_bounds.npy") as handle:
            np.save(handle, np.stack(rows))
    return Path(out_dir)


def export_video(dycheck_root: Path, out_file: Path, fps: float = 30.0, lossless: bool = False) -> Path:
    """The training frames as a video file (MPEG-4 ``.mp4``, or lossless FFV1 ``.mkv``)."""
    train = _open(dycheck_root).splits["train"]
    frames = np.stack([train.rgb(i) for i in range(len(train.item_ids))])
    out_file = Path(out_file)
    out_file.parent.mkdir(parents=True, exist_ok=True)
    (write_lossless_video if lossless else write_mp4)(out_file, frames, fps)
    return out_file


def export_images(dycheck_root: Path, out_dir: Path) -> Path:
    """The training frames as ``out_dir/{i:05d}.png``."""
    train = _open(dycheck_root).splits["train"]
    with staging_dir(out_dir) as root:
        for i in range(len(train.item_ids)):
            write_png(root / f"{i:05d}.png", train.rgb(i))
    return Path(out_dir)


def ground_truth(dycheck_root: Path) -> dict:
    """The training cameras, intrinsics and depth of the scene, to score estimates against."""
    train = _open(dycheck_root).splits["train"]
    depth = None if train.depth_m is None else np.stack([train.depth_m(i) for i in range(len(train.item_ids))])
    masks = None if train.dynamic_mask is None else np.stack(
        [train.dynamic_mask(i) for i in range(len(train.item_ids))])
    return {"cam_from_world": train.cam_from_world, "intrinsics": train.intrinsics, "depth_m": depth,
            "dynamic_mask": masks}



def export_scene(dycheck_root: Path, out: Path, layout: str) -> Path:
    """Export to one of ``LAYOUTS`` other than dycheck (``video``: ``.mkv`` is lossless, else MPEG-4)."""
    if layout == "kubric4d":
        return export_kubric(dycheck_root, out)
    if layout == "nsff":
        return export_nsff(dycheck_root, out)
    if layout == "video":
        return export_video(dycheck_root, out, lossless=Path(out).suffix.lower() == ".mkv")
    if layout == "images":
        return export_images(dycheck_root, out)
    raise ValueError(f"layout {layout!r}: expected one of {LAYOUTS[1:]}")
