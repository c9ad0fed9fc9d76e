"""Casual captures: a plain video file (mp4, mov, avi, mkv, webm) or a folder of images.

Nothing but colour frames is known: poses, depth and (unless given here)
intrinsics are left to the estimate stage, and the scale is arbitrary. Frames
are subsampled (``frame_step``, ``start_frame``, ``max_frames``) and resized
so the longer side is at most ``max_side_px``, all before anything is stored.
"""

from pathlib import Path

import cv2
import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from pastel_core.artifacts.models import SceneKind, SceneSource
from pastel_core.errors import SceneError
from pastel_core.fileio.images import read_scene_rgb
from pastel_core.fileio.llff import image_files
from pastel_core.fileio.resample import resize_rgb
from pastel_core.geometry.camera import intrinsics_matrix, scale_intrinsics
from pastel_core.scenes.frames import DEFAULT_FPS, LoadedScene, LoadedSplit

VIDEO_SUFFIXES = (".mp4", ".mov", ".avi", ".mkv", ".webm", ".m4v")


class CasualConfig(BaseModel):
    """How a plain video or image folder is turned into training frames."""

    model_config = ConfigDict(frozen=True, extra="forbid")
    frame_step: int = Field(1, ge=1, description="Keep every n-th frame of a video or image folder.")
    start_frame: int = Field(0, ge=0, description="First frame kept.")
    max_frames: int | None = Field(None, ge=2, description="Keep at most this many frames (None = all).")
    max_side_px: int = Field(480, ge=32, le=8192, description="Resize so the longer image side is at most this.")
    intrinsics: tuple[float, float, float, float] | None = Field(
        None, description="fx, fy, cx, cy in pixels of the original frames (pixel centres at integers); "
                          "None = estimated with the poses.")
    fps: float | None = Field(None, gt=0, description="Frame rate of an image folder (a video's own is used "
                                                      "otherwise); default 30.")
    fov_deg: float | None = Field(None, gt=1, lt=179, description="The camera's horizontal field of view, degrees: "
                                                                 "the focal length used when self-calibration is "
                                                                 "not confident (docs/inputs.md).")


def _selected(count: int, cfg: CasualConfig) -> list[int]:
    picks = list(range(cfg.start_frame, count, cfg.frame_step))
    return picks[: cfg.max_frames] if cfg.max_frames is not None else picks


def _target_size(width: int, height: int, cfg: CasualConfig) -> tuple[int, int]:
    factor = max(1.0, max(width, height) / cfg.max_side_px)
    return int(round(width / factor)), int(round(height / factor))


def _open_video(path: Path) -> cv2.VideoCapture:
    cap = cv2.VideoCapture(str(path))
    if not cap.isOpened():
        raise SceneError(path, "OpenCV (FFmpeg) cannot open this video")
    return cap


def probe_video(path: Path) -> None:
    """Check that ``path`` opens and decodes a first frame (``pastel run`` does, before anything starts).

    Raises:
        SceneError: naming the file, when it does not.
    """
    cap = _open_video(path)
    try:
        if not cap.read()[0]:
            raise SceneError(path, "the video has no decodable frame")
    finally:
        cap.release()


def _decode_video(path: Path, cfg: CasualConfig) -> tuple[list[np.ndarray], list[int], float, tuple[int, int]]:
    """Selected frames resized, their indices in the video, its fps and its original size (W, H)."""
    cap = _open_video(path)
    fps = float(cap.get(cv2.CAP_PROP_FPS)) or DEFAULT_FPS
    frames, kept, index, size = [], [], 0, None
    try:
        while cfg.max_frames is None or len(frames) < cfg.max_frames:
            ok, frame = cap.read()
            if not ok:
                break
            if size is None:
                size = (frame.shape[1], frame.shape[0])
                wh = _target_size(*size, cfg)
            if index >= cfg.start_frame and (index - cfg.start_frame) % cfg.frame_step == 0:
                frames.append(resize_rgb(np.ascontiguousarray(frame[..., ::-1]), wh))
                kept.append(index)
            index += 1
    finally:
        cap.release()
    if size is None:
        raise SceneError(path, "the video has no decodable frame")
    if len(frames) < 2:
        raise SceneError(path, f"{len(frames)} frame(s) selected of {index}; need at least 2 "
                               f"(start_frame={cfg.start_frame}, frame_step={cfg.frame_step})")
    return frames, kept, fps, size


def load_casual(source: SceneSource, cfg: CasualConfig) -> LoadedScene:
    """A video file or an image folder as a training split without cameras."""
    root = Path(source.root)
    if source.kind is SceneKind.VIDEO:
        frames, kept, fps, size = _decode_video(root, cfg)
        names = [f"{i:05d}" for i in kept]
        wh = (frames[0].shape[1], frames[0].shape[0])
        read = frames.__getitem__
    elif source.kind is SceneKind.IMAGES:
        every = image_files(root)
        files = [every[i] for i in _selected(len(every), cfg)]
        if len(files) < 2:
            raise SceneError(root, f"{len(files)} image(s) selected; need at least 2")
        first = read_scene_rgb(files[0])
        size = (first.shape[1], first.shape[0])
        wh = _target_size(*size, cfg)
        fps = cfg.fps or DEFAULT_FPS
        names = [p.stem for p in files]

        def read(i):
            return resize_rgb(read_scene_rgb(files[i], size), wh)
    else:
        raise SceneError(root, f"load_casual got a {source.kind.value} scene")
    n = len(names)
    K = None
    if cfg.intrinsics is not None:
        fx, fy, cx, cy = cfg.intrinsics
        K_full = intrinsics_matrix(fx, fy, cx, cy)
        K = np.repeat(scale_intrinsics(K_full, size[0] / wh[0]).numpy()[None], n, axis=0)
    train = LoadedSplit(name="train", item_ids=tuple(names), time_ids=tuple(range(n)), camera_ids=(0,) * n,
                        width=wh[0], height=wh[1], cam_from_world=None, intrinsics=K, rgb=read,
                        depth_unit="scene units")
    return LoadedScene(source=source, factor=1, fps=fps, world_up=None, near_m=None, far_m=None,
                       splits={"train": train}, metric_scale=False, fov_hint_deg=cfg.fov_deg)
