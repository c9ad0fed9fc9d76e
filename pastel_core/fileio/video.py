"""MP4 previews for people to watch (OpenCV's MPEG-4 Part 2 encoder; lossy,
never read back by the pipeline, which keeps the lossless arrays)."""

from pathlib import Path

import cv2
import numpy as np

from pastel_core.errors import ArtifactError


def write_mp4(path: Path, frames_rgb: np.ndarray, fps: float = 10.0) -> None:
    """Write ``[L, H, W, 3]`` uint8 RGB frames; odd sizes are padded by one black pixel."""
    frames_rgb = np.asarray(frames_rgb)
    if frames_rgb.ndim != 4 or frames_rgb.shape[-1] != 3 or frames_rgb.dtype != np.uint8:
        raise ArtifactError(path, f"expected uint8 frames [L, H, W, 3], got {frames_rgb.dtype} {frames_rgb.shape}")
    _, height, width, _ = frames_rgb.shape
    out_w, out_h = width + width % 2, height + height % 2
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"mp4v"), fps, (out_w, out_h))
    if not writer.isOpened():
        raise ArtifactError(path, "OpenCV cannot open an MPEG-4 writer here")
    try:
        canvas = np.zeros((out_h, out_w, 3), np.uint8)
        for frame in frames_rgb:
            canvas[:height, :width] = frame[..., ::-1]
            writer.write(canvas)
    finally:
        writer.release()
