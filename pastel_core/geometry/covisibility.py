"""DyCheck's covisibility rule, and the geometric test of "a training frame sees this point".

DyCheck marks a validation pixel covisible unless at most ``max(5, int(0.1 S))``
of the ``S`` training frames see it (``tools/process_covisible.py``: RAFT
flow from the validation image to every training frame, with a
forward-backward occlusion check). Where the geometry is known (the synthetic
scenes, Kubric-4D's depth and object poses), "sees" is decided geometrically
instead: the surface point, moved to the training frame's time, projects
inside that frame, in front of its camera, onto a pixel whose z-depth agrees
within a relative tolerance (``count_seen``).
"""

import torch
from jaxtyping import Bool, Float, Int
from torch import Tensor

from pastel_core.geometry.camera import project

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


def covisibility_masks(counts: Int[Tensor, "H W"], num_train: int) -> tuple[Bool[Tensor, "H W"], Bool[Tensor, "H W"]]:
    """``(covisible, unseen)`` from per-pixel counts of seeing training frames."""
    return counts > covisible_threshold(num_train), counts == 0
