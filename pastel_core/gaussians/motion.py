"""Motion bases: the Shape-of-Motion parameterisation of dynamic Gaussians
(Wang et al., 2024).

K global rigid motions per frame, ``world_t_from_canonical[k, t]``, stored as
a 6D rotation (Zhou et al.) and a translation. A dynamic Gaussian has
canonical-frame parameters and ``K`` motion logits; at time t its weights
``w = softmax(logits)`` blend the bases linearly (6D rotations and
translations, as SoM does), and the blend moves its mean and rotates its
orientation:

    R_t, p_t = rot6d_to_rotmat(sum_k w_k r_kt), sum_k w_k p_kt
    mean_t = R_t mean + p_t,   quat_t = quat(R_t) (x) quat

The bases are the identity at the canonical frame. Few bases (K ~ 10) cost
``O(K T + N K)`` parameters and almost nothing per step, which matters on a
CPU where a deformation network costs as much as the rasterizer.
"""

import math

import torch
from jaxtyping import Float
from torch import Tensor, nn

from pastel_core.geometry.se3 import quat_multiply, rot6d_to_rotmat, rotmat_to_quat, rotmat_to_rot6d


class MotionBases(nn.Module):
    def __init__(self, num_bases: int, num_frames: int, canonical_t: int,
                 translations: Float[Tensor, "K T 3"] | None = None,
                 rotations: Float[Tensor, "K T 3 3"] | None = None) -> None:
        super().__init__()
        eye = torch.eye(3).expand(num_bases, num_frames, 3, 3)
        rot = eye if rotations is None else rotations
        self.rot6d = nn.Parameter(rotmat_to_rot6d(rot).clone().float())
        self.transl = nn.Parameter(torch.zeros(num_bases, num_frames, 3) if translations is None
                                   else translations.clone().float())
        self.canonical_t = canonical_t

    @property
    def num_bases(self) -> int:
        return self.rot6d.shape[0]

    @property
    def num_frames(self) -> int:
        return self.rot6d.shape[1]

    @staticmethod
    def _at(x: Float[Tensor, "K T D"], t: int | float) -> Float[Tensor, "K D"]:
        """``x`` at frame ``t``; between two frames, linearly between theirs (as the blend over bases is)."""
        lo = math.floor(t)
        frac = t - lo
        return x[:, lo] if frac == 0 else torch.lerp(x[:, lo], x[:, lo + 1], frac)

    def blend(self, weights: Float[Tensor, "N K"],
              t: int | float) -> tuple[Float[Tensor, "N 3 3"], Float[Tensor, "N 3"]]:
        """Per-Gaussian rotation and translation at frame ``t`` (a fraction: between two frames)."""
        return rot6d_to_rotmat(weights @ self._at(self.rot6d, t)), weights @ self._at(self.transl, t)

    def move(self, means: Float[Tensor, "N 3"], quats_wxyz: Float[Tensor, "N 4"], weights: Float[Tensor, "N K"],
             t: int | float) -> tuple[Float[Tensor, "N 3"], Float[Tensor, "N 4"]]:
        """Canonical means and orientations carried to frame ``t``."""
        rot, transl = self.blend(weights, t)
        means_t = (rot @ means[..., None])[..., 0] + transl
        return means_t, quat_multiply(rotmat_to_quat(rot), torch.nn.functional.normalize(quats_wxyz, dim=-1))

    def acceleration_loss(self) -> Tensor:
        """Mean squared second difference over time of rotations (6D) and translations (x2), as SoM weights."""
        if self.num_frames < 3:
            return self.transl.sum() * 0.0
        accel = lambda x: x[:, 2:] - 2 * x[:, 1:-1] + x[:, :-2]  # noqa: E731
        return accel(self.rot6d).square().mean() + 2.0 * accel(self.transl).square().mean()


def nearest_neighbours(points: Float[Tensor, "N 3"], k: int, chunk: int = 4096) -> Tensor:
    """[N, k] indices of each point's ``k`` nearest other points (fewer points: all the others, repeated)."""
    n = len(points)
    k_eff = min(k, max(n - 1, 0))
    if k_eff == 0:
        return torch.zeros(n, 0, dtype=torch.long, device=points.device)
    out = []
    for start in range(0, n, chunk):
        d = torch.cdist(points[start:start + chunk], points)
        d[torch.arange(len(d)), torch.arange(start, start + len(d))] = float("inf")
        out.append(d.topk(k_eff, largest=False).indices)
    return torch.cat(out)


def isometry_loss(canonical: Float[Tensor, "N 3"], moved: Float[Tensor, "N 3"], neighbours: Tensor) -> Tensor:
    """Local rigidity: the mean absolute change of the distances between neighbouring Gaussians from the
    canonical frame to frame t (the isometry term of Dynamic 3D Gaussians, Luiten et al. 2024), over the mean
    canonical distance, so that it does not depend on the scene's scale; the canonical distances are
    constants."""
    if neighbours.numel() == 0:
        return moved.sum() * 0.0
    rest = (canonical[:, None] - canonical[neighbours]).norm(dim=-1).detach()
    now = (moved[:, None] - moved[neighbours]).norm(dim=-1)
    return (now - rest).abs().mean() / rest.mean().clamp_min(1e-12)
