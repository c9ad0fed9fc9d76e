"""Accuracy of estimates against ground truth (synthetic scenes, or datasets that ship it).

* ATE: camera centres aligned to the truth by the least-squares similarity
  (Umeyama, through Open3D's point-to-point estimator with scaling), then the
  RMS centre error, also as a fraction of the true trajectory's length.
* Depth: absolute relative error on static pixels with valid truth, after
  the same scale (estimates of arbitrary scale are compared once aligned).
* Masks: intersection over union.
"""

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class TrajectoryError:
    ate_rms: float  # truth units
    path_length: float  # truth units
    scale: float  # truth units per estimate unit
    rotation_deg: float  # mean error of the rotation between consecutive frames

    @property
    def ate_fraction(self) -> float:
        return self.ate_rms / self.path_length if self.path_length > 0 else float("nan")


def similarity_alignment(source: np.ndarray, target: np.ndarray) -> np.ndarray:
    """4x4 ``s R | t`` minimising ``sum |s R source + t - target|^2`` over corresponding points [N, 3]."""
    import open3d as o3d

    src = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(np.asarray(source, np.float64)))
    dst = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(np.asarray(target, np.float64)))
    corres = o3d.utility.Vector2iVector(np.stack([np.arange(len(source))] * 2, axis=1).astype(np.int32))
    estimator = o3d.pipelines.registration.TransformationEstimationPointToPoint(with_scaling=True)
    return np.asarray(estimator.compute_transformation(src, dst, corres))


def centres(cam_from_world: np.ndarray) -> np.ndarray:
    rot, t = cam_from_world[:, :3, :3], cam_from_world[:, :3, 3]
    return -np.einsum("nji,nj->ni", rot, t)


def trajectory_error(estimate: np.ndarray, truth: np.ndarray) -> TrajectoryError:
    """ATE of ``estimate`` cam_from_world [N, 4, 4] against ``truth`` after a similarity alignment."""
    c_est, c_true = centres(estimate), centres(truth)
    sim = similarity_alignment(c_est, c_true)
    scale = float(np.cbrt(np.linalg.det(sim[:3, :3])))
    aligned = c_est @ sim[:3, :3].T + sim[:3, 3]
    ate = float(np.sqrt(np.mean(np.sum((aligned - c_true) ** 2, axis=1))))
    length = float(np.linalg.norm(np.diff(c_true, axis=0), axis=1).sum())
    # relative rotation error between consecutive frames (free of the alignment, which a short arc of
    # centres leaves poorly conditioned about its chord)
    def steps(poses):
        return poses[1:, :3, :3] @ np.transpose(poses[:-1, :3, :3], (0, 2, 1))

    angle = rotation_angles_deg(steps(estimate), steps(truth))
    rotation = float(angle.mean()) if len(angle) else 0.0
    return TrajectoryError(ate_rms=ate, path_length=length, scale=scale, rotation_deg=rotation)


def rotation_angles_deg(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Angle (degrees) of ``a_n^T b_n`` for rotation stacks ``[N, 3, 3]``: trace(a^T b) = 1 + 2 cos(angle)."""
    cos = (np.einsum("nij,nij->n", a, b) - 1.0) / 2.0
    return np.degrees(np.arccos(np.clip(cos, -1.0, 1.0)))


def depth_abs_rel(estimate: np.ndarray, truth: np.ndarray, static: np.ndarray | None = None,
                  scale: float = 1.0) -> float:
    """Mean ``|s d_est - d_true| / d_true`` over pixels with both depths valid (and static, when given)."""
    ok = (estimate > 0) & (truth > 0)
    if static is not None:
        ok &= static
    if not ok.any():
        return float("nan")
    return float(np.mean(np.abs(scale * estimate[ok] - truth[ok]) / truth[ok]))


def iou(a: np.ndarray, b: np.ndarray) -> float:
    union = np.logical_or(a, b).sum()
    return float(np.logical_and(a, b).sum() / union) if union else 1.0
