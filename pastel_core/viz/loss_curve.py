"""Loss curves of the fit and the refinement: log-scale y, one colour per
term (moving average over 20 steps), on a white figure, drawn with OpenCV."""

import math

import numpy as np
from jaxtyping import UInt8

from pastel_core.viz.draw import polyline, text
from pastel_core.viz.palette import GRID_RGB, PAPER_RGB, TRAJECTORY_RGB

_MARGIN = (70, 20, 30, 45)  # left, right, top, bottom


def _smoothed(values: np.ndarray, window: int = 20) -> np.ndarray:
    if len(values) < window:
        return values
    padded = np.pad(values, (window // 2, window - 1 - window // 2), mode="edge")
    return np.convolve(padded, np.ones(window) / window, mode="valid")


def loss_curve_figure(steps: list[int], losses: dict[str, list[float]], title: str, width: int = 900,
                      height: int = 420) -> UInt8[np.ndarray, "h w 3"]:
    img = np.full((height, width, 3), PAPER_RGB, np.uint8)
    left, right, top, bottom = _MARGIN
    x0, x1, y0, y1 = left, width - right, top, height - bottom
    curves = {k: _smoothed(np.asarray(v, np.float64)) for k, v in losses.items() if len(v)}
    positive = np.concatenate([c[c > 0] for c in curves.values()]) if curves else np.array([1.0])
    lo, hi = math.log10(max(float(positive.min()), 1e-8)), math.log10(float(positive.max()))
    hi = hi if hi > lo else lo + 1
    s0, s1 = (steps[0], steps[-1]) if steps else (0, 1)
    s1 = s1 if s1 > s0 else s0 + 1
    for decade in range(math.floor(lo), math.ceil(hi) + 1):
        y = y1 - (decade - lo) / (hi - lo) * (y1 - y0)
        if y0 <= y <= y1:
            polyline(img, np.array([[x0, y], [x1, y]]), GRID_RGB, 1, outline=None)
            text(img, f"1e{decade}", (8.0, float(y) + 4), (60, 60, 60), 0.4, halo=None)
    for i, (name, curve) in enumerate(curves.items()):
        xs = x0 + (np.asarray(steps[: len(curve)]) - s0) / (s1 - s0) * (x1 - x0)
        ys = y1 - (np.log10(np.clip(curve, 10**lo, None)) - lo) / (hi - lo) * (y1 - y0)
        colour = TRAJECTORY_RGB[i % len(TRAJECTORY_RGB)]
        polyline(img, np.stack([xs, ys], -1), colour, 2, outline=None)
        text(img, name, (float(x1 - 110), float(y0 + 16 + 18 * i)), colour, 0.5, halo=None)
    text(img, title, (float(x0), 20.0), (0, 0, 0), 0.55, halo=None)
    text(img, f"step {s0}", (float(x0), float(height - 15)), (60, 60, 60), 0.4, halo=None)
    text(img, f"step {s1}", (float(x1 - 70), float(height - 15)), (60, 60, 60), 0.4, halo=None)
    return img
