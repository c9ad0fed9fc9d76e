"""Keyframes by parallax and PnP between them (estimate/keyframes.py), on analytic correspondences."""

import numpy as np
import pycolmap
import pytest

from pastel_core.estimate.keyframes import FrameFeatures, parallax_px, register_by_pnp, select_keyframes

F, W, H = 400.0, 480, 360


def _look(yaw: float, centre) -> np.ndarray:
    """cam_from_world [3, 4] of a camera at ``centre`` turned by ``yaw`` radians about the vertical axis."""
    c, s = np.cos(yaw), np.sin(yaw)
    R = np.array([[c, 0, -s], [0, 1, 0], [s, 0, c]])
    return np.hstack([R, -R @ np.asarray(centre, float)[:, None]])


def _project(points: np.ndarray, pose: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    cam = points @ pose[:, :3].T + pose[:, 3]
    uv = F * cam[:, :2] / cam[:, 2:] + [W / 2, H / 2]
    ok = (cam[:, 2] > 0.1) & (uv[:, 0] >= 0) & (uv[:, 0] < W) & (uv[:, 1] >= 0) & (uv[:, 1] < H)
    return uv, ok


class _Geometry:
    def __init__(self, matches):
        self.inlier_matches = matches


class FakeDatabase:
    """What pycolmap's Database answers for a clip whose keypoint i of every frame is scene point i."""

    def __init__(self, points: np.ndarray, poses: list[np.ndarray], noise_px: float = 0.0, seed: int = 0):
        rng = np.random.default_rng(seed)
        projected = [_project(points, pose) for pose in poses]
        self.keypoints = [uv + rng.normal(0, noise_px, uv.shape) for uv, _ in projected]
        self.visible = [ok for _, ok in projected]

    def read_all_images(self):
        return [type("Image", (), {"name": f"{i:05d}.png", "image_id": i + 1}) for i in range(len(self.keypoints))]

    def read_keypoints(self, image_id: int) -> np.ndarray:
        return self.keypoints[image_id - 1].astype(np.float32)

    def exists_two_view_geometry(self, a: int, b: int) -> bool:
        return abs(a - b) <= 8

    def read_two_view_geometry(self, a: int, b: int) -> _Geometry:
        both = np.flatnonzero(self.visible[a - 1] & self.visible[b - 1])
        return _Geometry(np.stack([both, both], axis=1))


def _scene(seed: int = 0, count: int = 3000) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return np.stack([rng.uniform(-4, 4, count), rng.uniform(-3, 3, count), rng.uniform(3, 9, count)], axis=1)


def _features(database: FakeDatabase, count: int) -> FrameFeatures:
    return FrameFeatures.read(database, [f"{i:05d}.png" for i in range(count)])


def test_a_camera_that_only_turns_has_no_parallax():
    points = _scene()
    db = FakeDatabase(points, [_look(0.0, [0, 0, 0]), _look(0.1, [0, 0, 0])])
    matches, moved = parallax_px(_features(db, 2), db, 0, 1)
    assert matches > 1000 and moved < 1e-3


def test_parallax_grows_with_the_baseline():
    points = _scene()
    baselines = (0.02, 0.04, 0.08)
    db = FakeDatabase(points, [_look(0.0, [0, 0, 0])] + [_look(0.0, [b, 0, 0]) for b in baselines])
    features = _features(db, 4)
    moved = [parallax_px(features, db, 0, j)[1] for j in (1, 2, 3)]
    # sideways by b: a point at depth z moves by F b / z, and the best homography removes the move of some
    # depth between 3 and 9 m, so what is left is between 0 and F b (1/3 - 1/9) and doubles with b
    assert 0 < moved[0] < F * baselines[0] * (1 / 3 - 1 / 9)
    assert moved[1] == pytest.approx(2 * moved[0], rel=0.15) and moved[2] == pytest.approx(4 * moved[0], rel=0.15)


def test_keyframes_follow_the_parallax():
    points = _scene()
    count = 30
    turning = FakeDatabase(points, [_look(0.01 * i, [0, 0, 0]) for i in range(count)], noise_px=0.3)
    keys = select_keyframes(_features(turning, count), turning, count, W, 0.01, 8, 100)
    assert keys == [0, 8, 16, 24, 29]  # no parallax: every 8th frame (the matching's overlap) and the last

    sliding = FakeDatabase(points, [_look(0.0, [0.15 * i, 0, 0]) for i in range(count)], noise_px=0.3)
    features = _features(sliding, count)
    keys = select_keyframes(features, sliding, count, W, 0.01, 8, 100)
    assert keys[0] == 0 and keys[-1] == count - 1 and 8 < len(keys) < count
    for a, b in zip(keys[:-2], keys[1:-1], strict=True):  # each gap is the first frame past 1% of the side
        assert parallax_px(features, sliding, a, b)[1] >= 0.01 * W
        assert b - 1 == a or parallax_px(features, sliding, a, b - 1)[1] < 0.01 * W


class FewerMatchesApart(FakeDatabase):
    """Frames ``d`` apart share ``200 - 30 d`` verified matches."""

    def read_two_view_geometry(self, a: int, b: int) -> _Geometry:
        both = super().read_two_view_geometry(a, b).inlier_matches
        return _Geometry(both[:max(0, 200 - 30 * abs(a - b))])


def test_a_keyframe_before_the_matches_run_out():
    count = 12
    db = FewerMatchesApart(_scene(), [_look(0.01 * i, [0, 0, 0]) for i in range(count)])
    # 3 apart share 110 matches, 4 apart 80: the last frame with 100 becomes the keyframe
    assert select_keyframes(_features(db, count), db, count, W, 0.01, 8, 100) == [0, 3, 6, 9, 11]


class FakeReconstruction:
    """A model that holds ``mapped`` frames of the clip and every scene point they see, with pycolmap's
    camera."""

    def __init__(self, points: np.ndarray, database: FakeDatabase, mapped: list[int]):
        self.points3D = {i: type("Point3D", (), {"xyz": p}) for i, p in enumerate(points)}
        self.images = {}
        for i in mapped:
            ids = np.where(database.visible[i], np.arange(len(points)), -1)
            self.images[i] = type("Image", (), {"name": f"{i:05d}.png", "has_pose": True,
                                                "points2D": [_Point2D(int(k)) for k in ids]})
        self.cameras = {1: pycolmap.Camera(model="SIMPLE_PINHOLE", width=W, height=H, params=[F, W / 2, H / 2])}


class _Point2D:
    def __init__(self, point_id):
        self.point3D_id = point_id

    def has_point3D(self):
        return self.point3D_id >= 0


def test_frames_between_keyframes_get_their_true_poses_despite_outliers():
    points = _scene()
    count = 9
    poses = [_look(0.02 * i, [0.05 * i, 0, 0]) for i in range(count)]
    db = FakeDatabase(points, poses, noise_px=0.2)
    rng = np.random.default_rng(3)
    for i in (1, 2, 3, 5, 6, 7):  # a fifth of each in-between frame's matches land anywhere
        wrong = rng.random(len(points)) < 0.2
        db.keypoints[i][wrong] = rng.uniform([0, 0], [W, H], (wrong.sum(), 2))
    names = [f"{i:05d}.png" for i in range(count)]
    rec = FakeReconstruction(points, db, [0, 4, 8])
    found = register_by_pnp(pycolmap, rec, _features(db, count), db, names, 8, 30, 0.25, seed=7)
    assert sorted(found) == [1, 2, 3, 5, 6, 7]
    for i, frame in found.items():
        R, t = frame.cam_from_world[:, :3], frame.cam_from_world[:, 3]
        centre, true_centre = -R.T @ t, -poses[i][:, :3].T @ poses[i][:, 3]
        assert np.linalg.norm(centre - true_centre) < 2e-3  # 0.2 px noise over 3-9 m
        assert np.degrees(np.arccos(np.clip((np.trace(R @ poses[i][:, :3].T) - 1) / 2, -1, 1))) < 0.02
        seen = db.visible[i].sum()
        assert 0.7 * seen < len(frame.uv) < 0.9 * seen  # the outliers are dropped, the rest kept
        z = (frame.xyz @ R.T + t)[:, 2]
        assert (z > 0).all()
    again = register_by_pnp(pycolmap, rec, _features(db, count), db, names, 8, 30, 0.25, seed=7)
    assert all(np.array_equal(again[i].cam_from_world, found[i].cam_from_world) for i in found)


def test_a_frame_without_enough_model_points_stays_unregistered():
    points = _scene()
    db = FakeDatabase(points, [_look(0.0, [0.05 * i, 0, 0]) for i in range(3)])
    db.visible[1][np.flatnonzero(db.visible[1])[20:]] = False  # 20 points: under the 30 inliers needed
    rec = FakeReconstruction(points, db, [0, 2])
    names = [f"{i:05d}.png" for i in range(3)]
    assert register_by_pnp(pycolmap, rec, _features(db, 3), db, names, 8, 30, 0.25, seed=0) == {}
