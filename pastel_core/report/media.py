"""The report's own pictures: frames sized for a page, written beside it as PNG or H.264 MP4."""

import math
from pathlib import Path

import cv2
import numpy as np
from jaxtyping import UInt8

from pastel_core.fileio.atomic import atomic_write_bytes
from pastel_core.fileio.images import encode_png
from pastel_core.fileio.video import encode_mp4

#: Small renders (the 32x24 test scene) are enlarged by a whole factor to at least this height, so
#: pixels stay square and sharp; large ones are shrunk to at most the width (per panel).
MIN_HEIGHT_PX = 96
MAX_WIDTH_PX = 400
GAP_PX = 4


def display_size(height: int, width: int, min_height: int = MIN_HEIGHT_PX,
                 max_width: int = MAX_WIDTH_PX) -> tuple[int, int]:
    """(height, width) of an image on the page: a whole enlargement up to ``min_height``, else a
    shrink to ``max_width``, else unchanged."""
    if height < min_height:
        k = math.ceil(min_height / height)
        return height * k, width * k
    if width > max_width:
        return max(1, round(height * max_width / width)), max_width
    return height, width


def for_display(image: UInt8[np.ndarray, "h w 3"], size: tuple[int, int]) -> UInt8[np.ndarray, "H W 3"]:
    """``image`` at ``size`` (height, width): nearest when enlarging, area-averaged when shrinking."""
    height, width = size
    if (height, width) == image.shape[:2]:
        return np.ascontiguousarray(image)
    enlarge = height > image.shape[0]
    return cv2.resize(image, (width, height), interpolation=cv2.INTER_NEAREST if enlarge else cv2.INTER_AREA)


def side_by_side(panels: list[UInt8[np.ndarray, "l h w 3"]], size: tuple[int, int]) -> UInt8[np.ndarray, "l H W 3"]:
    """Videos of the same length, each at ``size``, in one row with white gaps between them."""
    length = {len(p) for p in panels}
    if len(length) != 1:
        raise ValueError(f"side_by_side needs videos of one length, got {sorted(length)}")
    height, width = size
    out = np.full((length.pop(), height, len(panels) * width + (len(panels) - 1) * GAP_PX, 3), 255, np.uint8)
    for i, video in enumerate(panels):
        x = i * (width + GAP_PX)
        for t, frame in enumerate(video):
            out[t, :, x:x + width] = for_display(frame, size)
    return out


class MediaFolder:
    """``RUN/report_files/``: files written atomically, returned as paths relative to the page."""

    def __init__(self, page_dir: Path, name: str = "report_files") -> None:
        self.page_dir = Path(page_dir)
        self.name = name

    def write(self, filename: str, data: bytes) -> str:
        atomic_write_bytes(self.page_dir / self.name / filename, data)
        return f"{self.name}/{filename}"

    def png(self, filename: str, image: UInt8[np.ndarray, "h w 3"]) -> str:
        return self.write(filename, encode_png(image))

    def mp4(self, filename: str, frames: UInt8[np.ndarray, "l h w 3"], fps: float) -> str:
        return self.write(filename, encode_mp4(frames, fps))
