"""Top view of the trajectory stage: input cameras, novel trajectories and the
spherical centre P^c on the horizontal plane (paper, Fig. 2, right).

Frame: the caller's 2-D horizontal coordinates in metres (e.g. panorama x, y),
drawn with x to the right and y up, equal aspect, fitted with a margin to every
camera, trajectory point and P^c (and the 2nd-98th percentile box of the
optional scene points, so a few far points do not shrink the cameras).
"""

import math

import cv2
import numpy as np
from jaxtyping import Float, UInt8

from pastel_core.errors import ShapeError
from pastel_core.viz import draw
from pastel_core.viz.palette import (
    CAMERA_RGB,
    CENTRE_RGB,
    DARK_RGB,
    LIGHT_RGB,
    PAPER_RGB,
    SCENE_POINT_RGB,
    trajectory_rgb,
)

_MARGIN = 0.08  # of the figure size, on every side
_MAX_TICKS = 40  # view-direction ticks drawn at most (every k-th input camera)


class _View:
    """Metres to figure pixels: centred on the bounds' middle, y flipped."""

    def __init__(self, points_xy: np.ndarray, size_px: int, inner_px: float) -> None:
        lo, hi = points_xy.min(0), points_xy.max(0)
        span = float(max(hi[0] - lo[0], hi[1] - lo[1]))
        self.mid = (lo + hi) / 2
        self.px_per_m = inner_px / span if span > 1e-9 else inner_px
        self.size = size_px

    def px(self, xy: np.ndarray) -> np.ndarray:
        """cv2 drawing coordinates of points ``[..., 2]`` in metres."""
        d = (np.asarray(xy, np.float64) - self.mid) * self.px_per_m
        return draw.centre_px(np.stack([self.size / 2 + d[..., 0], self.size / 2 - d[..., 1]], -1))


def round_length(target_m: float) -> float:
    """The largest 1, 2 or 5 times a power of ten not above ``target_m``."""
    if not target_m > 0:
        return 1.0
    base = 10.0 ** math.floor(math.log10(target_m))
    return max(f * base for f in (1.0, 2.0, 5.0) if f * base <= target_m * (1 + 1e-9))


def _scale_bar(img: UInt8[np.ndarray, "S S 3"], view: _View, font: float, unit: float) -> None:
    """A round length of about a fifth of the figure, at the bottom centre."""
    length_m = round_length(0.2 * view.size / view.px_per_m)
    length_px = length_m * view.px_per_m
    y = view.size - 14 * unit
    x0 = view.size / 2 - length_px / 2
    bar = np.array([[x0, y], [x0 + length_px, y]])
    ends = [np.array([[x, y - 4 * unit], [x, y + 4 * unit]]) for x in (x0, x0 + length_px)]
    for seg in [bar, *ends]:
        draw.polyline(img, seg, DARK_RGB, max(1, int(round(2 * unit))), outline=None)
    label = f"{length_m:g} m"
    w, _ = draw.text_size(label, font)
    draw.text(img, label, (float(view.size / 2 - w / 2), float(y - 8 * unit)), DARK_RGB, font, halo=PAPER_RGB)


def _scene_points(img: UInt8[np.ndarray, "S S 3"], points_xy: np.ndarray, view: _View) -> None:
    """Scene points as a faint density: a pixel darkens with the points in it."""
    cols_rows = np.floor(view.px(points_xy) + 0.5).astype(np.int64)  # [N, 2] pixel indices
    inside = np.all((cols_rows >= 0) & (cols_rows < view.size), axis=1)
    counts = np.zeros((view.size, view.size), np.float32)
    np.add.at(counts, (cols_rows[inside, 1], cols_rows[inside, 0]), 1.0)
    alpha = 0.9 * (1.0 - np.exp(-counts))
    if view.size >= 400:  # one pixel per point is too faint to see on a large figure
        alpha = cv2.dilate(alpha, np.ones((2, 2), np.uint8))
    draw.blend(img, alpha, SCENE_POINT_RGB)


def _input_cameras(img: UInt8[np.ndarray, "S S 3"], centres_xy: np.ndarray, forward_xy: np.ndarray, view: _View,
                   unit: float) -> None:
    """Grey dots, and a short view-direction tick on every k-th camera."""
    pts = view.px(centres_xy)
    step = max(1, math.ceil(len(pts) / _MAX_TICKS))
    tick = 16 * unit
    for t in range(0, len(pts), step):
        fx, fy = forward_xy[t]
        norm = math.hypot(fx, fy)
        if norm < 1e-9:
            continue
        end = pts[t] + tick * np.array([fx, -fy]) / norm  # y up in metres is -y in pixels
        draw.polyline(img, np.stack([pts[t], end]), CAMERA_RGB, max(1, int(round(unit))), outline=None)
    for p in pts:
        draw.disc(img, (float(p[0]), float(p[1])), 2.5 * unit, CAMERA_RGB, outline=None)


def _trajectory(img: UInt8[np.ndarray, "S S 3"], traj_xy: np.ndarray, colour: tuple[int, int, int], label: str,
                view: _View, font: float, unit: float) -> None:
    """Coloured polyline with small step dots, a large end marker and the label."""
    pts = view.px(traj_xy)
    draw.polyline(img, pts, colour, max(1, int(round(2 * unit))), outline=LIGHT_RGB)
    for p in pts[1:-1]:
        draw.disc(img, (float(p[0]), float(p[1])), 1.5 * unit, colour, outline=None)
    if len(pts) == 0:
        return
    end = (float(pts[-1, 0]), float(pts[-1, 1]))
    draw.disc(img, end, 5 * unit, colour, outline=DARK_RGB)
    direction = pts[-1] - pts[0] if len(pts) > 1 else np.array([1.0, 0.0])
    norm = float(np.hypot(*direction))
    out = direction / norm if norm > 1e-9 else np.array([1.0, 0.0])
    w, h = draw.text_size(label, font)
    # Beyond the end marker, along the trajectory's overall direction.
    cx, cy = end[0] + out[0] * (10 * unit + w / 2), end[1] + out[1] * (10 * unit + h / 2)
    x = min(max(2.0, cx - w / 2), view.size - 2.0 - w)
    y = min(max(2.0 + h, cy + h / 2), view.size - 4.0)
    draw.text(img, label, (float(x), float(y)), colour, font, halo=PAPER_RGB, halo_px=2)


def top_view_figure(
    input_centres_xy: Float[np.ndarray, "T 2"],
    input_forward_xy: Float[np.ndarray, "T 2"],
    trajectories_xy: list[Float[np.ndarray, "_ 2"]],
    labels: list[str],
    centre_xy: tuple[float, float],
    size_px: int = 800,
    title: str = "",
    extra_points_xy: Float[np.ndarray, "N 2"] | None = None,
) -> UInt8[np.ndarray, "S S 3"]:
    """Input cameras, trajectories and P^c seen from above (RGB, white paper).

    Args:
        input_centres_xy: input camera centres on the horizontal plane, metres.
        input_forward_xy: their horizontal view directions (any positive length;
            zero-length ones get no tick).
        trajectories_xy: per trajectory, its ``[L, 2]`` novel camera centres;
            drawn in the palette's order, as on the panorama figures.
        labels: one per trajectory.
        centre_xy: the spherical centre P^c.
        size_px: width and height of the square figure.
        title: drawn at the top centre when not empty (ASCII).
        extra_points_xy: optional scene points drawn as a faint density.

    Returns:
        ``[size_px, size_px, 3]`` uint8 RGB.

    Raises:
        ValueError: if ``labels`` and ``trajectories_xy`` differ in length or
            ``size_px < 64``.
    """
    if len(labels) != len(trajectories_xy):
        raise ValueError(f"{len(labels)=} but expected len(trajectories_xy)={len(trajectories_xy)}")
    if size_px < 64:
        raise ValueError(f"size_px={size_px} but expected >= 64")
    for m, traj in enumerate(trajectories_xy):
        if traj.ndim != 2 or traj.shape[-1] != 2:
            raise ShapeError(f"trajectories_xy[{m}]", traj.shape, "(L, 2)")
    unit = size_px / 800
    font = max(0.32, 0.5 * unit)
    _, title_h = draw.text_size(title or "Ag", font * 1.2)
    margin = _MARGIN * size_px + (title_h + 10 * unit if title else 0.0)
    fit = [np.asarray(centre_xy, np.float64)[None], input_centres_xy.astype(np.float64).reshape(-1, 2),
           *[t.astype(np.float64).reshape(-1, 2) for t in trajectories_xy]]
    if extra_points_xy is not None and len(extra_points_xy):
        fit.append(np.percentile(extra_points_xy.astype(np.float64), [2.0, 98.0], axis=0))
    view = _View(np.concatenate(fit), size_px, size_px - 2 * margin)

    img = np.empty((size_px, size_px, 3), np.uint8)
    img[...] = PAPER_RGB
    if extra_points_xy is not None and len(extra_points_xy):
        _scene_points(img, extra_points_xy, view)
    base = img.copy()
    _input_cameras(img, input_centres_xy, input_forward_xy, view, unit)
    for m, (traj, label) in enumerate(zip(trajectories_xy, labels, strict=True)):
        _trajectory(img, traj, trajectory_rgb(m), label, view, font, unit)
    c = view.px(np.asarray(centre_xy, np.float64))
    draw.cross(img, (float(c[0]), float(c[1])), 9 * unit, CENTRE_RGB, max(2, int(round(2.5 * unit))))
    draw.text(img, "P^c", (float(c[0] + 8 * unit), float(c[1] + 8 * unit + title_h)), CENTRE_RGB, font,
              halo=PAPER_RGB)
    _scale_bar(img, view, font, unit)
    if title:
        w, _ = draw.text_size(title, font * 1.2)
        draw.text(img, title, (float(size_px / 2 - w / 2), float(8 * unit + title_h)), DARK_RGB, font * 1.2,
                  halo=PAPER_RGB)

    entries = [draw.LegendEntry("input cameras", CAMERA_RGB, "dot")]
    entries += [draw.LegendEntry(label, trajectory_rgb(m), "line") for m, label in enumerate(labels)]
    entries.append(draw.LegendEntry("P^c (spherical centre)", CENTRE_RGB, "cross"))
    box_w, box_h = draw.legend_size(entries, font)
    # Hide as few scene points (cost 1) and drawn cameras, trajectories and labels (cost 50) as possible.
    cost = np.any(base != np.asarray(PAPER_RGB, np.uint8), axis=-1) + 50.0 * draw.changed(img, base)
    corner = draw.emptiest_corner(cost, box_w, box_h, int(round(8 * unit)))
    draw.draw_legend(img, entries, corner, font, PAPER_RGB, DARK_RGB, alpha=0.85, border=CAMERA_RGB)
    return img
