"""The panorama figures of the panorama and trajectory stages (paper, Fig. 2):
the sparse panorama RGB, or its per-pixel frame counts, with the input frames'
footprints and the planned trajectories drawn on top.

Frames: panorama pixels are continuous ``(u, v)``, ``u`` right and ``v`` down,
pixel ``(row, col)`` covering ``[col, col + 1) x [row, row + 1)``
(``geometry/equirect.py``). A panorama of any ``W x H`` spans 360 x 180 degrees,
so the figure is always ``out_width x out_width / 2`` and ``(u, v)`` maps to
``(u * out_width / W, v * out_height / H)``; integer footprint vertices
``(col, row)`` are pixel indices and are drawn at their centres.

Known limit: a footprint hull of a frame that straddles the seam (u = 0 / W)
is stored unwrapped and spans the whole width; it is drawn as given.
"""

import math
from dataclasses import dataclass

import cv2
import numpy as np
from jaxtyping import Bool, Float, Integer, UInt8, UInt16

from pastel_core.errors import ShapeError
from pastel_core.viz import draw
from pastel_core.viz.palette import (
    DARK_RGB,
    FOOTPRINT_RGB,
    GRID_RGB,
    LIGHT_RGB,
    NOVEL_RGB,
    UNOBSERVED_RGB,
    trajectory_rgb,
)

_FOOTPRINT_ALPHA = 0.35
_GRID_ALPHA = 0.55
_NOVEL_ALPHA = 0.6
_NOVEL_ON_UNOBSERVED_RGB = tuple(
    int(round((1 - _NOVEL_ALPHA) * a + _NOVEL_ALPHA * b)) for a, b in zip(UNOBSERVED_RGB, NOVEL_RGB, strict=True))


@dataclass(frozen=True)
class TrajectoryOverlay:
    """One planned trajectory as seen on the panorama."""

    direction_uv: tuple[float, float]  # d_m = (cos, sin) in panorama pixel space (u right, v down)
    start_uv: tuple[float, float] | None  # start point, continuous full-res (u, v); None for baselines
    track_uv: Float[np.ndarray, "L 2"]  # where each step looks, continuous full-res (u, v); may wrap in u
    label: str  # e.g. "m=3"


@dataclass(frozen=True)
class _Canvas:
    """Scale from full-resolution panorama coordinates to the figure."""

    pano_w: int
    pano_h: int
    out_w: int
    out_h: int
    font: float  # cv2 font scale
    unit: float  # line widths and marker sizes scale with the figure

    def px(self, uv: np.ndarray) -> np.ndarray:
        """cv2 drawing coordinates of continuous panorama ``(u, v)``."""
        return draw.centre_px(np.asarray(uv, np.float64) * np.array([self.sx, self.sy]))

    @property
    def sx(self) -> float:
        return self.out_w / self.pano_w

    @property
    def sy(self) -> float:
        return self.out_h / self.pano_h


def _canvas(pano_w: int, pano_h: int, out_width: int) -> _Canvas:
    if out_width < 64:
        raise ValueError(f"out_width={out_width} but expected >= 64")
    return _Canvas(pano_w, pano_h, out_width, out_width // 2, max(0.32, 0.42 * out_width / 1024),
                   max(0.6, out_width / 1024))


def sparse_resize(
    values: Float[np.ndarray, "H W C"], valid: Bool[np.ndarray, "H W"], out_w: int, out_h: int
) -> tuple[Float[np.ndarray, "h w C"], Bool[np.ndarray, "h w"]]:
    """Mean of the valid pixels under each figure pixel, and where there is one.

    An area filter of ``values * valid`` divided by the area filter of ``valid``
    keeps every isolated point visible; figure pixels still empty get the mean
    of their valid 3 x 3 neighbours, which closes one-pixel gaps of a sparse
    panorama but leaves larger unobserved areas empty.
    """
    w8 = valid.astype(np.float32)
    num = cv2.resize(values * w8[..., None], (out_w, out_h), interpolation=cv2.INTER_AREA).reshape(out_h, out_w, -1)
    den = cv2.resize(w8, (out_w, out_h), interpolation=cv2.INTER_AREA)
    empty = den <= 1e-6
    num_nb = cv2.blur(num, (3, 3), borderType=cv2.BORDER_REPLICATE).reshape(out_h, out_w, -1)
    den_nb = cv2.blur(den, (3, 3), borderType=cv2.BORDER_REPLICATE)
    num = np.where(empty[..., None], num_nb, num)
    den = np.where(empty, den_nb, den)
    covered = den > 1e-6
    mean = num / np.maximum(den, 1e-6)[..., None]
    return mean.astype(np.float32), covered


def _resize_mask(mask: Bool[np.ndarray, "a b"], out_w: int, out_h: int) -> Bool[np.ndarray, "h w"]:
    """Nearest-neighbour resize; when shrinking, a figure pixel is set if any pixel under it is."""
    h, w = mask.shape
    if out_w <= w and out_h <= h:
        return cv2.resize(mask.astype(np.float32), (out_w, out_h), interpolation=cv2.INTER_AREA) > 1e-6
    return cv2.resize(mask.astype(np.uint8), (out_w, out_h), interpolation=cv2.INTER_NEAREST) > 0


def _pt(x: float, y: float) -> tuple[int, int]:
    return tuple(int(c) for c in draw.fixed((x, y)))


def _draw_grid(img: UInt8[np.ndarray, "h w 3"], cv: _Canvas) -> None:
    """Lines at theta = -90, 0, 90 degrees and phi = 0, with labels."""
    layer = np.zeros(img.shape[:2], np.uint8)
    t = max(1, int(round(cv.unit)))
    xs = [cv.out_w * f - 0.5 for f in (0.25, 0.5, 0.75)]
    y0 = cv.out_h * 0.5 - 0.5
    for x in xs:
        cv2.line(layer, _pt(x, 0.0), _pt(x, float(cv.out_h)), 255, t, cv2.LINE_AA, draw.SHIFT)
    cv2.line(layer, _pt(0.0, y0), _pt(float(cv.out_w), y0), 255, t, cv2.LINE_AA, draw.SHIFT)
    draw.blend(img, layer.astype(np.float32) / 255 * _GRID_ALPHA, GRID_RGB)
    scale = cv.font * 0.85
    pad = 4 * cv.unit
    for x, deg in zip(xs, (-90, 0, 90), strict=True):
        draw.text(img, f"theta={deg}", (x + pad, cv.out_h - pad), GRID_RGB, scale)
    draw.text(img, "phi=0", (pad, y0 - pad), GRID_RGB, scale)


def _draw_footprints(img: UInt8[np.ndarray, "h w 3"], footprints: list[np.ndarray], cv: _Canvas) -> None:
    layer = np.zeros(img.shape[:2], np.uint8)
    polys = [draw.fixed(cv.px(p.astype(np.float64) + 0.5)).reshape(-1, 1, 2) for p in footprints if len(p) >= 2]
    if polys:
        cv2.polylines(layer, polys, True, 255, 1, cv2.LINE_AA, draw.SHIFT)
    draw.blend(img, layer.astype(np.float32) / 255 * _FOOTPRINT_ALPHA, FOOTPRINT_RGB)


def _unwrap_u(uv: np.ndarray, pano_w: int) -> np.ndarray:
    """The track with u made continuous across the seam (steps of more than W/2 wrap)."""
    out = np.asarray(uv, np.float64).copy()
    if len(out) > 1:
        du = np.diff(out[:, 0])
        du -= pano_w * np.round(du / pano_w)
        out[1:, 0] = out[0, 0] + np.cumsum(du)
    return out


def _draw_track(img: UInt8[np.ndarray, "h w 3"], track_uv: np.ndarray, colour: tuple[int, int, int],
                cv: _Canvas) -> None:
    """Polyline with an arrowhead at the last step, drawn once per copy of the
    unwrapped track shifted by a multiple of W, so a seam crossing leaves one
    edge and enters at the other instead of crossing the figure."""
    if len(track_uv) == 0:
        return
    track = _unwrap_u(track_uv, cv.pano_w)
    lo, hi = math.floor(track[:, 0].min() / cv.pano_w), math.floor(track[:, 0].max() / cv.pano_w)
    thickness = max(1, int(round(2 * cv.unit)))
    steps = np.diff(track, axis=0) * np.array([cv.sx, cv.sy])
    moving = np.flatnonzero(np.hypot(steps[:, 0], steps[:, 1]) > 1e-6) if len(steps) else np.array([], int)
    for k in range(lo, hi + 1):
        pts = cv.px(track - np.array([k * cv.pano_w, 0.0]))
        draw.polyline(img, pts, colour, thickness)
        if len(moving):
            d = steps[moving[-1]]
            draw.arrowhead(img, (float(pts[-1, 0]), float(pts[-1, 1])), (float(d[0]), float(d[1])),
                           9 * cv.unit, colour)


def _draw_overlays(img: UInt8[np.ndarray, "h w 3"], overlays: list[TrajectoryOverlay], cv: _Canvas) -> None:
    """Tracks, then d_m arrows from the panorama centre, then start points and labels on top."""
    for m, ov in enumerate(overlays):
        if ov.track_uv.ndim != 2 or ov.track_uv.shape[-1] != 2:
            raise ShapeError(f"overlays[{m}].track_uv", ov.track_uv.shape, "(L, 2)")
        _draw_track(img, ov.track_uv, trajectory_rgb(m), cv)
    centre = cv.px(np.array([cv.pano_w / 2, cv.pano_h / 2]))
    length = 0.07 * cv.out_w
    for m, ov in enumerate(overlays):
        d = np.array(ov.direction_uv, np.float64) * np.array([cv.sx, cv.sy])
        norm = float(np.hypot(*d))
        if norm < 1e-9:
            continue
        tip = centre + d / norm * length
        draw.polyline(img, np.stack([centre, tip]), trajectory_rgb(m), max(1, int(round(2 * cv.unit))))
        draw.arrowhead(img, (float(tip[0]), float(tip[1])), (float(d[0]), float(d[1])), 8 * cv.unit,
                       trajectory_rgb(m))
    draw.disc(img, (float(centre[0]), float(centre[1])), 2.5 * cv.unit, LIGHT_RGB)
    for m, ov in enumerate(overlays):
        if ov.start_uv is not None:
            anchor = cv.px(np.array(ov.start_uv))
            draw.disc(img, (float(anchor[0]), float(anchor[1])), 5 * cv.unit, trajectory_rgb(m))
        elif len(ov.track_uv):
            anchor = cv.px(np.array([ov.track_uv[-1, 0] % cv.pano_w, ov.track_uv[-1, 1]]))
        else:
            continue
        org = draw.label_origin((float(anchor[0]), float(anchor[1])), ov.label, cv.font, 7 * cv.unit,
                                (cv.out_w, cv.out_h))
        draw.boxed_text(img, ov.label, org, trajectory_rgb(m), cv.font)


def _finish(img: UInt8[np.ndarray, "h w 3"], base: UInt8[np.ndarray, "h w 3"], entries: list[draw.LegendEntry],
            title: str, cv: _Canvas) -> None:
    """Title at the top left, legend in the other corner that hides the least:
    observed pixels and grid lines count 1, overlays (``img`` against ``base``) count 50."""
    margin = int(round(6 * cv.unit))
    if title:
        _, th = draw.text_size(title, cv.font * 1.2)
        draw.text(img, title, (float(margin), float(margin + th)), LIGHT_RGB, cv.font * 1.2)
    box_w, box_h = draw.legend_size(entries, cv.font)
    cost = np.any(base != np.asarray(UNOBSERVED_RGB, np.uint8), axis=-1) + 50.0 * draw.changed(img, base)
    corners = ("bottom-left", "bottom-right", "top-right") + (() if title else ("top-left",))
    corner = draw.emptiest_corner(cost, box_w, box_h, margin, corners)
    draw.draw_legend(img, entries, corner, cv.font, DARK_RGB, LIGHT_RGB)


def _trajectory_entries(overlays: list[TrajectoryOverlay]) -> list[draw.LegendEntry]:
    return [draw.LegendEntry(ov.label, trajectory_rgb(m), "line") for m, ov in enumerate(overlays)]


def panorama_rgb_figure(
    pano_rgb: UInt8[np.ndarray, "H W 3"],
    footprints: list[Integer[np.ndarray, "_ 2"]],
    overlays: list[TrajectoryOverlay],
    out_width: int = 1024,
    title: str = "",
) -> UInt8[np.ndarray, "h w 3"]:
    """The panorama's colours with footprints and trajectories (RGB in, RGB out).

    Args:
        pano_rgb: ``[H, W, 3]`` RGB, any ``W x H``; all-zero pixels are unobserved
            and drawn dark grey.
        footprints: per input frame, its ``M_t`` hull as ``[K, 2]`` integer
            ``(col, row)`` full-resolution panorama pixels.
        overlays: the trajectories, drawn in the palette's order.
        out_width: figure width; the height is ``out_width // 2``.
        title: drawn at the top left when not empty (ASCII).

    Returns:
        ``[out_width // 2, out_width, 3]`` uint8 RGB.
    """
    if pano_rgb.ndim != 3 or pano_rgb.shape[-1] != 3 or pano_rgb.dtype != np.uint8:
        raise ShapeError("pano_rgb", pano_rgb.shape, "(H, W, 3) uint8")
    for t, poly in enumerate(footprints):
        if poly.ndim != 2 or poly.shape[-1] != 2:
            raise ShapeError(f"footprints[{t}]", poly.shape, "(K, 2)")
    cv = _canvas(pano_rgb.shape[1], pano_rgb.shape[0], out_width)
    mean, covered = sparse_resize(pano_rgb.astype(np.float32), pano_rgb.any(axis=-1), cv.out_w, cv.out_h)
    colours = np.clip(np.round(mean), 0, 255).astype(np.uint8)
    img = np.where(covered[..., None], colours, np.asarray(UNOBSERVED_RGB, np.uint8)).astype(np.uint8)
    _draw_grid(img, cv)
    _draw_footprints(img, footprints, cv)
    base = img.copy()
    _draw_overlays(img, overlays, cv)
    entries = [draw.LegendEntry("input frame footprints (M_t hulls)", FOOTPRINT_RGB, "line")] if footprints else []
    _finish(img, base, entries + _trajectory_entries(overlays), title, cv)
    return img


def count_colours(counts: Float[np.ndarray, "h w"], max_count: int) -> UInt8[np.ndarray, "h w 3"]:
    """Viridis RGB of frame counts in ``[0, max_count]`` (``applyColorMap`` is BGR: flipped here)."""
    idx = np.clip(np.round(counts / max(1, max_count) * 255), 0, 255).astype(np.uint8)
    return np.ascontiguousarray(cv2.applyColorMap(idx, cv2.COLORMAP_VIRIDIS)[..., ::-1])


def panorama_coverage_figure(
    frame_count: UInt16[np.ndarray, "H W"],
    novel_seen: Bool[np.ndarray, "h2 w2"] | None,
    overlays: list[TrajectoryOverlay],
    out_width: int = 1024,
    title: str = "",
) -> UInt8[np.ndarray, "h w 3"]:
    """Frames observing each panorama pixel (viridis, 0 = dark grey), pixels new
    from the novel views tinted magenta, and the trajectories.

    Args:
        frame_count: ``[H, W]`` frames that observed each full-resolution pixel.
        novel_seen: pixels first seen by the novel views, at any resolution of
            the same 360 x 180 degree panorama (resized to the figure; when
            shrinking, a figure pixel is tinted if any pixel under it is), or None.
        overlays: the trajectories, as in ``panorama_rgb_figure``.
        out_width: figure width; the height is ``out_width // 2``.
        title: drawn at the top left when not empty (ASCII).

    Returns:
        ``[out_width // 2, out_width, 3]`` uint8 RGB.
    """
    if frame_count.ndim != 2:
        raise ShapeError("frame_count", frame_count.shape, "(H, W)")
    if novel_seen is not None and novel_seen.ndim != 2:
        raise ShapeError("novel_seen", novel_seen.shape, "(h2, w2)")
    cv = _canvas(frame_count.shape[1], frame_count.shape[0], out_width)
    max_count = int(frame_count.max()) if frame_count.size else 0
    mean, covered = sparse_resize(frame_count.astype(np.float32)[..., None], frame_count > 0, cv.out_w, cv.out_h)
    img = np.where(covered[..., None], count_colours(mean[..., 0], max_count),
                   np.asarray(UNOBSERVED_RGB, np.uint8)).astype(np.uint8)
    entries = [draw.LegendEntry(f"frames observing (0-{max_count})", LIGHT_RGB, "ramp",
                                count_colours(np.linspace(0, max(1, max_count), 64)[None], max_count)[0])]
    if novel_seen is not None:
        tint = _resize_mask(novel_seen, cv.out_w, cv.out_h)
        draw.blend(img, tint.astype(np.float32) * _NOVEL_ALPHA, NOVEL_RGB)
        entries.append(draw.LegendEntry("new from novel views", _NOVEL_ON_UNOBSERVED_RGB, "patch"))
    _draw_grid(img, cv)
    base = img.copy()
    _draw_overlays(img, overlays, cv)
    _finish(img, base, entries + _trajectory_entries(overlays), title, cv)
    return img
