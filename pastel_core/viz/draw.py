"""Drawing primitives of the figures: sub-pixel cv2 calls, outlined text,
arrowheads, alpha blending and legend boxes, on RGB uint8 images in place.

Frame: figure pixels, ``x`` right and ``y`` down, with (0, 0) the centre of the
top-left pixel (cv2's convention and pastel's, ``conventions.PIXEL_CENTER_OFFSET``).
A continuous coordinate in which pixel ``j`` covers ``[j, j + 1)`` is drawn at
``x - 0.5``; callers convert with ``centre_px``.

cv2 writes a colour tuple to the channels in the order given, so RGB tuples on
RGB arrays need no BGR round trip; only ``cv2.applyColorMap`` (BGR out) is
converted, where it is called.
"""

import math
from dataclasses import dataclass
from typing import Literal

import cv2
import numpy as np
from jaxtyping import Bool, Float, UInt8

from pastel_core.viz.palette import DARK_RGB, RGB

SHIFT = 4  # fractional bits of cv2's fixed-point coordinates
_ONE = 1 << SHIFT
FONT = cv2.FONT_HERSHEY_SIMPLEX


def centre_px(points: np.ndarray) -> np.ndarray:
    """cv2 drawing coordinates of continuous figure coordinates (``- 0.5``)."""
    return np.asarray(points, dtype=np.float64) - 0.5


def fixed(points_px: np.ndarray | tuple[float, float]) -> np.ndarray:
    """cv2 fixed-point int32 coordinates (``SHIFT`` fractional bits)."""
    return np.round(np.asarray(points_px, dtype=np.float64) * _ONE).astype(np.int32)


def polyline(
    img: UInt8[np.ndarray, "h w 3"], points_px: Float[np.ndarray, "N 2"], colour: RGB, thickness: int,
    closed: bool = False, outline: RGB | None = DARK_RGB,
) -> None:
    """An antialiased polyline, over a 2 px wider outline when ``outline`` is set."""
    if len(points_px) < 2:
        return
    pts = [fixed(points_px).reshape(-1, 1, 2)]
    if outline is not None:
        cv2.polylines(img, pts, closed, outline, thickness + 2, cv2.LINE_AA, SHIFT)
    cv2.polylines(img, pts, closed, colour, thickness, cv2.LINE_AA, SHIFT)


def disc(img: UInt8[np.ndarray, "h w 3"], centre: tuple[float, float], radius_px: float, colour: RGB,
         outline: RGB | None = DARK_RGB) -> None:
    """A filled circle, on a 1.5 px wider outline disc when ``outline`` is set."""
    c = tuple(int(v) for v in fixed(centre))
    if outline is not None:
        cv2.circle(img, c, int(round((radius_px + 1.5) * _ONE)), outline, -1, cv2.LINE_AA, SHIFT)
    cv2.circle(img, c, int(round(radius_px * _ONE)), colour, -1, cv2.LINE_AA, SHIFT)


def arrowhead(
    img: UInt8[np.ndarray, "h w 3"], tip: tuple[float, float], direction: tuple[float, float], size_px: float,
    colour: RGB, outline: RGB | None = DARK_RGB,
) -> None:
    """A filled triangle with its tip at ``tip`` pointing along ``direction``."""
    dx, dy = direction
    norm = math.hypot(dx, dy)
    if norm < 1e-12:
        return
    dx, dy = dx / norm, dy / norm
    back = np.array([tip[0] - size_px * dx, tip[1] - size_px * dy])
    side = np.array([-dy, dx]) * size_px * 0.5
    tri = np.array([tip, back + side, back - side])  # [3, 2]
    pts = fixed(tri).reshape(-1, 1, 2)
    if outline is not None:
        cv2.polylines(img, [pts], True, outline, 2, cv2.LINE_AA, SHIFT)
    cv2.fillConvexPoly(img, pts, colour, cv2.LINE_AA, SHIFT)


def text_size(s: str, scale: float) -> tuple[int, int]:
    """Width and height (above the baseline) in pixels of ``s`` at font ``scale``."""
    (w, h), _ = cv2.getTextSize(s, FONT, scale, _thickness(scale))
    return w, h


def _thickness(scale: float) -> int:
    return max(1, int(round(scale * 2.2)))


def text(img: UInt8[np.ndarray, "h w 3"], s: str, org: tuple[float, float], colour: RGB, scale: float,
         halo: RGB | None = DARK_RGB, halo_px: int = 1) -> None:
    """Antialiased text with its baseline's left end at ``org``, on a ``halo_px`` halo.

    The text is rendered once into a coverage mask and the halo is its
    dilation: drawing a thicker copy instead would not line up, since cv2's
    glyph advance grows with the stroke thickness.
    """
    th = _thickness(scale)
    (w, h), base = cv2.getTextSize(s, FONT, scale, th)
    pad = th + 1 + halo_px
    mask = np.zeros((h + base + 2 * pad, w + 2 * pad), np.uint8)
    cv2.putText(mask, s, (pad, pad + h), FONT, scale, 255, th, cv2.LINE_AA)
    x0, y0 = int(round(org[0])) - pad, int(round(org[1])) - h - pad
    if halo is not None:
        ring = cv2.dilate(mask, cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (3, 3)), iterations=halo_px)
        _blend_at(img, x0, y0, ring.astype(np.float32) / 255, halo)
    _blend_at(img, x0, y0, mask.astype(np.float32) / 255, colour)


def label_origin(anchor: tuple[float, float], s: str, scale: float, offset_px: float,
                 fig_wh: tuple[int, int]) -> tuple[float, float]:
    """Baseline origin of a label beside ``anchor``: up-right of it, flipped to
    the left or below where it would leave the figure, then clamped inside."""
    w, h = text_size(s, scale)
    x, y = anchor[0] + offset_px, anchor[1] - offset_px
    if x + w > fig_wh[0] - 2:
        x = anchor[0] - offset_px - w
    if y - h < 2:
        y = anchor[1] + offset_px + h
    return float(min(max(2.0, x), fig_wh[0] - 2 - w)), float(min(max(2.0 + h, y), fig_wh[1] - 4))


def boxed_text(img: UInt8[np.ndarray, "h w 3"], s: str, org: tuple[float, float], colour: RGB, scale: float,
               box: RGB = DARK_RGB, alpha: float = 0.85) -> None:
    """Text on a translucent box, readable over any background (labels on tracks)."""
    (w, h), base = cv2.getTextSize(s, FONT, scale, _thickness(scale))
    pad = max(2, int(round(h * 0.3)))
    x0, y0 = int(round(org[0])) - pad, int(round(org[1])) - h - pad
    _blend_at(img, x0, y0, np.full((h + base + 2 * pad, w + 2 * pad), alpha, np.float32), box)
    text(img, s, org, colour, scale, halo=None)


def _blend_at(img: UInt8[np.ndarray, "h w 3"], x0: int, y0: int, alpha: Float[np.ndarray, "a b"], colour: RGB) -> None:
    """``blend`` of a small ``alpha`` patch whose top-left pixel is at ``(x0, y0)``, clipped to ``img``."""
    h, w = img.shape[:2]
    ah, aw = alpha.shape
    xa, ya, xb, yb = max(0, x0), max(0, y0), min(w, x0 + aw), min(h, y0 + ah)
    if xa >= xb or ya >= yb:
        return
    blend(img[ya:yb, xa:xb], alpha[ya - y0:yb - y0, xa - x0:xb - x0], colour)


def blend(img: UInt8[np.ndarray, "h w 3"], alpha: Float[np.ndarray, "h w"], colour: RGB) -> None:
    """``img = (1 - alpha) img + alpha colour`` per pixel, in place."""
    a = np.clip(alpha, 0.0, 1.0)[..., None].astype(np.float32)
    mixed = img.astype(np.float32) * (1.0 - a) + np.asarray(colour, np.float32) * a
    img[...] = np.round(mixed).astype(np.uint8)


@dataclass(frozen=True)
class LegendEntry:
    """One legend row: a symbol of ``kind`` in ``colour`` (or a colour map ramp) and a label."""

    label: str
    colour: RGB
    kind: Literal["line", "dot", "patch", "cross", "ramp"] = "line"
    ramp: UInt8[np.ndarray, "R 3"] | None = None  # RGB colours of a ramp, left to right


def legend_size(entries: list[LegendEntry], scale: float) -> tuple[int, int]:
    """Width and height in pixels of the box ``draw_legend`` draws."""
    row_h, sym_w, pad = _legend_metrics(scale)
    text_w = max((text_size(e.label, scale)[0] for e in entries), default=0)
    return 3 * pad + sym_w + text_w, 2 * pad + row_h * len(entries)


def _legend_metrics(scale: float) -> tuple[int, int, int]:
    _, h = text_size("Ag", scale)
    return int(round(h * 1.9)), int(round(h * 2.6)), max(4, int(round(h * 0.6)))


def draw_legend(
    img: UInt8[np.ndarray, "h w 3"], entries: list[LegendEntry], top_left: tuple[int, int], scale: float,
    background: RGB, foreground: RGB, alpha: float = 0.75, border: RGB | None = None,
) -> None:
    """A translucent box at ``top_left`` with one row per entry."""
    if not entries:
        return
    row_h, sym_w, pad = _legend_metrics(scale)
    box_w, box_h = legend_size(entries, scale)
    x0, y0 = top_left
    h, w = img.shape[:2]
    box = np.zeros((h, w), np.float32)
    box[max(0, y0):max(0, y0 + box_h), max(0, x0):max(0, x0 + box_w)] = alpha
    blend(img, box, background)
    if border is not None:
        cv2.rectangle(img, (x0, y0), (x0 + box_w - 1, y0 + box_h - 1), border, 1, cv2.LINE_AA)
    for i, e in enumerate(entries):
        cy = y0 + pad + row_h * i + row_h / 2
        sx0, sx1 = x0 + pad, x0 + pad + sym_w
        if e.kind == "line":
            polyline(img, np.array([[sx0, cy], [sx1, cy]]), e.colour, 2, outline=None)
        elif e.kind == "dot":
            disc(img, ((sx0 + sx1) / 2, cy), row_h * 0.22, e.colour, outline=None)
        elif e.kind == "cross":
            cross(img, ((sx0 + sx1) / 2, cy), row_h * 0.3, e.colour, 2)
        elif e.kind == "ramp" and e.ramp is not None:
            bar = cv2.resize(e.ramp[None].astype(np.uint8), (sym_w, max(2, row_h // 2)), interpolation=cv2.INTER_LINEAR)
            ry = int(round(cy - bar.shape[0] / 2))
            img[ry:ry + bar.shape[0], sx0:sx0 + sym_w] = bar[: max(0, h - ry), : max(0, w - sx0)]
        else:  # patch
            ph = row_h // 2
            cv2.rectangle(img, (sx0, int(cy - ph / 2)), (sx1, int(cy + ph / 2)), e.colour, -1)
        _, th = text_size(e.label, scale)
        text(img, e.label, (float(sx1 + pad), float(cy + th / 2)), foreground, scale, halo=None)


def cross(img: UInt8[np.ndarray, "h w 3"], centre: tuple[float, float], arm_px: float, colour: RGB,
          thickness: int) -> None:
    """A '+' marker with arms of ``arm_px``."""
    cx, cy = centre
    for a, b in (((cx - arm_px, cy), (cx + arm_px, cy)), ((cx, cy - arm_px), (cx, cy + arm_px))):
        polyline(img, np.array([a, b]), colour, thickness, outline=None)


def emptiest_corner(
    cost: Float[np.ndarray, "h w"], box_w: int, box_h: int, margin_px: int,
    corners: tuple[str, ...] = ("top-right", "bottom-right", "bottom-left", "top-left"),
) -> tuple[int, int]:
    """Top-left pixel of the ``box_w x box_h`` box, ``margin_px`` in from a
    corner, that covers the least ``cost`` (first corner on ties)."""
    h, w = cost.shape
    best, best_cost = (margin_px, margin_px), None
    for name in corners:
        x0 = w - margin_px - box_w if name.endswith("right") else margin_px
        y0 = h - margin_px - box_h if name.startswith("bottom") else margin_px
        x0, y0 = max(0, x0), max(0, y0)
        total = float(cost[y0:y0 + box_h, x0:x0 + box_w].sum())
        if best_cost is None or total < best_cost - 1e-9:
            best, best_cost = (x0, y0), total
    return best


def changed(after: UInt8[np.ndarray, "h w 3"], before: UInt8[np.ndarray, "h w 3"]) -> Bool[np.ndarray, "h w"]:
    """Pixels that differ between two renderings (what the overlays covered)."""
    return np.any(after != before, axis=-1)
