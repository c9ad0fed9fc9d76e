"""Real spherical harmonics up to degree 3, in the basis and order of 3DGS and
gsplat 1.5.3 (``rasterization(..., sh_degree=d)``), so that colours trained
with one backend render the same with the other:
``colour = max(sum_k c_k Y_k(dir) + 0.5, 0)`` with ``dir`` the unit vector
from the camera centre to the Gaussian's mean, in world coordinates.

The constants are the orthonormal real-SH normalisations (tested by
quadrature: the basis is orthonormal on the sphere).
"""

import torch
from jaxtyping import Float
from torch import Tensor

C0 = 0.28209479177387814
C1 = 0.4886025119029199
C2 = (1.0925484305920792, -1.0925484305920792, 0.31539156525252005, -1.0925484305920792, 0.5462742152960396)
C3 = (-0.5900435899266435, 2.890611442640554, -0.4570457994644658, 0.3731763325901154, -0.4570457994644658,
      1.445305721320277, -0.5900435899266435)


def num_sh_bases(degree: int) -> int:
    return (degree + 1) ** 2


def sh_basis(dirs: Float[Tensor, "*B 3"], degree: int) -> Float[Tensor, "*B K"]:
    """The (degree + 1)^2 basis functions at unit directions."""
    if not 0 <= degree <= 3:
        raise ValueError(f"spherical harmonics degree must be 0..3, got {degree}")
    x, y, z = dirs.unbind(-1)
    out = [torch.full_like(x, C0)]
    if degree >= 1:
        out += [-C1 * y, C1 * z, -C1 * x]
    if degree >= 2:
        xx, yy, zz = x * x, y * y, z * z
        out += [C2[0] * x * y, C2[1] * y * z, C2[2] * (2 * zz - xx - yy), C2[3] * x * z, C2[4] * (xx - yy)]
    if degree >= 3:
        out += [C3[0] * y * (3 * xx - yy), C3[1] * x * y * z, C3[2] * y * (4 * zz - xx - yy),
                C3[3] * z * (2 * zz - 3 * xx - 3 * yy), C3[4] * x * (4 * zz - xx - yy), C3[5] * z * (xx - yy),
                C3[6] * x * (xx - 3 * yy)]
    return torch.stack(out, -1)


def sh_to_rgb(coeffs: Float[Tensor, "N K 3"], means: Float[Tensor, "N 3"], cam_centers: Float[Tensor, "C 3"],
              degree: int) -> Float[Tensor, "C N 3"]:
    """View-dependent colour per camera; uses the first (degree + 1)^2 coefficients."""
    need = num_sh_bases(degree)
    if coeffs.shape[-2] < need:
        raise ValueError(f"degree {degree} needs {need} SH coefficients per channel, got {coeffs.shape[-2]}")
    dirs = torch.nn.functional.normalize(means[None] - cam_centers[:, None], dim=-1)  # [C, N, 3]
    basis = sh_basis(dirs, degree)  # [C, N, K]
    return torch.clamp_min(torch.einsum("cnk,nkd->cnd", basis, coeffs[:, :need]) + 0.5, 0.0)
