"""The prior interface and the two offline backends."""

import math

import numpy as np
import pytest
import torch
from jaxtyping import TypeCheckError

from pastel_core.geometry.camera import intrinsics_matrix
from pastel_core.geometry.equirect import pixel_center_directions
from pastel_core.geometry.se3 import look_at
from pastel_core.prior.base import PanoramaLookup, PriorInputs, ViewGeometry, make_prior
from pastel_core.prior.panorama import ray_lookup
from tests.helpers.production import error_without_type_hooks

H, W = 12, 16


def _video(num=3, seed=0):
    rng = np.random.default_rng(seed)
    frames = rng.uniform(0, 1, (num, H, W, 3)).astype(np.float32)
    valid = np.ones((num, H, W), bool)
    valid[:, 4:8, 5:10] = False
    return np.where(valid[..., None], frames, -1.0).astype(np.float32), valid


def _sources(warped):
    """Stand-in source frames: the warped video's valid colours, as uint8."""
    return np.round(warped.clip(0) * 255).astype(np.uint8)


def test_inputs_follow_the_papers_storage():
    warped, valid = _video()
    with pytest.raises(ValueError, match="-1"):
        PriorInputs(np.where(valid[..., None], warped, 0.0), valid, _sources(warped))
    with pytest.raises(TypeCheckError):  # the annotations reject it too (the suite checks them at run time)
        PriorInputs(warped, valid[:, :-1], _sources(warped))
    with pytest.raises(TypeCheckError):
        PriorInputs(warped, valid, _sources(warped)[:1])
    error = error_without_type_hooks("""
        import numpy as np
        from pastel_core.prior.base import PriorInputs
        warped = np.zeros((3, 12, 16, 3), np.float32)
        PriorInputs(warped, np.ones((3, 12, 15), bool), np.zeros((3, 12, 16, 3), np.uint8))
    """)  # what a user gets
    assert error["type"] == "ValueError" and "expected [T, H, W, 3] and [T, H, W]" in error["message"], error
    error = error_without_type_hooks("""
        import numpy as np
        from pastel_core.prior.base import PriorInputs
        PriorInputs(np.zeros((3, 12, 16, 3), np.float32), np.ones((3, 12, 16), bool), np.zeros((1, 12, 16, 3)))
    """)
    assert error["type"] == "ValueError" and "the input frame of each warped frame" in error["message"], error
    with pytest.raises(ValueError, match="unknown prior backend 'nope'"):
        make_prior("nope")


def test_inpaint_fills_only_the_holes_and_keeps_them_consistent_in_time():
    warped, valid = _video()
    warped[:] = np.where(valid[..., None], 0.25, -1.0)  # a flat frame: the fill must be flat too
    out = make_prior("inpaint").fill(PriorInputs(warped, valid, _sources(warped)))
    assert out.shape == warped.shape and out.dtype == np.float32
    np.testing.assert_array_equal(out[valid], warped[valid])
    np.testing.assert_allclose(out[~valid], 0.25, atol=1 / 255)
    noisy, valid = _video(seed=1)
    smooth = make_prior("inpaint", temporal_weight=0.9).fill(PriorInputs(noisy, valid, _sources(noisy)))
    rough = make_prior("inpaint", temporal_weight=0.0).fill(PriorInputs(noisy, valid, _sources(noisy)))
    change = lambda v: np.abs(np.diff(v, axis=0))[:, ~valid[0]].mean()  # noqa: E731
    assert change(smooth) < change(rough)


def _direction_panorama(width=64, height=32, radius=2.0) -> PanoramaLookup:
    """A sphere of radius 2 around the origin whose colour encodes the panorama pixel."""
    rows, cols = np.mgrid[0:height, 0:width]
    rgb = np.stack([cols * 4, rows * 8, np.full_like(rows, 9)], -1).astype(np.uint8)
    return PanoramaLookup(rgb, np.full((height, width), radius, np.float32), np.eye(4), radius)


def test_ray_lookup_finds_the_sphere_from_inside():
    pano = _direction_panorama()
    dirs = pixel_center_directions(64, 32).reshape(-1, 3).numpy()
    colour, found = ray_lookup(pano, np.zeros_like(dirs), dirs, iterations=2)  # from the centre: its own pixel
    assert found.all()
    np.testing.assert_array_equal(colour, pano.rgb.reshape(-1, 3))
    origin = np.array([[0.5, 0.3, -0.2]])  # off-centre: the ray meets the sphere at o + s d, |o + s d| = 2
    d = np.array([[0.6, 0.8, 0.0]])
    colour, found = ray_lookup(pano, origin, d, iterations=3)
    s = -(origin @ d.T) + np.sqrt((origin @ d.T) ** 2 - (origin**2).sum() + 4.0)
    hit = origin + s * d
    theta, phi = math.atan2(hit[0, 1], hit[0, 0]), math.atan2(hit[0, 2], math.hypot(hit[0, 0], hit[0, 1]))
    col, row = int((theta / (2 * math.pi) + 0.5) * 64), int((0.5 - phi / math.pi) * 32)
    assert found[0] and tuple(colour[0]) == (col * 4, row * 8, 9)


def test_panorama_prior_fills_holes_from_the_panorama():
    pano = _direction_panorama()
    K = intrinsics_matrix(10.0, 10.0, (W - 1) / 2, (H - 1) / 2).numpy()
    cam = look_at(torch.zeros(1, 3, dtype=torch.float64), torch.tensor([[1.0, 0.0, 0.0]], dtype=torch.float64),
                  torch.tensor([[0.0, 0.0, 1.0]], dtype=torch.float64)).numpy()
    warped, valid = _video(num=1)
    geometry = ViewGeometry(cam, K[None], pano)
    out = make_prior("panorama").fill(PriorInputs(warped, valid, _sources(warped), None, geometry))
    np.testing.assert_array_equal(out[valid], warped[valid])
    ys, xs = np.nonzero(~valid[0])
    rays = (np.linalg.inv(K) @ np.stack([xs, ys, np.ones_like(xs)]).astype(float)).T @ cam[0, :3, :3]
    expected, _ = ray_lookup(pano, np.zeros_like(rays), rays / np.linalg.norm(rays, axis=1, keepdims=True), 1)
    np.testing.assert_allclose(out[0, ys, xs], expected / 255.0, atol=1e-6)
    with pytest.raises(ValueError, match="needs the views"):
        make_prior("panorama").fill(PriorInputs(warped, valid, _sources(warped)))
