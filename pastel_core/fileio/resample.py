"""Resizing frames to a scene's factor, the way DyCheck does it (``cv2.INTER_AREA``).

One function per kind of frame, shared by every loader, so images, depth and
masks of every layout are resampled alike.
"""

import cv2
import numpy as np


def resize_rgb(rgb_u8: np.ndarray, wh: tuple[int, int]) -> np.ndarray:
    """Area-averaged RGB ``[H', W', 3]`` (unchanged when already that size)."""
    if (rgb_u8.shape[1], rgb_u8.shape[0]) == tuple(wh):
        return rgb_u8
    return cv2.resize(rgb_u8, tuple(wh), interpolation=cv2.INTER_AREA)


def resize_depth(depth: np.ndarray, wh: tuple[int, int]) -> np.ndarray:
    """Area-averaged depth, 0 (invalid) wherever the averaged validity is not 1 (DyCheck's rule)."""
    if (depth.shape[1], depth.shape[0]) == tuple(wh):
        return depth.astype(np.float32)
    valid = cv2.resize((depth > 0).astype(np.float32), tuple(wh), interpolation=cv2.INTER_AREA)
    small = cv2.resize(depth.astype(np.float32), tuple(wh), interpolation=cv2.INTER_AREA)
    return np.where(valid >= 1.0 - 1e-6, small, 0.0).astype(np.float32)


def resize_mask(mask: np.ndarray, wh: tuple[int, int]) -> np.ndarray:
    """True where any covered source pixel is True (a moving object's mask never shrinks away)."""
    if (mask.shape[1], mask.shape[0]) == tuple(wh):
        return mask.astype(bool)
    return cv2.resize(mask.astype(np.float32), tuple(wh), interpolation=cv2.INTER_AREA) > 0
