"""Ground-truth covisibility of evaluation views against the training frames.

For each pixel of an evaluation view (at 2x) the surface point is a material
point on its object. Training frame ``s`` "sees" it if, moved to time ``s``
with its object's rigid motion and projected into training camera ``s`` (at
1x), it lands inside the image, in front of the camera, and its z agrees with
that frame's z-depth map at the nearest pixel within a relative tolerance.
DyCheck's rule (``geometry/covisibility.py``) then marks a pixel covisible
unless at most ``max(5, int(0.1 S))`` of the ``S`` training frames see it;
"unseen" pixels are those no training frame sees.

Evaluation cameras are static, so a static-surface pixel has the same count at
every time: ``EvalCovisibility`` counts those once and only recounts the
pixels that show a moving object.
"""

import torch
from jaxtyping import Float, Int
from torch import Tensor

from pastel_core.geometry.covisibility import count_seen
from pastel_core.synth.render import CameraRays, SceneShader, ViewRenderer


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
