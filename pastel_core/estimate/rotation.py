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

**Only for a camera that turns.** Before the fallback is taken, the clip's
parallax is measured (``clip_parallax``): for frame pairs 1, 2, 4 and 8 frames
apart, the median distance of the pair's epipolar-verified SIFT matches
(fundamental matrix, RANSAC with a 1 px band) from where the homography of
least median residual puts them. A camera that only turns leaves the
features' own noise, the same at every gap; a camera that moves leaves a
parallax that grows with the gap. The fallback is refused when the largest of
the per-gap medians exceeds ``estimate.rotation_max_parallax`` of the longer
image side, the same 0.5% the residual-flow self-check trusts cameras to.
"""

from dataclasses import dataclass

import cv2
import numpy as np

from pastel_core.errors import StageError
from pastel_core.geometry.camera import intrinsics_matrix

DEFAULT_FOCAL_FACTOR = 1.2  # COLMAP ImageReaderOptions.default_focal_length_factor


#: Frame gaps the parallax is measured over, and the pairs sampled at each.
PARALLAX_GAPS = (1, 2, 4, 8)
PARALLAX_PAIRS_PER_GAP = 24
MIN_MATCHES = 16  # epipolar-consistent SIFT matches a pair needs to be measured
MIN_PAIRS = 3  # measured pairs a gap needs for its median to count


@dataclass(frozen=True)
class Parallax:
    """A clip's parallax: per frame gap, the median over its measured pairs (fraction of the longer side)."""

    by_gap: dict[int, float]  # only the gaps where at least MIN_PAIRS pairs were measured
    pairs: dict[int, int]  # gap -> pairs measured (of those sampled)

    @property
    def largest(self) -> tuple[int, float] | None:
        """(gap, parallax) of the largest per-gap median, None when no pair could be measured."""
        return max(self.by_gap.items(), key=lambda item: item[1]) if self.by_gap else None

    def describe(self) -> str:
        """E.g. "0.21% at 1, 0.27% at 2 frames apart", or "not measured"."""
        parts = ", ".join(f"{100 * v:.2f}% at {g}" for g, v in self.by_gap.items())
        return f"{parts} frames apart" if parts else "not measured"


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


def sift_features(rgb: np.ndarray) -> list[tuple]:
    """SIFT keypoints and descriptors of every frame ``rgb [N, H, W, 3]`` (OpenCV's, up to 4000 a frame)."""
    sift = cv2.SIFT_create(nfeatures=4000)
    return [sift.detectAndCompute(cv2.cvtColor(np.ascontiguousarray(f), cv2.COLOR_RGB2GRAY), None) for f in rgb]


def _matches(matcher, features_a, features_b) -> tuple[np.ndarray, np.ndarray]:
    (kp_a, des_a), (kp_b, des_b) = features_a, features_b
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


def clip_parallax(features: list[tuple], side_px: int) -> Parallax:
    """The parallax of a clip from its frames' ``sift_features``: for each of ``PARALLAX_GAPS``, up to
    ``PARALLAX_PAIRS_PER_GAP`` pairs that far apart, spread over the clip. A pair counts when at least
    ``MIN_MATCHES`` of its SIFT matches pass the epipolar test; its parallax is their median residual to their
    least-median homography, over ``side_px``. A gap counts when at least ``MIN_PAIRS`` of its pairs do.

    Dense flow, which stands in for SIFT where the rotations are chained, is not used here: its smoothing
    and its errors at motion boundaries are a parallax of their own (0.34 to 0.71% of the side per gap on
    the cockatoo clip at 160x90, where SIFT measures no pair; SIFT gives 0.21 to 0.27% at 480x270)."""
    matcher = cv2.BFMatcher(cv2.NORM_L2)
    by_gap, pairs = {}, {}
    for gap in PARALLAX_GAPS:
        starts = np.arange(len(features) - gap)
        if len(starts) > PARALLAX_PAIRS_PER_GAP:
            starts = starts[np.linspace(0, len(starts) - 1, PARALLAX_PAIRS_PER_GAP).round().astype(int)]
        measured = []
        for i in starts.tolist():
            a, b = _matches(matcher, features[i], features[i + gap])
            if len(a) < MIN_MATCHES:
                continue
            F, epipolar = cv2.findFundamentalMat(a, b, cv2.FM_RANSAC, 1.0, 0.999)
            keep = np.zeros(len(a), bool) if F is None else epipolar.ravel().astype(bool)
            if keep.sum() < MIN_MATCHES:
                continue
            H, _ = cv2.findHomography(a[keep], b[keep], cv2.LMEDS)  # the homography of least median residual
            if H is not None:
                residual = np.linalg.norm(cv2.perspectiveTransform(a[keep][None], H)[0] - b[keep], axis=1)
                measured.append(float(np.median(residual)) / side_px)
        pairs[gap] = len(measured)
        if len(measured) >= MIN_PAIRS:
            by_gap[gap] = float(np.median(measured))
    return Parallax(by_gap, pairs)


def rotation_only_poses(rgb: np.ndarray, known_K: np.ndarray | None, name: str = "scene",
                        min_matches: int = 12, max_held_fraction: float = 0.5,
                        features: list[tuple] | None = None) -> RotationResult:
    """Rotations chained from consecutive homographies of frames ``rgb [N, H, W, 3]`` (their
    ``sift_features`` when already computed).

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
    features = sift_features(rgb) if features is None else features
    matcher = cv2.BFMatcher(cv2.NORM_L2)
    rotations = [np.eye(3)]
    fractions = []
    for i in range(count - 1):
        a, b = _matches(matcher, features[i], features[i + 1])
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
