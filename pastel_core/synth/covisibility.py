"""Ground-truth covisibility of evaluation views against the training frames.

For each pixel of an evaluation view (at 2x) the surface point is a material
point on its object. Training frame ``s`` "sees" it if, moved to time ``s``
with its object's rigid motion and projected into training camera ``s`` (at
1x), it lands inside the image, in front of the camera, and its z agrees with
that frame's z-depth map at the nearest pixel within a relative tolerance.
DyCheck's rule then marks a pixel covisible unless at most
``max(5, int(0.1 S))`` of the ``S`` training frames see it; "unseen" pixels
are those no training frame sees.

Evaluation cameras are static, so a static-surface pixel has the same count at
every time: ``EvalCovisibility`` counts those once and only recounts the
pixels that show a moving object.
"""

import torch
from jaxtyping import Bool, Float, Int
from torch import Tensor

from pastel_core.geometry.camera import project
from pastel_core.synth.render import CameraRays, SceneShader, ViewRenderer

_F32 = torch.float32


def covisible_threshold(num_train: int) -> int:
    """Seen in at most this many training frames means not covisible (DyCheck)."""
    return max(5, int(0.1 * num_train))


def count_seen(
    points_in_frame: Float[Tensor, "N 3"],
    cam_from_frame: Float[Tensor, "S 4 4"],
    K: Float[Tensor, "3 3"],
    train_depth_m: Float[Tensor, "S H W"],
    rel_tol: float,
    chunk_elems: int = 1 << 21,
) -> Int[Tensor, " N"]:
    """How many training frames see each point.

    Args:
        points_in_frame: points in one rigid frame (world, or an object's).
        cam_from_frame: training camera ``s`` from that frame at time ``s``.
        K: training intrinsics at the depth maps' resolution.
        train_depth_m: training z-depth maps; 0 is invalid.
        rel_tol: ``|z - depth| <= rel_tol depth`` counts as seen.
        chunk_elems: bound on ``frames x points`` processed at once (memory).
    """
    num_frames, height, width = train_depth_m.shape
    num_points = points_in_frame.shape[0]
    counts = torch.zeros(num_points, dtype=torch.long)
    if num_points == 0:
        return counts
    flat_depth = train_depth_m.reshape(num_frames, -1)
    points = points_in_frame.to(_F32)
    K32 = K.to(_F32)
    chunk_frames = max(1, min(num_frames, chunk_elems // num_points))
    for start in range(0, num_frames, chunk_frames):
        cams = cam_from_frame[start : start + chunk_frames].to(_F32)  # [s, 4, 4]
        # Same as transform_points(cams, points), which broadcasts [s, 1, 3, 3] @ [N, 3, 1] into
        # s*N small matrix products; one [N, 3] @ [s, 3, 3] matmul is about twice as fast here.
        points_in_cam = points @ cams[:, :3, :3].transpose(1, 2) + cams[:, None, :3, 3]  # [s, N, 3]
        uv, z = project(points_in_cam, K32)
        col = torch.floor(uv[..., 0] + 0.5)  # nearest pixel centre; NaN behind the camera
        row = torch.floor(uv[..., 1] + 0.5)
        inside = (col >= 0) & (col < width) & (row >= 0) & (row < height)  # NaN compares False
        pix = torch.where(inside, row * width + col, torch.zeros_like(col)).long()
        depth = torch.gather(flat_depth[start : start + chunk_frames], 1, pix)  # [s, N]
        seen = inside & (depth > 0) & ((z - depth).abs() <= rel_tol * depth)
        counts += seen.sum(0)
    return counts


class EvalCovisibility:
    """Covisibility counts of one static evaluation camera at 2x, per time."""

    def __init__(
        self,
        shader: SceneShader,
        cam_from_world: Float[Tensor, "4 4"],
        K_eval: Float[Tensor, "3 3"],
        width: int,
        height: int,
        train_cam_from_world: Float[Tensor, "S 4 4"],
        K_train: Float[Tensor, "3 3"],
        train_depth_m: Float[Tensor, "S H W"],
        *,
        rel_tol: float,
        chunk_rays: int,
    ) -> None:
        self.shader = shader
        rays = CameraRays(K_eval, width, height, supersample=1)
        self.renderer = ViewRenderer(shader, cam_from_world, rays, octaves=1, chunk_rays=chunk_rays, colour=False)
        self.train_cam_from_world = train_cam_from_world
        self.K_train, self.train_depth_m, self.rel_tol = K_train, train_depth_m, rel_tol
        train_times = torch.arange(train_cam_from_world.shape[0])
        self.world_from_object = shader.scene.world_from_object(train_times)  # [S, K, 4, 4]
        self._static_counts: Int[Tensor, "H W"] | None = None
        self.shape = (height, width)

    def _cam_from_object(self, obj: int) -> Float[Tensor, "S 4 4"]:
        return self.train_cam_from_world @ self.world_from_object[:, obj]

    def _count(self, index: Int[Tensor, " P"], points_in_object: Float[Tensor, "P 3"]) -> Int[Tensor, " P"]:
        counts = torch.zeros(points_in_object.shape[0], dtype=torch.long)
        for obj in torch.unique(index).tolist():
            sel = index == obj
            cam_from_object = self.train_cam_from_world @ self.world_from_object[:, obj]  # [S, 4, 4]
            counts[sel] = count_seen(
                points_in_object[sel],
                cam_from_object,
                self.K_train,
                self.train_depth_m,
                self.rel_tol,
            )
        return counts

    def counts(self, time_id: int) -> Int[Tensor, "H W"]:
        """Training frames that see each pixel's surface point at ``time_id``."""
        if self._static_counts is None:
            index, points = self.renderer.static_geometry()
            self._static_counts = self._count(index.flatten(), points.reshape(-1, 3)).reshape(self.shape)
        view = self.renderer.render(time_id)
        counts = self._static_counts.clone()
        if view.moving.any():
            counts[view.moving] = self._count(view.object_index[view.moving], view.points_in_object[view.moving])
        return counts


def covisibility_masks(counts: Int[Tensor, "H W"], num_train: int) -> tuple[Bool[Tensor, "H W"], Bool[Tensor, "H W"]]:
    """``(covisible, unseen)`` from per-pixel counts of seeing training frames."""
    return counts > covisible_threshold(num_train), counts == 0
