"""Covisibility masks of Kubric-4D's evaluation views, from the multi-view depth.

DyCheck marks a validation pixel covisible when more than ``max(5, int(0.1 S))``
of the ``S`` training frames see it, and decides "sees" with optical flow and
a forward-backward check. Kubric-4D ships what that flow estimates: every
view's depth, the instance segmentation and every object's pose per frame
(the metadata's ``instances``). So here "sees" is geometric
(``geometry/covisibility.py``):

* a pixel of an evaluation view at time ``t`` is lifted to 3D with that
  view's z-depth;
* on an object (segmentation id ``k > 0``), it is a material point of
  instance ``k - 1`` and moves with it: at training time ``s`` it is at
  ``world_from_object(s) object_from_world(t) X``; on the background (id 0)
  it stays where it is;
* training frame ``s`` sees it when it projects inside the frame, in front of
  the camera, onto a pixel whose z-depth agrees within ``rel_tol`` (an
  occlusion test against what that frame shows at ``s``).

A pixel without depth is not covisible. An object id without an entry in
``instances`` is an error: its motion is unknown.

Kubric-4D's cameras are static, so a background pixel of one view shows the
same static point at every time: its count is computed once per view and
reused, and only the object pixels are counted per time. At 576x384 against
60 training frames on 2 cores, a view's first frame took 0.69 s and each
later one 0.034 s (0.67-0.72 s each without the reuse).
"""

import numpy as np
import torch
from jaxtyping import Float, Int
from torch import Tensor

from pastel_core.geometry.camera import backproject_depth
from pastel_core.geometry.covisibility import count_seen, covisible_threshold
from pastel_core.geometry.se3 import make_transform, quat_to_rotmat, se3_inverse

_F64 = torch.float64
#: Relative z-depth agreement that counts as "the same surface" (as the synthetic scenes' masks use).
REL_TOL = 0.015


def world_from_instances(positions: np.ndarray, quaternions: np.ndarray) -> Float[Tensor, "T K 4 4"]:
    """Every instance's pose per frame from the metadata's ``positions`` [K, T, 3] and ``quaternions``
    [K, T, 4] (w, x, y, z), float64, time first."""
    rot = quat_to_rotmat(torch.from_numpy(np.asarray(quaternions, np.float64)))
    pose = make_transform(rot, torch.from_numpy(np.asarray(positions, np.float64)))  # [K, T, 4, 4]
    return pose.transpose(0, 1).contiguous()


class KubricCovisibility:
    """Counts, for evaluation pixels, the training frames that see them.

    Args:
        train_cam_from_world: the input view's cameras, one per training frame.
        K_train: its intrinsics at the training depth maps' resolution.
        train_depth_m: training z-depth maps [S, H, W] (0 = invalid).
        train_times: the time of each training frame (an index into ``world_from_object``).
        world_from_object: instance poses [T, K, 4, 4]; K = 0 when the scene has no objects.
        rel_tol: relative z agreement of "the same surface".
    """

    def __init__(self, train_cam_from_world: Float[Tensor, "S 4 4"], K_train: Float[Tensor, "3 3"],
                 train_depth_m: Float[Tensor, "S H W"], train_times: list[int],
                 world_from_object: Float[Tensor, "T K 4 4"], rel_tol: float = REL_TOL) -> None:
        self.train_cam_from_world = train_cam_from_world.to(_F64)
        self.K_train, self.train_depth_m, self.rel_tol = K_train, train_depth_m, rel_tol
        self.train_times = torch.as_tensor(train_times)
        self.world_from_object = world_from_object.to(_F64)
        # (camera, intrinsics, size) -> per-pixel counts of the background, -1 where not yet counted
        self._background: dict[bytes, Tensor] = {}

    @property
    def num_train(self) -> int:
        return self.train_cam_from_world.shape[0]

    def counts(self, cam_from_world: Float[Tensor, "4 4"], K: Float[Tensor, "3 3"], depth_m: Float[Tensor, "H W"],
               ids: Int[Tensor, "H W"], time_id: int) -> Int[Tensor, "H W"]:
        """Training frames that see each pixel of one evaluation view at ``time_id`` (0 where no depth).

        Raises:
            ValueError: if a segmentation id has no instance pose.
        """
        world_from_cam = se3_inverse(cam_from_world.to(_F64))
        points = backproject_depth(depth_m.to(_F64), K.to(_F64), world_from_cam).reshape(-1, 3)
        flat_ids = ids.reshape(-1).long()
        valid = depth_m.reshape(-1) > 0
        counts = torch.zeros(flat_ids.shape[0], dtype=torch.long)
        num_objects = self.world_from_object.shape[1]
        key = cam_from_world.to(_F64).numpy().tobytes() + K.to(_F64).numpy().tobytes() + bytes(str(ids.shape), "ascii")
        known = self._background.setdefault(key, torch.full_like(counts, -1))
        for obj in torch.unique(flat_ids[valid]).tolist():
            sel = valid & (flat_ids == obj)
            if obj == 0:
                todo = sel & (known < 0)
                if todo.any():
                    known[todo] = count_seen(points[todo], self.train_cam_from_world, self.K_train,
                                             self.train_depth_m, self.rel_tol)
                counts[sel] = known[sel]
                continue
            if obj > num_objects:
                raise ValueError(f"segmentation id {obj} but the metadata lists {num_objects} instances")
            object_from_world = se3_inverse(self.world_from_object[time_id, obj - 1])
            in_object = points[sel] @ object_from_world[:3, :3].T + object_from_world[:3, 3]
            cam_from_object = self.train_cam_from_world @ self.world_from_object[self.train_times, obj - 1]
            counts[sel] = count_seen(in_object, cam_from_object, self.K_train, self.train_depth_m, self.rel_tol)
        return counts.reshape(ids.shape)

    def covisible(self, cam_from_world: Float[Tensor, "4 4"], K: Float[Tensor, "3 3"], depth_m: Float[Tensor, "H W"],
                  ids: Int[Tensor, "H W"], time_id: int) -> np.ndarray:
        """DyCheck's rule on ``counts``: bool [H, W]."""
        return (self.counts(cam_from_world, K, depth_m, ids, time_id) > covisible_threshold(self.num_train)).numpy()
