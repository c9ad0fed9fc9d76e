"""Keyframes for structure from motion, and the frames between them registered by PnP.

Incremental mapping costs bundle adjustments that grow faster than the number of
frames, while a video's neighbouring frames add little geometry: most of them
see the scene from almost where the last one did. So a long clip is mapped from
keyframes only, chosen by parallax, and every other frame is then registered
against the keyframes' model by its 2D-3D correspondences (PnP with LO-RANSAC,
then refined), instead of being interpolated. The features and matches of
every frame are extracted and verified once, before either step, with the
dynamic masks applied: the frames between keyframes are registered from static
features only.

**Parallax.** Between the last keyframe and a later frame it is the median
distance of their verified matches from where the best homography between the
two puts them: zero for a camera that only turns (or a plane), growing with the
camera's translation against the depth. A new keyframe is taken when it
reaches ``keyframe_parallax`` of the longer image side, when the frames are
``keyframe_max_gap`` apart (half the matching's ``overlap`` by default, so
that every frame has verified matches to two keyframes on either side), or at
the last frame still sharing ``keyframe_min_inliers`` matches with the
keyframe.
"""

import logging
from dataclasses import dataclass

import cv2
import numpy as np

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class FrameFeatures:
    """What the database holds for a clip's frames: their image ids and keypoints (COLMAP's pixel convention,
    the top-left corner at 0)."""

    image_ids: list[int]
    keypoints: list[np.ndarray]  # per frame [M, 2] float64

    @classmethod
    def read(cls, database, names: list[str]) -> "FrameFeatures":
        ids = {image.name: image.image_id for image in database.read_all_images()}
        image_ids = [ids[name] for name in names]
        return cls(image_ids, [np.asarray(database.read_keypoints(i), np.float64)[:, :2] for i in image_ids])

    def matches(self, database, a: int, b: int) -> np.ndarray:
        """Verified matches between frames ``a`` and ``b``: ``[K, 2]`` keypoint indices (a's, b's)."""
        ids = self.image_ids
        if not database.exists_two_view_geometry(ids[a], ids[b]):
            return np.zeros((0, 2), np.int64)
        return np.asarray(database.read_two_view_geometry(ids[a], ids[b]).inlier_matches, np.int64).reshape(-1, 2)


def parallax_px(features: FrameFeatures, database, a: int, b: int) -> tuple[int, float]:
    """(verified matches, median distance in pixels of b's matched keypoints from a's mapped by their best
    homography); infinite parallax when fewer than 8 matches are verified or no homography fits."""
    pairs = features.matches(database, a, b)
    if len(pairs) < 8:
        return len(pairs), float("inf")
    pa, pb = features.keypoints[a][pairs[:, 0]], features.keypoints[b][pairs[:, 1]]
    H, _ = cv2.findHomography(pa, pb, cv2.LMEDS)  # the homography of least median residual
    if H is None:
        return len(pairs), float("inf")
    mapped = cv2.perspectiveTransform(pa[None], H)[0]
    return len(pairs), float(np.median(np.linalg.norm(mapped - pb, axis=1)))


def select_keyframes(features: FrameFeatures, database, count: int, side_px: int, parallax: float, max_gap: int,
                     min_inliers: int) -> list[int]:
    """Frame indices to map, in order: the first and the last frame, and a new keyframe whenever the parallax to
    the last one reaches ``parallax`` x ``side_px``, the gap reaches ``max_gap`` frames, or the next frame would
    share fewer than ``min_inliers`` verified matches with it."""
    keys, j = [0], 1
    while j < count:
        last = keys[-1]
        inliers, moved = parallax_px(features, database, last, j)
        if inliers < min_inliers and j - 1 > last:
            keys.append(j - 1)  # the last frame still well matched; j is measured again against it
            continue
        if moved >= parallax * side_px or j - last >= max_gap or inliers < min_inliers:
            keys.append(j)
        j += 1
    if keys[-1] != count - 1:
        keys.append(count - 1)
    return keys


@dataclass(frozen=True)
class PnPFrame:
    cam_from_world: np.ndarray  # [3, 4]
    uv: np.ndarray  # [M, 2] inlier keypoints, COLMAP's pixel convention
    xyz: np.ndarray  # [M, 3] their model points


def register_by_pnp(pycolmap, rec, features: FrameFeatures, database, names: list[str], overlap: int,
                    min_inliers: int, min_inlier_ratio: float, seed: int) -> dict[int, PnPFrame]:
    """Every frame the model ``rec`` does not hold, registered by PnP against it: its verified matches to the
    model's frames within ``overlap`` frames that observe a model point, then LO-RANSAC and a refinement with
    the model's camera fixed. Frames with fewer than ``min_inliers`` inliers, or under ``min_inlier_ratio`` of
    their correspondences, stay unregistered."""
    posed = {image.name: image for image in rec.images.values() if image.has_pose}
    # each model frame's keypoint -> its model point (-1: none), read once for all the frames that match it
    point_of = {name: np.array([p.point3D_id if p.has_point3D() else -1 for p in image.points2D], np.int64)
                for name, image in posed.items()}
    camera = next(iter(rec.cameras.values()))
    options = pycolmap.AbsolutePoseEstimationOptions()
    options.ransac.random_seed = seed  # COLMAP's default (-1) seeds from the clock
    options.ransac.max_error = 12.0  # the incremental mapper's abs_pose_max_error
    out: dict[int, PnPFrame] = {}
    for j, name in enumerate(names):
        if name in posed:
            continue
        seen: dict[int, int] = {}  # keypoint of frame j -> model point, the first model frame's that has one
        for k in range(max(0, j - overlap), min(len(names), j + overlap + 1)):
            if k == j or names[k] not in posed:
                continue
            pairs = features.matches(database, j, k)
            points = point_of[names[k]][pairs[:, 1]]
            for mine, point in zip(pairs[points >= 0, 0].tolist(), points[points >= 0].tolist(), strict=True):
                seen.setdefault(mine, point)
        if len(seen) < min_inliers:
            continue
        index = np.fromiter(seen, np.int64)
        uv, xyz = features.keypoints[j][index], np.array([rec.points3D[seen[i]].xyz for i in index], np.float64)
        found = pycolmap.estimate_and_refine_absolute_pose(uv, xyz, camera, options)
        if found is None:
            continue
        inliers = np.asarray(found["inlier_mask"], bool)
        if inliers.sum() < min_inliers or inliers.mean() < min_inlier_ratio:
            continue
        out[j] = PnPFrame(np.asarray(found["cam_from_world"].matrix()), uv[inliers], xyz[inliers])
    log.info("pnp: %d of %d frames between keyframes registered", len(out), len(names) - len(posed))
    return out
