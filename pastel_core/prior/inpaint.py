"""``inpaint``: a classical prior that runs anywhere. OpenCV's Telea
inpainting per frame, with a temporal term: inside the holes, each frame's
fill is blended with the previous frame's filled value at the same pixel
(``temporal_weight``), so that a hole filled in one frame stays consistent
in the next while the camera moves slowly along a trajectory."""

import cv2
import numpy as np

from pastel_core.prior.base import PriorInputs


def inpaint_frame(frame01: np.ndarray, hole: np.ndarray, radius_px: int) -> np.ndarray:
    """Telea inpainting of one [H, W, 3] frame in [0, 1] where ``hole``."""
    if not hole.any():
        return frame01.astype(np.float32)
    u8 = np.round(np.clip(frame01, 0, 1) * 255).astype(np.uint8)
    if hole.all():
        return np.full(frame01.shape, 0.5, np.float32)  # nothing to propagate from: mid grey
    filled = cv2.inpaint(u8, hole.astype(np.uint8), radius_px, cv2.INPAINT_TELEA)
    out = frame01.astype(np.float32).copy()
    out[hole] = filled[hole].astype(np.float32) / 255.0
    return out


class InpaintPrior:
    name = "inpaint"

    def __init__(self, radius_px: int = 3, temporal_weight: float = 0.5) -> None:
        if not 0.0 <= temporal_weight < 1.0:
            raise ValueError(f"temporal_weight must be in [0, 1), got {temporal_weight}")
        self.radius_px, self.temporal_weight = radius_px, temporal_weight

    def fill_holes(self, video01: np.ndarray, holes: np.ndarray) -> np.ndarray:
        """Fill ``holes`` [T, H, W] of a [T, H, W, 3] video in [0, 1] (values there are ignored)."""
        out = np.empty(video01.shape, np.float32)
        for t in range(len(video01)):
            frame = inpaint_frame(video01[t], holes[t], self.radius_px)
            if t > 0 and self.temporal_weight > 0:
                hole = holes[t]
                frame[hole] = self.temporal_weight * out[t - 1][hole] + (1 - self.temporal_weight) * frame[hole]
            out[t] = frame
        return out

    def fill(self, inputs: PriorInputs) -> np.ndarray:
        return self.fill_holes(np.where(inputs.valid[..., None], inputs.warped, 0.0), ~inputs.valid)
