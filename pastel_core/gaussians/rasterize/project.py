"""3D Gaussians to screen-space conics, as gsplat 1.5.3 computes them
in pastel's camera conventions.

* Covariance ``(R S)(R S)^T`` from a normalised quaternion (w, x, y, z) and scales.
* Camera: ``cam_from_world`` (OpenCV axes); a Gaussian is culled when its
  centre's z is outside (near, far).
* EWA Jacobian of the pinhole at the centre, with x/z and y/z clamped to
  1.3x the half field of view (for the Jacobian only); ``eps2d`` (0.3) is
  added to the 2D covariance diagonal.
* Screen extent per axis: ``ceil(min(3.33, sqrt(2 ln(255 o))) sqrt(Sigma_2D
  diagonal))``; culled below opacity 1/255, with a non-positive determinant,
  or when the box misses the image.

Pixels: pastel puts pixel centres at integer coordinates (``geometry.conventions``,
``PIXEL_CENTER_OFFSET = 0``); gsplat evaluates pixel (i, j) at (j + 0.5, i + 0.5)
of its own K. The two agree when gsplat gets ``cx + 0.5, cy + 0.5``: the gsplat
backend shifts K so, and the torch backends evaluate pixel (i, j) at (j, i).
"""

from dataclasses import dataclass

import torch
from jaxtyping import Bool, Float, Int
from torch import Tensor

from pastel_core.geometry.se3 import quat_to_rotmat

ALPHA_MIN = 1.0 / 255.0
EXTEND_MAX = 3.33
FOV_CLAMP = 1.3


@dataclass(frozen=True)
class Projected:
    means2d: Float[Tensor, "C N 2"]  # pixels, pastel's centres
    conics: Float[Tensor, "C N 3"]  # (a, b, c) of the inverse 2D covariance [[a, b], [b, c]]
    depths: Float[Tensor, "C N"]  # camera z of the centres
    radii: Int[Tensor, "C N 2"]  # per-axis half extent in pixels; 0 = culled
    visible: Bool[Tensor, "C N"]


def covariance(quats_wxyz: Float[Tensor, "N 4"], scales: Float[Tensor, "N 3"]) -> Float[Tensor, "N 3 3"]:
    """``(R S)(R S)^T``; the quaternion is normalised."""
    m = quat_to_rotmat(quats_wxyz) * scales[:, None, :]
    return m @ m.transpose(-1, -2)


def project_gaussians(
    means: Float[Tensor, "N 3"], covars: Float[Tensor, "N 3 3"], opacities: Float[Tensor, " N"],
    cam_from_world: Float[Tensor, "C 4 4"], K: Float[Tensor, "C 3 3"], width: int, height: int,
    near: float = 0.01, far: float = 1e10, eps2d: float = 0.3,
) -> Projected:
    rot, trans = cam_from_world[:, None, :3, :3], cam_from_world[:, None, :3, 3]  # [C, 1, 3, 3], [C, 1, 3]
    mean_c = (rot @ means[None, :, :, None])[..., 0] + trans  # [C, N, 3]
    cov_c = rot @ covars[None] @ rot.transpose(-1, -2)  # [C, N, 3, 3]
    x, y, z = mean_c.unbind(-1)
    fx, fy = K[:, 0, 0, None], K[:, 1, 1, None]
    cx, cy = K[:, 0, 2, None], K[:, 1, 2, None]
    # gsplat's frustum limits are written for its corner-origin K: (W - cx') / fx with cx' = cx + 0.5.
    tan_x, tan_y = width / (2 * fx), height / (2 * fy)
    lim_x_neg, lim_x_pos = (cx + 0.5) / fx + (FOV_CLAMP - 1) * tan_x, (width - cx - 0.5) / fx + (FOV_CLAMP - 1) * tan_x
    lim_y_neg, lim_y_pos = (cy + 0.5) / fy + (FOV_CLAMP - 1) * tan_y, (height - cy - 0.5) / fy + (FOV_CLAMP - 1) * tan_y
    safe_z = torch.where(z > 0, z, torch.ones_like(z))
    tx = (x / safe_z).clamp(-lim_x_neg, lim_x_pos) * safe_z
    ty = (y / safe_z).clamp(-lim_y_neg, lim_y_pos) * safe_z
    zeros = torch.zeros_like(z)
    J = torch.stack([torch.stack([fx / safe_z, zeros, -fx * tx / safe_z**2], -1),
                     torch.stack([zeros, fy / safe_z, -fy * ty / safe_z**2], -1)], -2)  # [C, N, 2, 3]
    cov2 = J @ cov_c @ J.transpose(-1, -2) + eps2d * torch.eye(2, dtype=means.dtype, device=means.device)
    sxx, sxy, syy = cov2[..., 0, 0], cov2[..., 0, 1], cov2[..., 1, 1]
    det = sxx * syy - sxy**2
    safe_det = torch.where(det > 0, det, torch.ones_like(det))
    conics = torch.stack([syy / safe_det, -sxy / safe_det, sxx / safe_det], -1)
    means2d = torch.stack([fx * x / safe_z + cx, fy * y / safe_z + cy], -1)
    o = opacities.detach()[None].expand_as(z)
    extend = torch.sqrt(2 * torch.log((255.0 * o).clamp_min(1.0))).clamp(max=EXTEND_MAX)
    radii = torch.stack([torch.ceil(extend * sxx.detach().clamp_min(0).sqrt()),
                         torch.ceil(extend * syy.detach().clamp_min(0).sqrt())], -1)
    # Pixel (i, j) sits at (j, i): the box [mean - r, mean + r] must meet [-0.5, W - 0.5] x [-0.5, H - 0.5].
    m2 = means2d.detach()
    on_image = ((m2[..., 0] + radii[..., 0] > -0.5) & (m2[..., 0] - radii[..., 0] < width - 0.5)
                & (m2[..., 1] + radii[..., 1] > -0.5) & (m2[..., 1] - radii[..., 1] < height - 0.5))
    visible = (z > near) & (z < far) & (det > 0) & (o >= ALPHA_MIN) & on_image & (radii > 0).all(-1)
    radii = torch.where(visible[..., None], radii, 0).to(torch.int32)
    return Projected(means2d, conics, z, radii, visible)

