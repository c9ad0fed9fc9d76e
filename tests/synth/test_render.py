"""Ray casting: the static-layer cache and the moving-object pixel box are
pure speed-ups (identical output), and depth is z-depth."""

import pytest
import torch

import pastel_core.synth.render as render
from pastel_core.geometry.camera import ray_directions
from pastel_core.synth import SynthPreset, presets
from pastel_core.synth.generate import _draw
from pastel_core.synth.render import CameraRays, SceneShader, ViewRenderer

TINY = presets[SynthPreset.TINY]


@pytest.fixture(scope="module")
def tiny():
    scene, rig = _draw(TINY, 0)
    return SceneShader(scene), rig


def _renderer(shader, cam_from_world, rig, supersample=2):
    rays = CameraRays(rig.K, TINY.width_px, TINY.height_px, supersample)
    return ViewRenderer(shader, cam_from_world, rays, octaves=TINY.noise_octaves, chunk_rays=1000)


def _equal(a, b):
    return all(
        torch.equal(getattr(a, f), getattr(b, f))
        for f in ("rgb", "depth_m", "object_index", "points_in_object", "moving")
    )


def test_static_cache_and_pixel_box_change_nothing(tiny, monkeypatch):
    shader, rig = tiny
    cam = rig.val_cam_from_world[0]
    cached = _renderer(shader, cam, rig)
    views = [cached.render(t) for t in (0, 5, 11)]
    for t, view in zip((0, 5, 11), views, strict=True):
        assert _equal(view, _renderer(shader, cam, rig).render(t))
    full = lambda shader, cam, K, pose, width, height: (0, width, 0, height)  # noqa: E731
    monkeypatch.setattr(render, "_moving_pixel_box", full)
    for t, view in zip((0, 5, 11), views, strict=True):
        assert _equal(view, _renderer(shader, cam, rig).render(t))


def test_moving_objects_move_and_static_pixels_stay(tiny):
    shader, rig = tiny
    renderer = _renderer(shader, rig.val_cam_from_world[1], rig, supersample=1)  # no edge samples
    a, b = renderer.render(0), renderer.render(11)
    assert a.moving.any() or b.moving.any()
    assert not torch.equal(a.moving, b.moving)
    still = ~a.moving & ~b.moving
    assert torch.equal(a.rgb[still], b.rgb[still]) and torch.equal(a.depth_m[still], b.depth_m[still])


def test_depth_is_z_not_ray_length(tiny):
    shader, rig = tiny
    cam = rig.train_cam_from_world[0]
    view = _renderer(shader, cam, rig, supersample=1).render(0)
    rays_in_cam = ray_directions(rig.K, TINY.height_px, TINY.width_px)  # z = 1
    world_from_cam = torch.linalg.inv(cam)
    points_in_world = (rays_in_cam * view.depth_m[..., None].double()) @ world_from_cam[:3, :3].T + world_from_cam[
        :3, 3
    ]
    low, high = shader.scene.room_bounds_m()
    room = view.object_index == 0
    # Room pixels back-projected with z-depth land exactly on a room face.
    to_face = torch.minimum((points_in_world - low).abs(), (points_in_world - high).abs()).amin(-1)
    assert to_face[room].max() < 1e-4


def test_supersampling_changes_colour_not_geometry(tiny):
    shader, rig = tiny
    cam = rig.train_cam_from_world[3]
    one, two = _renderer(shader, cam, rig, 1).render(3), _renderer(shader, cam, rig, 2).render(3)
    assert torch.equal(one.depth_m, two.depth_m) and torch.equal(one.object_index, two.object_index)
    assert not torch.equal(one.rgb, two.rgb)
    assert (one.rgb - two.rgb).abs().mean() < 0.08
