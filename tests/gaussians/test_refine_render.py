"""Strategic supervision gates the loss by M_refine; the masks come from the
warp and from SSIM against the current render; the 3DGS PLY export reads
back (with pastel's reader and with Open3D's splat reader) to the same
parameters."""

import numpy as np
import torch

from pastel_core.fileio.splat_ply import SH_C0, read_splat_ply, write_splat_ply
from pastel_core.fit.loop import rgb_loss
from pastel_core.gaussians.model import GaussianScene, GaussianSet
from pastel_core.gaussians.motion import MotionBases
from pastel_core.geometry.camera import intrinsics_matrix
from pastel_core.geometry.se3 import look_at
from pastel_core.refine.stage import refine_masks


def test_the_refine_loss_has_no_gradient_outside_the_mask():
    gen = torch.Generator().manual_seed(0)
    render = torch.rand(24, 32, 3, generator=gen, requires_grad=True)
    target = torch.rand(24, 32, 3, generator=gen)
    mask = torch.zeros(24, 32, dtype=torch.bool)
    mask[5:15, 8:20] = True
    rgb_loss(render, target, 0.2, mask).backward()
    assert render.grad[~mask].abs().max() == 0
    assert render.grad[mask].abs().sum() > 0
    # Without a mask (the ablation) every pixel is supervised.
    render.grad = None
    rgb_loss(render, target, 0.2).backward()
    assert (render.grad.abs().sum(-1) > 0).float().mean() > 0.99


def _wall_scene():
    """A plane of static Gaussians filling the view (no dynamic ones)."""
    ys, xs = torch.meshgrid(torch.linspace(-1, 1, 30), torch.linspace(-1.3, 1.3, 40), indexing="ij")
    means = torch.stack([xs.flatten(), ys.flatten(), torch.full((1200,), 3.0)], -1)
    quats = torch.zeros(1200, 4)
    quats[:, 0] = 1
    colours = torch.stack([xs.flatten() * 0.3 + 0.5, ys.flatten() * 0.3 + 0.5, torch.full((1200,), 0.5)], -1)
    logit = lambda p: torch.log(p / (1 - p))  # noqa: E731
    static = GaussianSet(means, quats, torch.full((1200, 3), np.log(0.04)), torch.full((1200,), 3.0), logit(colours))
    empty = GaussianSet(torch.zeros(0, 3), torch.zeros(0, 4), torch.zeros(0, 3), torch.zeros(0), torch.zeros(0, 3))
    return GaussianScene(static, empty, torch.zeros(0, 2), MotionBases(2, 3, 0))


def test_masks_are_the_warp_holes_and_the_low_ssim_pixels():
    scene = _wall_scene()
    cam = look_at(torch.zeros(1, 3), torch.tensor([[0.0, 0.0, 3.0]]), torch.tensor([[0.0, -1.0, 0.0]]))
    K = intrinsics_matrix(30.0, 30.0, 15.5, 11.5)[None].float()
    with torch.no_grad():
        render = scene.render(1, cam, K, 32, 24).rgb[0].clamp(0, 1).numpy()
    warped = np.round(render * 255).astype(np.uint8)[None]
    warped[0, :, 16:] = np.random.default_rng(0).integers(0, 256, (24, 16, 3))  # right half: noise
    valid = np.ones((1, 24, 32), bool)
    valid[0, :4] = False
    invisible, unreliable = refine_masks(scene, cam.numpy(), K.numpy(), (1,), warped, valid, 0.3, 32, 24)
    assert np.array_equal(invisible, ~valid)
    assert unreliable[0, :, :10].mean() < 0.05  # agrees with the render
    assert unreliable[0, :, 22:].mean() > 0.8  # noise: SSIM far below 0.3


def test_splat_ply_round_trip(tmp_path):
    import open3d as o3d

    rng = np.random.default_rng(0)
    n = 50
    means, quats = rng.normal(size=(n, 3)), rng.normal(size=(n, 4))
    log_scales, logits, rgb = rng.normal(size=(n, 3)) - 3, rng.normal(size=n), rng.uniform(size=(n, 3))
    write_splat_ply(tmp_path / "scene.ply", means, quats, log_scales, logits, rgb)
    back = read_splat_ply(tmp_path / "scene.ply")
    unit = quats / np.linalg.norm(quats, axis=1, keepdims=True)
    np.testing.assert_allclose(np.stack([back["x"], back["y"], back["z"]], 1), means, rtol=1e-6, atol=1e-6)
    np.testing.assert_allclose(np.stack([back[f"rot_{i}"] for i in range(4)], 1), unit, atol=1e-6)
    np.testing.assert_allclose(np.stack([back[f"scale_{i}"] for i in range(3)], 1), log_scales, atol=1e-6)
    np.testing.assert_allclose(back["opacity"], logits, atol=1e-6)
    np.testing.assert_allclose(np.stack([back[f"f_dc_{i}"] for i in range(3)], 1) * SH_C0 + 0.5, rgb, atol=1e-6)
    # Open3D reads 3DGS splat PLYs as such (it returns the scales activated).
    cloud = o3d.t.io.read_point_cloud(str(tmp_path / "scene.ply"))
    np.testing.assert_allclose(cloud.point.positions.numpy(), means, atol=1e-6)
    np.testing.assert_allclose(cloud.point.scale.numpy(), np.exp(log_scales), rtol=1e-5)
    np.testing.assert_allclose(cloud.point.opacity.numpy()[:, 0], logits, atol=1e-6)
    np.testing.assert_allclose(cloud.point.rot.numpy(), unit, atol=1e-6)
    np.testing.assert_allclose(cloud.point.f_dc.numpy() * SH_C0 + 0.5, rgb, atol=1e-6)


def test_the_panorama_background_looks_up_the_pixel_ray_direction():
    from pastel_core.gaussians.background import PanoramaBackground

    w, h = 64, 32
    ramp = (torch.arange(w, dtype=torch.float32) + 0.5) / w  # red = u / w, so red tells the azimuth
    rgb = torch.stack([ramp.expand(h, w), torch.zeros(h, w), torch.zeros(h, w)], -1)
    bg = PanoramaBackground(rgb, torch.eye(4), radius_m=10.0)
    K = intrinsics_matrix(20.0, 20.0, 7.0, 5.0).float()
    for target, theta in (((1.0, 0.0, 0.0), 0.0), ((0.0, 1.0, 0.0), np.pi / 2), ((-1.0, 0.0, 0.0), np.pi)):
        cam = look_at(torch.zeros(1, 3), torch.tensor([target]), torch.tensor([[0.0, 0.0, -1.0]]))[0].float()
        image = bg.image(cam, K, 15, 11)
        expected = (theta / (2 * np.pi) + 0.5) % 1.0  # u / w of the pixel the centre ray hits
        assert abs(float(image[5, 7, 0]) - expected) <= 1.0 / w + 1e-6, (target, float(image[5, 7, 0]))
    # From a camera off the centre, the ray meets the sphere first: the direction from P^c differs.
    cam = look_at(torch.tensor([[0.0, -5.0, 0.0]]), torch.tensor([[1.0, -5.0, 0.0]]),
                  torch.tensor([[0.0, 0.0, -1.0]]))[0].float()
    hit = np.array([np.sqrt(100 - 25), -5.0])  # where the +x ray from (0, -5) meets radius 10
    expected = (np.arctan2(hit[1], hit[0]) / (2 * np.pi) + 0.5) % 1.0
    assert abs(float(bg.image(cam, K, 15, 11)[5, 7, 0]) - expected) <= 1.0 / w + 1e-6


def test_the_render_alone_is_the_same_with_or_without_a_background():
    """The render compared with the paper is the 4D scene alone, whatever the background setting; over a
    background, the render changes only where the Gaussians leave the pixel uncovered."""
    from pastel_core.gaussians.background import PanoramaBackground
    from pastel_core.render.stage import render_views

    model = _wall_scene()
    model.static.means.data[:600, 2] = 50.0  # half the wall far away and tiny: pixels left uncovered
    gen = torch.Generator().manual_seed(1)
    bg = PanoramaBackground(torch.rand(32, 64, 3, generator=gen), torch.eye(4), radius_m=10.0)
    K = intrinsics_matrix(20.0, 20.0, 15.5, 11.5).float()
    alone_without, none = render_views(model, 0, torch.eye(4), K, 32, 24, None)
    alone, over = render_views(model, 0, torch.eye(4), K, 32, 24, bg)
    assert none is None
    np.testing.assert_array_equal(alone, alone_without)
    with torch.no_grad():
        alpha = model.render(0, torch.eye(4)[None], K[None], 32, 24).alpha[0].numpy()
    changed = np.abs(over.astype(int) - alone.astype(int)).max(-1) > 1
    assert changed.any() and (~changed).any()
    assert (alpha[changed] < 0.99).all()  # only uncovered pixels show the background
