"""What limits a fitted 4D Gaussian scene: its Gaussians' shapes, and how it
renders the frames it was trained on against the views it was not.

* ``gaussian_stats``: counts, and the distributions of the largest axis
  (as a fraction of the scene extent), of the anisotropy (largest over
  smallest axis) and of the opacity, with the share of large, nearly
  transparent Gaussians (larger than ``large_fraction`` of the extent, opacity
  below ``faint_opacity``): the floaters' usual shape.
* ``render_errors``: PSNR of the scene's own render (black background, no
  panorama) over a split's frames, on the whole image, inside and outside the
  frame's dynamic mask (both restricted to the covisible pixels when the
  split has them), and on its covisible pixels.
  On the training frames against the evaluation views this is the
  overfitting gap; inside against outside the masks it separates the moving
  objects from the static scene.

PSNR over a region pools the squared error over every region pixel of the
split's frames first, then takes the log (a region of a few pixels in one
frame does not dominate a mean of per-frame PSNRs).
"""

import math

import numpy as np
import torch

from pastel_core.artifacts.models import SplitArtifact
from pastel_core.fileio.store import ArtifactStore
from pastel_core.gaussians.model import GaussianScene

QUANTILES = (0.5, 0.9, 0.99)


def _quantiles(x: torch.Tensor) -> dict[str, float]:
    if len(x) == 0:
        return {}
    q = torch.quantile(x.double(), torch.tensor(QUANTILES, dtype=torch.float64))
    return {f"p{round(100 * p)}": float(v) for p, v in zip(QUANTILES, q, strict=True)}


def gaussian_stats(scene: GaussianScene, extent: float, large_fraction: float = 0.01,
                   faint_opacity: float = 0.1) -> dict:
    """Counts and shape distributions of the static and the dynamic Gaussians."""
    out: dict = {"extent": extent}
    for which in ("static", "dynamic"):
        gset = getattr(scene, which)
        with torch.no_grad():
            scales = torch.exp(gset.log_scales)
            opacity = torch.sigmoid(gset.opacity_logits)
        largest = scales.max(1).values / extent if len(gset) else scales.new_zeros(0)
        anisotropy = scales.max(1).values / scales.min(1).values.clamp_min(1e-12) if len(gset) else largest
        large_faint = (largest > large_fraction) & (opacity < faint_opacity)
        out[which] = {"count": len(gset), "largest_axis_of_extent": _quantiles(largest),
                      "anisotropy": _quantiles(anisotropy), "opacity": _quantiles(opacity),
                      "faint_fraction": float((opacity < faint_opacity).float().mean()) if len(gset) else 0.0,
                      "large_faint_fraction": float(large_faint.float().mean()) if len(gset) else 0.0}
    return out


def _psnr(sq_error: float, count: int) -> float | None:
    if count == 0:
        return None
    mse = sq_error / count
    return 99.0 if mse <= 0 else 10 * math.log10(1.0 / mse)


def render_errors(scene: GaussianScene, split: SplitArtifact, train: SplitArtifact, store: ArtifactStore,
                  every: int = 1, backend: str = "auto") -> dict[str, float | None]:
    """Pooled PSNR of the scene's renders of every ``every``-th frame of ``split`` (at the time
    ``train.frame_position`` gives, as the render stage does): ``psnr`` (whole image), ``psnr_dynamic`` /
    ``psnr_static`` (inside / outside the dynamic mask), ``psnr_covisible``."""
    rgb = store.get_array(split.rgb, mmap=True)
    cams = store.get_array(split.cam_from_world)
    Ks = store.get_array(split.intrinsics)
    dynamic = None if split.dynamic_mask is None else store.get_array(split.dynamic_mask, mmap=True)
    covisible = None if split.covisible is None else store.get_array(split.covisible, mmap=True)
    sums = {k: [0.0, 0] for k in ("psnr", "psnr_dynamic", "psnr_static", "psnr_covisible")}
    device = scene.static.means.device
    with torch.no_grad():
        for i in range(0, split.num_frames, every):
            cam, K = (torch.from_numpy(a[i][None]).float().to(device) for a in (cams, Ks))
            out = scene.render(train.frame_position(split.time_ids[i]), cam, K, split.width, split.height,
                               backend=backend)
            pred = np.asarray(out.rgb[0].clamp(0, 1).cpu().numpy() * 255, np.uint8).astype(np.float64) / 255
            err = ((pred - np.asarray(rgb[i], np.float64) / 255) ** 2).mean(-1)
            seen = np.ones(err.shape, bool) if covisible is None else np.asarray(covisible[i], bool)
            regions = {"psnr": np.ones(err.shape, bool)}
            if covisible is not None:
                regions["psnr_covisible"] = seen
            if dynamic is not None:
                regions["psnr_dynamic"] = np.asarray(dynamic[i], bool) & seen
                regions["psnr_static"] = ~np.asarray(dynamic[i], bool) & seen
            for key, region in regions.items():
                sums[key][0] += float(err[region].sum())
                sums[key][1] += int(region.sum())
    return {k: _psnr(s, n) for k, (s, n) in sums.items() if n or k == "psnr"}
