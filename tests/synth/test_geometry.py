"""Geometry of a generated scene, read back through the reader's DyCheck
converters: rotations, the principal-point convention, z-depth, multi-view
consistency of static pixels and the motion of the dynamic objects."""

import numpy as np
import pytest
import torch

from pastel_core.fileio import dycheck_layout as layout
from pastel_core.geometry.camera import backproject_depth, project
from pastel_core.geometry.se3 import transform_points
from pastel_core.synth import SynthPreset, presets
from tests.synth.scene_files import (
    load_camera,
    load_depth,
    load_json,
    load_mask,
    load_rgb,
    split_names,
)

TINY = presets[SynthPreset.TINY]


def _all_items(root):
    return [n for s in ("train", "val", "beyond") for n in split_names(root, s)]


def test_orientation_is_a_rotation(synth_tiny):
    for item in _all_items(synth_tiny):
        rot = np.array(load_json(layout.camera_path(synth_tiny, item))["orientation"])
        assert rot.shape == (3, 3)
        np.testing.assert_allclose(rot @ rot.T, np.eye(3), atol=1e-9)
        assert np.linalg.det(rot) == pytest.approx(1.0, abs=1e-9)


def test_camera_json_fields(synth_tiny):
    synth = load_json(layout.synth_json_path(synth_tiny))
    K = np.array(synth["intrinsics_pastel"])
    for item in _all_items(synth_tiny):
        cam = load_json(layout.camera_path(synth_tiny, item))
        assert set(cam) == {
            "orientation",
            "position",
            "focal_length",
            "principal_point",
            "skew",
            "pixel_aspect_ratio",
            "radial_distortion",
            "tangential_distortion",
            "image_size",
        }
        # DyCheck's corner-origin principal point is pastel's pixel-centre one plus half a pixel.
        assert cam["principal_point"] == pytest.approx([K[0, 2] + 0.5, K[1, 2] + 0.5], abs=1e-12)
        assert cam["focal_length"] == pytest.approx(K[0, 0])
        assert 0.9 * TINY.width_px <= cam["focal_length"] <= 1.0 * TINY.width_px
        assert abs(cam["principal_point"][0] - TINY.width_px / 2) < 0.05 * TINY.width_px
        assert cam["image_size"] == [TINY.width_px, TINY.height_px]
        assert (cam["skew"], cam["pixel_aspect_ratio"]) == (0.0, 1.0)
        assert cam["radial_distortion"] == [0.0, 0.0, 0.0] and cam["tangential_distortion"] == [
            0.0,
            0.0,
        ]


def test_val_cameras_are_static_and_off_the_arc(synth_tiny):
    val = load_json(layout.split_path(synth_tiny, "val"))
    for cam_id in (1, 2):
        names = [n for n, c in zip(val["frame_names"], val["camera_ids"], strict=True) if c == cam_id]
        cams = [load_json(layout.camera_path(synth_tiny, n)) for n in names]
        assert all(c == cams[0] for c in cams)
    train_pos = np.array(
        [load_json(layout.camera_path(synth_tiny, n))["position"] for n in split_names(synth_tiny, "train")]
    )
    for name in (val["frame_names"][0], val["frame_names"][-1]):
        position = np.array(load_json(layout.camera_path(synth_tiny, name))["position"])
        assert np.linalg.norm(train_pos - position, axis=-1).min() > 0.5  # metres off the path


def test_floor_points_lie_on_the_floor(synth_tiny):
    """Back-projected floor pixels have y = 0: fails if depth were ray length
    or the principal point were off by the 0.5 px convention."""
    for item in split_names(synth_tiny, "train")[::3]:
        cam_from_world, K, _ = load_camera(synth_tiny, item)
        depth = torch.from_numpy(load_depth(synth_tiny, 1, item)[..., 0]).double()
        points = backproject_depth(depth, K, torch.linalg.inv(cam_from_world)).reshape(-1, 3)
        floor = points[:, 1].abs() < 0.05  # the floor, plus bits of walls and objects touching it
        assert floor.float().mean() > 0.2
        assert (points[floor, 1].abs() < 1e-3).double().mean() > 0.9
        room = np.array(TINY.room_size_m)
        assert (points[:, 1] > -1e-3).all() and (points[:, 1] < room[1] + 1e-3).all()


def _reproject(root, item_a, item_b):
    """Static pixels of ``a`` moved into ``b``: (rgb_a, rgb_b at nearest pixel,
    z predicted in b, depth_b at nearest pixel)."""
    cam_a, K, (width, height) = load_camera(root, item_a)
    cam_b, _, _ = load_camera(root, item_b)
    depth_a = torch.from_numpy(load_depth(root, 1, item_a)[..., 0]).double()
    points = backproject_depth(depth_a, K, torch.linalg.inv(cam_a)).reshape(-1, 3)
    uv, z = project(transform_points(cam_b, points), K)
    col, row = torch.floor(uv[:, 0] + 0.5), torch.floor(uv[:, 1] + 0.5)
    inside = (col >= 0) & (col < width) & (row >= 0) & (row < height)
    col, row = col.clamp(0, width - 1).long().numpy(), row.clamp(0, height - 1).long().numpy()
    static_a = load_mask(root, 1, item_a).reshape(-1) == 0
    static_b = load_mask(root, 1, item_b)[row, col] == 0
    keep = inside.numpy() & static_a & static_b
    rgb_a = load_rgb(root, 1, item_a)[..., :3].reshape(-1, 3).astype(np.float64)
    rgb_b = load_rgb(root, 1, item_b)[..., :3][row, col].astype(np.float64)
    depth_b = load_depth(root, 1, item_b)[..., 0][row, col]
    return rgb_a[keep], rgb_b[keep], z.numpy()[keep], depth_b[keep]


@pytest.mark.parametrize("pair", [(0, 3), (2, 9), (0, 11)])
def test_static_pixels_are_multiview_consistent(synth_tiny, pair):
    train = split_names(synth_tiny, "train")
    rgb_a, rgb_b, z_pred, depth_b = _reproject(synth_tiny, train[pair[0]], train[pair[1]])
    assert len(z_pred) > 0.4 * TINY.width_px * TINY.height_px
    depth_ok = np.abs(z_pred - depth_b) <= 0.03 * depth_b
    assert depth_ok.mean() > 0.85  # the rest: occlusions and depth edges
    colour_err = np.abs(rgb_a - rgb_b).mean(-1)[depth_ok]
    assert np.median(colour_err) < 12.0  # 8-bit levels; nearest-pixel lookup of a textured image
    assert (colour_err < 30.0).mean() > 0.8


def test_wrong_pose_breaks_consistency(synth_tiny):
    """The consistency check above can fail: projected with the wrong pose
    (a val camera's instead of frame 6's), depths mostly disagree."""
    train, val = split_names(synth_tiny, "train"), split_names(synth_tiny, "val")
    cam_val, _, _ = load_camera(synth_tiny, val[0])
    cam_a, K, (width, height) = load_camera(synth_tiny, train[0])
    depth_a = torch.from_numpy(load_depth(synth_tiny, 1, train[0])[..., 0]).double()
    points = backproject_depth(depth_a, K, torch.linalg.inv(cam_a)).reshape(-1, 3)
    uv, z = project(transform_points(cam_val, points), K)
    col = torch.floor(uv[:, 0] + 0.5).clamp(0, width - 1).long()
    row = torch.floor(uv[:, 1] + 0.5).clamp(0, height - 1).long()
    depth_b = torch.from_numpy(load_depth(synth_tiny, 1, train[6])[..., 0])[row, col].double()
    assert ((z - depth_b).abs() <= 0.03 * depth_b).double().mean() < 0.6


def test_dynamic_objects_move(synth_tiny):
    train = split_names(synth_tiny, "train")
    masks = np.stack([load_mask(synth_tiny, 1, n) > 0 for n in train])
    assert (masks.reshape(len(train), -1).sum(-1) > 0).mean() > 0.8  # seen in most frames
    first, last = masks[0], masks[-1]
    union = (first | last).sum()
    assert union > 0 and (first & last).sum() / union < 0.8  # it moved
    rows, cols = np.nonzero(masks.any(0))
    assert cols.max() - cols.min() > 4 or rows.max() - rows.min() > 4
    # Moving pixels break the static-world consistency: reprojecting them with depth fails.
    cam_a, K, (width, height) = load_camera(synth_tiny, train[0])
    cam_b, _, _ = load_camera(synth_tiny, train[-1])
    depth_a = torch.from_numpy(load_depth(synth_tiny, 1, train[0])[..., 0]).double()
    points = backproject_depth(depth_a, K, torch.linalg.inv(cam_a)).reshape(-1, 3)[torch.from_numpy(first.reshape(-1))]
    uv, z = project(transform_points(cam_b, points), K)
    col = torch.floor(uv[:, 0] + 0.5).clamp(0, width - 1).long()
    row = torch.floor(uv[:, 1] + 0.5).clamp(0, height - 1).long()
    depth_b = torch.from_numpy(load_depth(synth_tiny, 1, train[-1])[..., 0])[row, col].double()
    assert ((z - depth_b).abs() <= 0.01 * depth_b).double().mean() < 0.5


def test_2x_depth_is_block_mean_where_valid(synth_tiny):
    for item in split_names(synth_tiny, "train"):
        full = load_depth(synth_tiny, 1, item)[..., 0].astype(np.float64)
        half = load_depth(synth_tiny, 2, item)[..., 0]
        blocks = (
            full.reshape(TINY.height_px // 2, 2, TINY.width_px // 2, 2)
            .transpose(0, 2, 1, 3)
            .reshape(TINY.height_px // 2, TINY.width_px // 2, 4)
        )
        valid = half > 0
        np.testing.assert_allclose(half[valid], blocks.mean(-1)[valid], rtol=1e-6)
        # Zeroed blocks straddle surfaces (object edges): their depth spread is larger.
        ratio = blocks.max(-1) / blocks.min(-1)
        assert np.median(ratio[~valid]) > 2 * np.median(ratio[valid]) - 1
        assert valid.mean() > 0.8


def test_2x_rgb_and_mask_follow_1x(synth_tiny):
    import cv2

    for item in split_names(synth_tiny, "train")[:3] + split_names(synth_tiny, "val")[:2]:
        full, half = load_rgb(synth_tiny, 1, item), load_rgb(synth_tiny, 2, item)
        expected = cv2.resize(full, (TINY.width_px // 2, TINY.height_px // 2), interpolation=cv2.INTER_AREA)
        np.testing.assert_array_equal(half, expected)
        mask_full, mask_half = (
            load_mask(synth_tiny, 1, item) > 0,
            load_mask(synth_tiny, 2, item) > 0,
        )
        any_block = mask_full.reshape(TINY.height_px // 2, 2, TINY.width_px // 2, 2).any(axis=(1, 3))
        np.testing.assert_array_equal(mask_half, any_block)
