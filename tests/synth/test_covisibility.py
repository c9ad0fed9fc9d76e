"""Covisibility and unseen masks: the counting rule on a toy setup, a
brute-force cross-check on the tiny scene, and the statistics of the written
val and beyond masks."""

import numpy as np
import pytest
import torch

from pastel_core.fileio import dycheck_layout as layout
from pastel_core.fileio.images import read_png
from pastel_core.geometry.camera import intrinsics_matrix, scale_intrinsics
from pastel_core.geometry.covisibility import count_seen, covisibility_masks, covisible_threshold
from pastel_core.geometry.se3 import make_transform
from pastel_core.synth import SynthPreset, presets
from pastel_core.synth.covisibility import EvalCovisibility
from pastel_core.synth.generate import _draw
from pastel_core.synth.render import CameraRays, SceneShader, ViewRenderer
from tests.synth.scene_files import load_depth, split_names

TINY = presets[SynthPreset.TINY]


def test_threshold_is_dycheck_rule():
    assert covisible_threshold(12) == 5
    assert covisible_threshold(60) == 6
    assert covisible_threshold(200) == 20


def test_count_seen_toy():
    K = intrinsics_matrix(10.0, 10.0, 4.5, 3.5)  # a 10 x 8 image
    depth = torch.full((2, 8, 10), 2.0)  # two frames of a wall at z = 2
    shift = make_transform(torch.eye(3, dtype=torch.float64), torch.tensor([0.0, 0.0, 1.0], dtype=torch.float64))
    cams = torch.stack([torch.eye(4, dtype=torch.float64), shift])  # frame 1 is 1 m behind: z + 1
    depth[1] = 3.0
    depth[1, 5, 6] = 2.5  # an occluder in frame 1 in front of the last point
    points = torch.tensor(
        [
            [0.0, 0.0, 2.0],  # on the wall: (u, v) = (4.5, 3.5), nearest pixel (col 5, row 4)
            [0.0, 0.0, 2.02],  # within 1.5 %
            [0.0, 0.0, 2.2],  # 10 % off the wall: occluded
            [0.0, 0.0, -2.0],  # behind both cameras
            [5.0, 0.0, 2.0],  # outside the image
            [0.5, 0.3, 2.0],  # frame 0: (col 7, row 5); frame 1: (col 6, row 5), occluded
        ]
    )
    assert count_seen(points, cams, K, depth, rel_tol=0.015).tolist() == [2, 2, 0, 0, 0, 1]
    depth[1, 4, 5] = 0.0  # invalid depth never sees anything
    assert count_seen(points, cams, K, depth, rel_tol=0.015).tolist() == [1, 1, 0, 0, 0, 1]
    assert count_seen(points, cams, K, depth, rel_tol=0.015, chunk_elems=1).tolist() == [
        1,
        1,
        0,
        0,
        0,
        1,
    ]
    assert count_seen(points[:0], cams, K, depth, rel_tol=0.015).shape == (0,)


def test_masks_from_counts():
    counts = torch.tensor([[0, 5, 6, 12]])
    covisible, unseen = covisibility_masks(counts, num_train=12)
    assert covisible.tolist() == [[False, False, True, True]]
    assert unseen.tolist() == [[True, False, False, False]]


def _brute_force_counts(shader, rig, train_depth_m, cam_from_world, t, rel_tol):
    """Per-pixel, per-frame loop in float64 numpy."""
    K_eval = scale_intrinsics(rig.K, 2)
    width, height = TINY.width_px // 2, TINY.height_px // 2
    view = ViewRenderer(
        shader,
        cam_from_world,
        CameraRays(K_eval, width, height, 1),
        octaves=1,
        chunk_rays=1 << 16,
        colour=False,
    ).render(t)
    index = view.object_index.reshape(-1).numpy()
    points = view.points_in_object.reshape(-1, 3).double().numpy()
    num_train = rig.train_cam_from_world.shape[0]
    world_from_object = shader.scene.world_from_object(torch.arange(num_train)).numpy()  # [S, K, 4, 4]
    K = rig.K.numpy()
    counts = np.zeros(len(index), dtype=np.int64)
    for s in range(num_train):
        pose = world_from_object[s, index]  # [N, 4, 4]
        world = np.einsum("nij,nj->ni", pose[:, :3, :3], points) + pose[:, :3, 3]
        cam = rig.train_cam_from_world[s].numpy()
        in_cam = world @ cam[:3, :3].T + cam[:3, 3]
        z = in_cam[:, 2]
        with np.errstate(divide="ignore", invalid="ignore"):
            u = K[0, 0] * in_cam[:, 0] / z + K[0, 2]
            v = K[1, 1] * in_cam[:, 1] / z + K[1, 2]
        col, row = np.floor(u + 0.5), np.floor(v + 0.5)
        inside = (z > 0) & (col >= 0) & (col < TINY.width_px) & (row >= 0) & (row < TINY.height_px)
        d = np.zeros_like(z)
        d[inside] = train_depth_m[s].numpy()[row[inside].astype(int), col[inside].astype(int)]
        counts += inside & (d > 0) & (np.abs(z - d) <= rel_tol * d)
    return counts.reshape(height, width), view.moving.numpy()


@pytest.fixture(scope="module")
def tiny_state(synth_tiny):
    scene, rig = _draw(TINY, 0)
    shader = SceneShader(scene)
    train_depth = torch.stack(
        [torch.from_numpy(load_depth(synth_tiny, 1, n)[..., 0]) for n in split_names(synth_tiny, "train")]
    )
    return shader, rig, train_depth


@pytest.mark.parametrize("camera", ["val1", "val2", "beyond"])
def test_counts_match_brute_force_and_files(synth_tiny, tiny_state, camera):
    shader, rig, train_depth = tiny_state
    cam_from_world = {
        "val1": rig.val_cam_from_world[0],
        "val2": rig.val_cam_from_world[1],
        "beyond": rig.beyond_cam_from_world[0],
    }[camera]
    cam_id, split = {"val1": (1, "val"), "val2": (2, "val"), "beyond": (3, "beyond")}[camera]
    times = rig.val_time_ids.tolist() if split == "val" else rig.beyond_time_ids.tolist()
    covis = EvalCovisibility(
        shader,
        cam_from_world,
        scale_intrinsics(rig.K, 2),
        TINY.width_px // 2,
        TINY.height_px // 2,
        rig.train_cam_from_world,
        rig.K,
        train_depth,
        rel_tol=TINY.covisible_rel_tol,
        chunk_rays=1 << 16,
    )
    for t in (times[0], times[-1]):  # the second call reuses the cached static counts
        counts = covis.counts(t)
        brute, moving = _brute_force_counts(shader, rig, train_depth, cam_from_world, t, TINY.covisible_rel_tol)
        assert (counts.numpy() != brute).mean() < 0.005  # float32 vs float64 at the tolerance edge
        covisible, unseen = covisibility_masks(counts, rig.train_cam_from_world.shape[0])
        item = layout.item_id(cam_id, t)
        np.testing.assert_array_equal(
            read_png(layout.covisible_path(synth_tiny, 2, split, item)) > 0, covisible.numpy()
        )
        np.testing.assert_array_equal(read_png(layout.unseen_path(synth_tiny, 2, split, item)) > 0, unseen.numpy())


def _fractions(root, split):
    covisible = np.stack([read_png(layout.covisible_path(root, 2, split, n)) > 0 for n in split_names(root, split)])
    unseen = np.stack([read_png(layout.unseen_path(root, 2, split, n)) > 0 for n in split_names(root, split)])
    return covisible, unseen


@pytest.mark.parametrize("fixture", ["synth_tiny", "synth_tiny_seed1"])
def test_val_mostly_covisible_beyond_mostly_unseen(request, fixture):
    root = request.getfixturevalue(fixture)
    covisible, unseen = _fractions(root, "val")
    assert covisible.mean() > 0.5
    assert not (covisible & unseen).any()
    assert unseen.mean() < 0.35
    val_unseen = unseen.mean()
    covisible, unseen = _fractions(root, "beyond")
    assert not (covisible & unseen).any()
    per_view = unseen.reshape(len(unseen), -1).mean(-1)
    # Every beyond view looks partly past what the video saw, partly at what it saw.
    assert per_view.min() > 0.15 and per_view.max() < 0.95
    assert per_view.mean() > 2 * val_unseen
