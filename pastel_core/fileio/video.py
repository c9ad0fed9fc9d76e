"""Videos for people: MP4 previews (OpenCV's MPEG-4 Part 2 encoder, lossy)
and lossless FFV1 in Matroska (exact frames, tested by a round trip). The
pipeline itself reads the store's arrays, never these."""

from pathlib import Path

import cv2
import numpy as np

from pastel_core.errors import ArtifactError


def write_mp4(path: Path, frames_rgb: np.ndarray, fps: float = 10.0) -> None:
    """Write ``[L, H, W, 3]`` uint8 RGB frames; odd sizes are padded by one black pixel."""
    _write(path, frames_rgb, fps, "mp4v")


def write_lossless_video(path: Path, frames_rgb: np.ndarray, fps: float = 10.0) -> None:
    """Write ``[L, H, W, 3]`` uint8 RGB frames as FFV1 in Matroska (``.mkv``), bit-exact; odd sizes
    are padded by one black pixel (the encoder drops an odd last row or column)."""
    _write(path, frames_rgb, fps, "FFV1")


def read_video(path: Path, height: int | None = None, width: int | None = None) -> np.ndarray:
    """All frames of a video as ``[L, H, W, 3]`` uint8 RGB, cropped to ``height x width`` when given."""
    cap = cv2.VideoCapture(str(path))
    if not cap.isOpened():
        raise ArtifactError(path, "OpenCV cannot open this video")
    frames = []
    try:
        while True:
            ok, frame = cap.read()
            if not ok:
                break
            frames.append(frame[..., ::-1])
    finally:
        cap.release()
    if not frames:
        raise ArtifactError(path, "the video has no decodable frame")
    return np.stack(frames)[:, :height, :width]


def _write(path: Path, frames_rgb: np.ndarray, fps: float, fourcc: str) -> None:
    """Write frames, padded to even sizes (MPEG-4 needs them; FFV1 drops an odd last row or column)."""
    frames_rgb = np.asarray(frames_rgb)
    if frames_rgb.ndim != 4 or frames_rgb.shape[-1] != 3 or frames_rgb.dtype != np.uint8:
        raise ArtifactError(path, f"expected uint8 frames [L, H, W, 3], got {frames_rgb.dtype} {frames_rgb.shape}")
    _, height, width, _ = frames_rgb.shape
    out_w, out_h = width + width % 2, height + height % 2
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*fourcc), fps, (out_w, out_h))
    if not writer.isOpened():
        raise ArtifactError(path, f"OpenCV cannot open a {fourcc} writer here")
    try:
        canvas = np.zeros((out_h, out_w, 3), np.uint8)
        for frame in frames_rgb:
            canvas[:height, :width] = frame[..., ::-1]
            writer.write(canvas)
    finally:
        writer.release()
