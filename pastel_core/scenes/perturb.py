"""Simulated estimation errors (the paper's supplementary Table 'robustness'):
Gaussian noise on the training depth and on the training camera orientations.

The evaluation cameras keep their true poses: the table measures what wrong
estimates of the input do to the views that are scored.
"""

import math

import numpy as np
import torch

from pastel_core.artifacts.models import SceneArtifact
from pastel_core.fileio.store import ArtifactStore
from pastel_core.geometry.se3 import axis_angle_to_rotmat


def noisy_depth(depth_m: np.ndarray, relative_std: float, rng: np.random.Generator) -> np.ndarray:
    """``d (1 + std * n)``, n ~ N(0, 1) per pixel; invalid pixels (0) stay 0, depth stays positive."""
    factor = 1.0 + relative_std * rng.standard_normal(depth_m.shape, dtype=np.float32)
    return np.where(depth_m > 0, depth_m * np.maximum(factor, 1e-3), 0).astype(np.float32)


def noisy_orientations(cam_from_world: np.ndarray, std_deg: float, rng: np.random.Generator) -> np.ndarray:
    """Each camera turned about its own centre by exp([w]x), w ~ N(0, std^2 I3) in radians.

    Left-multiplying ``[R_n | 0]`` keeps the centre: c' = -(R_n R)^T (R_n t) = -R^T t.
    """
    omega = rng.standard_normal((len(cam_from_world), 3)) * math.radians(std_deg)
    rot = axis_angle_to_rotmat(torch.from_numpy(omega)).numpy()
    out = cam_from_world.copy()
    out[:, :3, :3] = rot @ cam_from_world[:, :3, :3]
    out[:, :3, 3] = (rot @ cam_from_world[:, :3, 3:])[..., 0]
    return out


def perturb_training_estimates(scene: SceneArtifact, depth_std: float, pose_std_deg: float, seed: int,
                               store: ArtifactStore) -> SceneArtifact:
    """The scene with its training depth and/or camera orientations perturbed (a no-op at zero noise)."""
    if depth_std == 0 and pose_std_deg == 0:
        return scene
    rng = np.random.default_rng(seed)
    train = scene.splits["train"]
    update = {}
    if depth_std > 0 and train.depth_m is not None:
        depth = noisy_depth(store.get_array(train.depth_m), depth_std, rng)
        update["depth_m"] = store.put_array(depth, f"{train.depth_m.meaning}; relative noise std {depth_std}")
    if pose_std_deg > 0:
        cams = noisy_orientations(store.get_array(train.cam_from_world), pose_std_deg, rng)
        update["cam_from_world"] = store.put_array(
            cams, f"{train.cam_from_world.meaning}; orientation noise std {pose_std_deg} deg")
    splits = dict(scene.splits)
    splits["train"] = train.model_copy(update=update)
    return scene.model_copy(update={"splits": splits})
