"""The fused backend's work list (``fused_bins``): the radix depth order is a
stable argsort; with nothing culled the binning is the reference binning of
``tiles.bin_tiles``; a pair it culls (the tile lies
outside the Gaussian's ellipse at alpha = 1/255) has no pixel of alpha >=
1/255, brute force in float64; culling changes no bit of the images or of
the gradients; the lists do not depend on the number of chunks."""

import math

import numpy as np
import pytest
import torch

from pastel_core.gaussians.rasterize import fused, fused_bins
from pastel_core.gaussians.rasterize.project import covariance, project_gaussians
from pastel_core.gaussians.rasterize.tiles import bin_tiles
from tests.gaussians.test_composite import _cameras, _intrinsics, _scene

TILE, WIDTH, HEIGHT = 8, 52, 37  # not multiples of the tile


@pytest.fixture(scope="module")
def projected():
    """Two cameras' projection of a scene with anisotropic and faint Gaussians, as the fused backend's
    arrays (float32), and the reference binning."""
    means, quats, log_scales, logits, colours = (p.float() for p in _scene(n=300, seed=3))
    log_scales = log_scales + torch.tensor([0.8, -0.6, 0.0])  # elongated ellipses, whose boxes hold empty tiles
    opacities = torch.sigmoid(logits)
    cams = _cameras(torch.float32)
    K = _intrinsics(WIDTH, HEIGHT, torch.float32).expand(len(cams), 3, 3)
    proj = project_gaussians(means, covariance(quats, log_scales.exp()), opacities, cams, K, WIDTH, HEIGHT)
    order = fused_bins.depth_order(proj.depths.detach().numpy(), proj.visible.numpy())
    feat = torch.cat([colours[None].expand(len(cams), -1, -1), proj.depths[..., None],
                      torch.ones(*proj.depths.shape, 1)], -1)
    arrays = {"order": order, "means2d": proj.means2d.detach().numpy(),
              "radii": proj.radii.float().numpy(), "conics": proj.conics.detach().numpy(),
              "log_opacity": np.log(opacities.detach().numpy()), "feat": feat.detach().contiguous().numpy()}
    return arrays, bin_tiles(proj, WIDTH, HEIGHT, TILE)


@pytest.mark.parametrize("dtype", [np.float32, np.float64])
def test_the_depth_order_is_a_stable_argsort_of_the_visible_gaussians(dtype):
    rng = np.random.default_rng(1)
    depths = rng.choice([-2.5, -0.0, 0.0, 0.7, 1e-30, 3.0, 1e30], size=(3, 500)) + rng.integers(0, 3, (3, 500))
    depths[0, :40:2] = -0.0  # equal to 0.0 for a sort
    depths[1] = rng.standard_normal(500) * 1e3  # all distinct, both signs
    visible = rng.random((3, 500)) < 0.8
    visible[2] = False  # a camera that sees nothing
    order = fused_bins.depth_order(depths.astype(dtype), visible)
    for cam in range(3):
        ids = np.flatnonzero(visible[cam])
        expected = ids[np.argsort(depths.astype(dtype)[cam, ids], kind="stable")]
        assert np.array_equal(order[cam, :len(ids)], expected) and (order[cam, len(ids):] == -1).all()


def _bin(arrays, log_opacity=None, chunks=2):
    tiles_x, tiles_y = math.ceil(WIDTH / TILE), math.ceil(HEIGHT / TILE)
    log_opacity = arrays["log_opacity"] if log_opacity is None else log_opacity
    return fused_bins.bin_pairs(arrays["order"], arrays["means2d"], arrays["radii"], arrays["conics"], log_opacity,
                                TILE, tiles_x, tiles_y, WIDTH, HEIGHT, chunks)


def _uncull(arrays):
    return np.full_like(arrays["log_opacity"], np.inf)  # no ellipse ends: the bounding boxes alone


def test_with_nothing_culled_it_is_the_reference_binning(projected):
    arrays, reference = projected
    start, gaussian = _bin(arrays, _uncull(arrays))
    assert np.array_equal(np.repeat(np.arange(len(start) - 1), np.diff(start)), reference.tile.numpy())
    assert np.array_equal(gaussian, reference.gaussian.numpy())


def test_a_culled_pair_has_no_pixel_of_alpha_above_the_threshold(projected):
    arrays, _ = projected
    all_start, all_gaussian = _bin(arrays, _uncull(arrays))
    start, gaussian = _bin(arrays)
    tiles_x = math.ceil(WIDTH / TILE)
    per_image = tiles_x * math.ceil(HEIGHT / TILE)
    culled = 0
    for t in range(len(start) - 1):
        kept = set(gaussian[start[t]:start[t + 1]].tolist())
        cam, ox, oy = t // per_image, (t % per_image) % tiles_x * TILE, (t % per_image) // tiles_x * TILE
        ys, xs = np.mgrid[oy:oy + TILE, ox:ox + TILE].astype(np.float64)
        for g in all_gaussian[all_start[t]:all_start[t + 1]]:
            if g in kept:
                continue
            culled += 1
            a, b, c = arrays["conics"][cam, g].astype(np.float64)
            dx, dy = xs - arrays["means2d"][cam, g, 0], ys - arrays["means2d"][cam, g, 1]
            log_alpha = arrays["log_opacity"][g] - (0.5 * a * dx * dx + 0.5 * c * dy * dy + b * dx * dy)
            assert log_alpha.max() < math.log(1 / 255)
    assert culled > 0.05 * len(all_gaussian)  # the scene does exercise the culling


def _composite(arrays, start, gaussian):
    """Images and the Gaussians' gradients (of a fixed linear loss) from the fused kernels."""
    num_cams, num = arrays["means2d"].shape[:2]
    tiles_x, tiles_y = math.ceil(WIDTH / TILE), math.ceil(HEIGHT / TILE)
    per_image = tiles_x * tiles_y
    num_tiles, num_feat = num_cams * per_image, arrays["feat"].shape[-1]
    consts = fused.constants(np.dtype(np.float32))
    images = (np.empty((num_cams, HEIGHT, WIDTH, num_feat - 2), np.float32),
              np.empty((num_cams, HEIGHT, WIDTH), np.float32), np.empty((num_cams, HEIGHT, WIDTH), np.float32))
    t_final = np.empty((num_tiles, TILE * TILE), np.float32)
    last = np.empty((num_tiles, TILE * TILE), np.int32)
    common = (arrays["means2d"], arrays["conics"], arrays["log_opacity"], arrays["feat"], start, gaussian, TILE,
              tiles_x, per_image)
    fused.composite_forward(*common, WIDTH, HEIGHT, consts, *images, t_final, last)
    rng = np.random.default_rng(0)
    image_grads = [rng.standard_normal(image.shape).astype(np.float32) for image in images]
    pair_grad = np.zeros((len(gaussian), 5 + num_feat), np.float32)
    fused.composite_backward(*common, consts, t_final, last, *image_grads, images[1], images[2], pair_grad,
                             fused.feature_tuple(num_feat))
    grads = np.zeros((num_cams, num, 5 + num_feat), np.float32)
    fused.scatter_pair_grads(pair_grad, start, gaussian, per_image, grads)
    return images, t_final, grads


def test_culling_changes_no_bit_of_the_images_or_the_gradients(projected):
    arrays, _ = projected
    culled = _composite(arrays, *_bin(arrays))
    boxes = _composite(arrays, *_bin(arrays, _uncull(arrays)))
    assert all(np.array_equal(mine, theirs) for mine, theirs in zip(culled[0], boxes[0], strict=True))
    assert np.array_equal(culled[1], boxes[1])
    assert np.array_equal(culled[2], boxes[2])


def test_the_lists_do_not_depend_on_the_number_of_chunks(projected):
    arrays, _ = projected
    start, gaussian = _bin(arrays, chunks=1)
    for chunks in (2, 3, 7, 10_000):
        other_start, other_gaussian = _bin(arrays, chunks=chunks)
        assert np.array_equal(start, other_start) and np.array_equal(gaussian, other_gaussian)
