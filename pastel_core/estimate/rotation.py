"""The fallback when structure from motion cannot register a clip: a camera that only rotates.

A handheld clip filmed from one spot (or with too little texture away from a
subject that fills the frame) has no baseline to triangulate, which is also
exactly how a panorama is shot. Each consecutive pair gives a homography
``H = K R_rel K^-1`` (SIFT matches, or dense DIS flow where SIFT finds too
few, RANSAC); ``R_rel = K^-1 H K`` projected onto
SO(3) is chained into ``cam_from_world`` rotations with the centre fixed at
the origin. The focal length is the dataset's, or COLMAP's default guess of
1.2 x the longer side (a 45-degree field of view). Depth is then constant, 1
scene unit: with no translation it changes no reprojection, and the frames
back-project onto a unit sphere around the camera, the panorama of the clip.
"""

from dataclasses import dataclass

import cv2
import numpy as np

from pastel_core.errors import StageError
from pastel_core.geometry.camera import intrinsics_matrix

DEFAULT_FOCAL_FACTOR = 1.2  # COLMAP ImageReaderOptions.default_focal_length_factor


@dataclass(frozen=True)
class RotationResult:
    cam_from_world: np.ndarray  # [N, 4, 4], centres at the origin
    intrinsics: np.ndarray  # [N, 3, 3]
    inlier_fractions: np.ndarray  # [N - 1] RANSAC inliers of each consecutive pair (0 = no match, held)

    @property
    def num_held(self) -> int:
        return int((self.inlier_fractions == 0).sum())


def project_to_rotation(m: np.ndarray) -> np.ndarray:
    u, _, vt = np.linalg.svd(m)
    r = u @ vt
    return r if np.linalg.det(r) > 0 else u @ np.diag([1.0, 1.0, -1.0]) @ vt


def _matches(sift, matcher, grey_a, grey_b) -> tuple[np.ndarray, np.ndarray]:
    kp_a, des_a = sift.detectAndCompute(grey_a, None)
    kp_b, des_b = sift.detectAndCompute(grey_b, None)
    if des_a is None or des_b is None or len(kp_a) < 8 or len(kp_b) < 8:
        return np.zeros((0, 2)), np.zeros((0, 2))
    pairs = [p for p in matcher.knnMatch(des_a, des_b, k=2) if len(p) == 2]
    good = [m for m, n in pairs if m.distance < 0.75 * n.distance]  # Lowe's ratio test
    a = np.array([kp_a[m.queryIdx].pt for m in good], np.float64).reshape(-1, 2)
    b = np.array([kp_b[m.trainIdx].pt for m in good], np.float64).reshape(-1, 2)
    return a, b


def _flow_matches(rgb_a: np.ndarray, rgb_b: np.ndarray, stride: int = 6,
                  min_std: float = 4.0) -> tuple[np.ndarray, np.ndarray]:
    """Correspondences from dense DIS flow on a pixel grid, kept where the forward-backward check passes
    and the image has texture (grey-level standard deviation over 9x9 above ``min_std``: flow in a blank
    region is the smoother's guess, not a measurement)."""
    from pastel_core.estimate.flow import DisFlow
    from pastel_core.estimate.masks import forward_backward_ok

    flow = DisFlow()
    forward, backward = flow(rgb_a, rgb_b), flow(rgb_b, rgb_a)
    grey = cv2.cvtColor(np.ascontiguousarray(rgb_a), cv2.COLOR_RGB2GRAY).astype(np.float32)
    var = cv2.blur(grey * grey, (9, 9)) - cv2.blur(grey, (9, 9)) ** 2
    ok = forward_backward_ok(forward, backward) & (var > min_std**2)
    ys, xs = np.mgrid[0:rgb_a.shape[0]:stride, 0:rgb_a.shape[1]:stride]
    keep = ok[ys, xs]
    a = np.stack([xs[keep], ys[keep]], axis=1).astype(np.float64)
    return a, a + forward[ys[keep], xs[keep]].astype(np.float64)


def rotation_only_poses(rgb: np.ndarray, known_K: np.ndarray | None, name: str = "scene",
                        min_matches: int = 12, max_held_fraction: float = 0.5) -> RotationResult:
    """Rotations chained from consecutive homographies of frames ``rgb [N, H, W, 3]``.

    A pair with no usable correspondence (an object covering the lens, a blur) holds the rotation
    (identity step) and counts as held; more than ``max_held_fraction`` held pairs is a ``StageError``.
    """
    count, height, width = rgb.shape[:3]
    if known_K is not None:
        K = known_K[0]
    else:
        focal = DEFAULT_FOCAL_FACTOR * max(width, height)
        K = intrinsics_matrix(focal, focal, (width - 1) / 2, (height - 1) / 2).numpy()
    K_inv = np.linalg.inv(K)
    sift = cv2.SIFT_create(nfeatures=4000)
    matcher = cv2.BFMatcher(cv2.NORM_L2)
    greys = [cv2.cvtColor(np.ascontiguousarray(f), cv2.COLOR_RGB2GRAY) for f in rgb]
    rotations = [np.eye(3)]
    fractions = []
    for i in range(count - 1):
        a, b = _matches(sift, matcher, greys[i], greys[i + 1])
        if len(a) < min_matches:  # too little texture for SIFT: dense flow still gives correspondences
            a, b = _flow_matches(rgb[i], rgb[i + 1])
        H, inliers = cv2.findHomography(a, b, cv2.RANSAC, 3.0) if len(a) >= min_matches else (None, None)
        if H is None or abs(np.linalg.det(H)) < 1e-12:
            fractions.append(0.0)
            rotations.append(rotations[-1])
            continue
        fractions.append(float(inliers.mean()))
        m = K_inv @ H @ K  # lambda R_{i+1} R_i^T: a homography is defined up to scale (and sign)
        rel = project_to_rotation(m / np.cbrt(np.linalg.det(m)))
        rotations.append(rel @ rotations[-1])
    held = sum(f == 0 for f in fractions)
    if held > max_held_fraction * max(1, count - 1):
        raise StageError(f"scene {name}: {held} of {count - 1} consecutive frame pairs share no usable "
                         "correspondence; neither structure from motion nor the rotation-only fallback can place "
                         "the frames (too little texture, or the view is covered)")
    poses = np.tile(np.eye(4), (count, 1, 1))
    poses[:, :3, :3] = np.stack(rotations)
    return RotationResult(cam_from_world=poses, intrinsics=np.repeat(K[None], count, axis=0),
                          inlier_fractions=np.array(fractions))
