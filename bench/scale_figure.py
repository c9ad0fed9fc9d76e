"""The cost ladder as a log-log figure: each stage's compute time, and the whole run's, against the pixels the
scene holds (width x height x training frames), one point per setting of ``pastel bench scale``."""

import math
from pathlib import Path

import numpy as np

from pastel_core.fileio.images import write_png
from pastel_core.viz.draw import disc, polyline, text
from pastel_core.viz.palette import GRID_RGB, PAPER_RGB

_MARGIN = (70, 150, 36, 50)  # left, right, top, bottom
# One colour per stage, in pipeline order (ten stages, no two alike).
_STAGE_RGB = ((31, 119, 180), (140, 86, 75), (214, 39, 40), (148, 103, 189), (23, 190, 207), (188, 189, 34),
              (255, 127, 14), (44, 160, 44), (227, 119, 194), (127, 127, 127))


def ladder_figure(result: dict, width: int = 960, height: int = 540) -> np.ndarray:
    rows = [r for r in result["rows"] if r["status"] == "completed"]
    img = np.full((height, width, 3), PAPER_RGB, np.uint8)
    if not rows:
        return img
    left, right, top, bottom = _MARGIN
    x0, x1, y0, y1 = left, width - right, top, height - bottom
    xs = np.log10([r["width"] * r["height"] * r["frames"] for r in rows])
    series = {"total": [r["total_seconds"] for r in rows]}
    for stage in rows[0]["stages"]:
        series[stage] = [max(r["stages"][stage]["compute_seconds"], 1e-2) for r in rows]
    ys_all = np.log10(np.concatenate([np.asarray(v, float) for v in series.values()]))
    lo_x, hi_x = math.floor(xs.min() * 2) / 2, math.ceil(xs.max() * 2) / 2
    lo_y, hi_y = math.floor(ys_all.min()), math.ceil(ys_all.max())
    hi_x, hi_y = max(hi_x, lo_x + 0.5), max(hi_y, lo_y + 1)
    px = lambda v: x0 + (v - lo_x) / (hi_x - lo_x) * (x1 - x0)  # noqa: E731
    py = lambda v: y1 - (v - lo_y) / (hi_y - lo_y) * (y1 - y0)  # noqa: E731
    for decade in range(lo_y, hi_y + 1):
        polyline(img, np.array([[x0, py(decade)], [x1, py(decade)]]), GRID_RGB, 1, outline=None)
        text(img, f"{10.0 ** decade:g} s", (6.0, py(decade) + 4), (60, 60, 60), 0.4, halo=None)
    for tick in np.arange(lo_x, hi_x + 1e-9, 0.5):
        polyline(img, np.array([[px(tick), y0], [px(tick), y1]]), GRID_RGB, 1, outline=None)
        text(img, f"{10.0 ** tick / 1e6:.3g} M", (px(tick) - 16, float(y1 + 16)), (60, 60, 60), 0.4, halo=None)
    text(img, "pixels x frames", (float(x0 + (x1 - x0) / 2 - 50), float(height - 12)), (0, 0, 0), 0.45, halo=None)
    for i, (name, values) in enumerate(series.items()):
        colour = (0, 0, 0) if name == "total" else _STAGE_RGB[(i - 1) % len(_STAGE_RGB)]
        pts = np.stack([[px(x) for x in xs], [py(y) for y in np.log10(values)]], -1)
        polyline(img, pts, colour, 3 if name == "total" else 2, outline=None)
        for p in pts:
            disc(img, (float(p[0]), float(p[1])), 3.5, colour)
        text(img, name, (float(x1 + 12), float(y0 + 14 + 18 * i)), colour, 0.5, halo=None)
    text(img, f"pastel bench scale: compute time per stage ({result.get('preset', 'default')} preset)",
         (float(x0), 22.0), (0, 0, 0), 0.55, halo=None)
    return img


def write_ladder_figure(result: dict, path: Path) -> Path:
    write_png(Path(path), ladder_figure(result))
    return Path(path)
