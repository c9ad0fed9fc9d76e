"""The refinement's covisible guard (a Gaussian's weight in a frame, and the
gradients it drops), its culling of the seeds an input frame sees, the
local-rigidity term, and the scene diagnoses."""

import math

import numpy as np
import pytest
import torch

from pastel_core.fit.config import FitConfig
from pastel_core.fit.loop import View
from pastel_core.fit.stage import fit_stage
from pastel_core.fit.views import TrainingViews
from pastel_core.gaussians.checkpoint import load_checkpoint
from pastel_core.gaussians.diagnose import gaussian_stats
from pastel_core.gaussians.model import PARAM_NAMES, GaussianScene, GaussianSet
from pastel_core.gaussians.motion import MotionBases, isometry_loss, nearest_neighbours
from pastel_core.gaussians.rasterize import rasterize
from pastel_core.geometry.camera import intrinsics_matrix
from pastel_core.geometry.se3 import axis_angle_to_rotmat, look_at
from pastel_core.prior.stage import PriorConfig, prior_stage
from pastel_core.refine.guard import Guard, input_weights, seen_points
from pastel_core.refine.stage import RefineConfig, refine_stage

CAM = look_at(torch.zeros(1, 3), torch.tensor([[0.0, 0.0, 3.0]]), torch.tensor([[0.0, -1.0, 0.0]]))[0]
K = intrinsics_matrix(30.0, 30.0, 15.5, 11.5).float()


def _logit(p):
    return math.log(p / (1 - p))


def _set(means, opacity, scale=0.08):
    n = len(means)
    quats = torch.zeros(n, 4)
    quats[:, 0] = 1
    return GaussianSet(means, quats, torch.full((n, 3), math.log(scale)), torch.full((n,), _logit(opacity)),
                       torch.zeros(n, 3))


def _scene(static_means, static_opacity, dynamic_means=None):
    dynamic_means = torch.zeros(0, 3) if dynamic_means is None else dynamic_means
    return GaussianScene(_set(static_means, static_opacity), _set(dynamic_means, 0.5),
                         torch.zeros(len(dynamic_means), 2), MotionBases(2, 3, 0))


def _view(t=0):
    return View(t=t, cam_from_world=CAM, K=K, rgb=torch.zeros(24, 32, 3))


@pytest.mark.parametrize("backend", ["torch", "fused"])
def test_the_weights_sum_to_the_rendered_alpha(backend):
    gen = torch.Generator().manual_seed(0)
    means = torch.cat([torch.rand(60, 2, generator=gen) * 1.6 - 0.8, 2.5 + torch.rand(60, 1, generator=gen)], 1)
    scene = _scene(means, 0.6)
    weights = input_weights(scene, [_view()], 32, 24, backend)
    g = scene.at_time(0)
    with torch.no_grad():
        alpha = rasterize(g.means, g.quats, g.scales, g.opacities, g.colors, CAM[None], K[None], 32, 24,
                          backend=backend).alpha
    # sum over Gaussians of sum over pixels of T alpha = sum over pixels of the composited alpha
    torch.testing.assert_close(weights.sum(), alpha.sum(), rtol=1e-4, atol=1e-3)
    assert (weights >= 0).all()


def test_a_gaussian_behind_an_opaque_one_is_not_seen():
    front = torch.tensor([[0.0, 0.0, 2.0]])
    behind = torch.tensor([[0.0, 0.0, 4.0]])
    beside = torch.tensor([[2.5, 0.0, 3.0]])  # outside the view
    scene = _scene(torch.cat([front, behind, beside]), 0.99)
    with torch.no_grad():
        scene.static.log_scales[0] = math.log(0.6)  # the front one covers the one behind it
    weights = input_weights(scene, [_view()], 32, 24)
    assert weights[0] > 20 and weights[1] < 0.5 and weights[2] == 0
    guard = Guard.of(scene, [_view()], 32, 24, min_weight=1.0)
    assert guard.seen_static.tolist() == [True, False, False]
    assert guard.seen_fraction == pytest.approx(1 / 3)


def test_points_in_front_of_the_rendered_depth_or_on_empty_pixels_are_seen():
    ys, xs = torch.meshgrid(torch.linspace(-0.6, 0.6, 25), torch.linspace(-0.6, 0.6, 25), indexing="ij")
    wall = torch.stack([xs.flatten(), ys.flatten(), torch.full((625,), 3.0)], -1)  # covers the middle of the view
    scene = _scene(wall, 0.99)
    points = torch.tensor([[0.0, 0.0, 2.0],  # in front of the wall
                           [0.0, 0.0, 3.03],  # on it, within 2%
                           [0.0, 0.0, 4.0],  # behind it
                           [1.5, 0.0, 3.0],  # beside it, in the image, where nothing renders
                           [0.0, 0.0, -1.0],  # behind the camera
                           [9.0, 0.0, 3.0]])  # outside the image
    seen = seen_points(points, scene, [_view()], 32, 24)
    assert seen.tolist() == [True, True, False, True, False, False]


def test_the_guard_drops_the_seen_gaussians_gradients_only():
    gen = torch.Generator().manual_seed(1)
    scene = _scene(torch.randn(5, 3, generator=gen), 0.5, torch.randn(4, 3, generator=gen))
    for p in scene.parameters():
        p.grad = torch.ones_like(p)
    guard = Guard(torch.tensor([True, False, True, False, False]), torch.tensor([False, True, False, False]))
    guard.drop_gradients(scene)
    for name in PARAM_NAMES:
        static = getattr(scene.static, name).grad.reshape(5, -1).abs().sum(1)
        assert (static == 0).tolist() == [True, False, True, False, False]
        dynamic = getattr(scene.dynamic, name).grad.reshape(4, -1).abs().sum(1)
        assert (dynamic == 0).tolist() == [False, True, False, False]
    assert scene.motion_logits.grad[1].abs().sum() == 0 and scene.motion_logits.grad[0].abs().sum() > 0
    # the bases move every dynamic Gaussian, seen ones too: a trajectory view may not change them
    assert scene.bases.rot6d.grad.abs().sum() == 0 and scene.bases.transl.grad.abs().sum() == 0


def test_neighbours_are_the_nearest_other_points():
    gen = torch.Generator().manual_seed(2)
    points = torch.randn(300, 3, generator=gen, dtype=torch.float64)
    found = nearest_neighbours(points, 5, chunk=64)
    d = torch.cdist(points, points)
    d.fill_diagonal_(float("inf"))
    expected = d.argsort(1)[:, :5]
    assert torch.equal(found.sort(1).values, expected.sort(1).values)
    assert nearest_neighbours(points[:1], 5).shape == (1, 0)
    assert nearest_neighbours(points[:3], 5).shape == (3, 2)


def test_the_isometry_term_is_zero_under_rigid_motion_only():
    gen = torch.Generator().manual_seed(3)
    canonical = torch.randn(200, 3, generator=gen, dtype=torch.float64)
    neighbours = nearest_neighbours(canonical, 6)
    rot = axis_angle_to_rotmat(torch.tensor([0.3, -1.1, 0.7], dtype=torch.float64))
    rigid = canonical @ rot.T + torch.tensor([1.0, -2.0, 0.5], dtype=torch.float64)
    assert float(isometry_loss(canonical, rigid, neighbours)) < 1e-12
    # a uniform stretch by 10% changes every distance by 10%: the term is 0.1 whatever the scene's scale
    for scale in (1.0, 100.0):
        assert float(isometry_loss(canonical * scale, canonical * scale * 1.1, neighbours)) == pytest.approx(0.1)
    moved = rigid.clone().requires_grad_(True)
    isometry_loss(canonical, moved + 0.05 * torch.randn(200, 3, generator=gen, dtype=torch.float64),
                  neighbours).backward()
    assert moved.grad.abs().sum() > 0


def test_gaussian_stats_of_known_shapes():
    means = torch.zeros(10, 3)
    scene = _scene(means, 0.5)
    with torch.no_grad():
        scene.static.log_scales.copy_(torch.log(torch.tensor([[0.1, 0.01, 0.01]] * 4 + [[0.01, 0.01, 0.01]] * 6)))
        scene.static.opacity_logits.copy_(torch.tensor([_logit(0.05)] * 2 + [_logit(0.5)] * 8))
    stats = gaussian_stats(scene, extent=2.0, large_fraction=0.01, faint_opacity=0.1)["static"]
    assert stats["count"] == 10
    assert stats["faint_fraction"] == pytest.approx(0.2)
    # largest axis 0.1 / 2 = 0.05 > 0.01 for the first four, of which the first two are faint
    assert stats["large_faint_fraction"] == pytest.approx(0.2)
    assert stats["largest_axis_of_extent"]["p50"] == pytest.approx(0.005)
    assert stats["anisotropy"]["p99"] == pytest.approx(10.0, rel=1e-5)
    assert np.isclose(stats["opacity"]["p50"], 0.5)


FIT = FitConfig(steps=60, densify_from=20, densify_every=20, densify_until=50)


@pytest.fixture(scope="module")
def fitted_and_filled(tiny_expanded):
    t = tiny_expanded
    return (fit_stage(t.scene, t.expanded.static_cloud, FIT, t.store),
            prior_stage(t.scene, t.panorama, t.plan, t.expanded, PriorConfig(), t.store))


@pytest.mark.parametrize("guard", [True, False])
def test_trajectory_views_leave_the_seen_gaussians_untouched(tiny_expanded, fitted_and_filled, guard):
    """Refined on trajectory views only (every step one, no seeds), a guarded scene keeps every Gaussian an input
    frame paints bit for bit and moves only the hidden ones; unguarded, the prior changes seen ones too."""
    t = tiny_expanded
    fitted, filled = fitted_and_filled
    fit_cfg = FIT
    cfg = RefineConfig(steps=20, prior_every=1, guard=guard, max_seed_gaussians=0)
    refined = refine_stage(t.scene, fitted, t.plan, t.expanded, filled, cfg, fit_cfg, t.store)
    before = load_checkpoint(fitted.checkpoint, t.store)
    after = load_checkpoint(refined.checkpoint, t.store)
    n = len(before.static)
    assert refined.refine.num_seeded == 0 and len(after.static) == n
    train = TrainingViews(t.scene, t.store)
    seen = Guard.of(before, [train(i) for i in range(len(train))], train.split.width, train.split.height,
                    cfg.guard_min_weight)
    assert 0.5 < float(seen.seen_static.float().mean()) < 1.0
    changed_static = (after.static.means != before.static.means).any(1)
    changed_dynamic = (after.dynamic.means != before.dynamic.means).any(1)
    if guard:
        assert refined.refine.guarded_fraction is not None
        assert not changed_static[seen.seen_static].any() and not changed_dynamic[seen.seen_dynamic].any()
        assert changed_static[~seen.seen_static].any()
        assert torch.equal(after.bases.transl, before.bases.transl)
    else:
        assert refined.refine.guarded_fraction is None
        assert changed_static[seen.seen_static].any()


def test_seeds_an_input_frame_paints_are_culled(tiny_expanded, fitted_and_filled):
    """Seeds stand for what no input frame saw: those an input frame paints are dropped before the refinement."""
    t = tiny_expanded
    fitted, filled = fitted_and_filled
    runs = {cull: refine_stage(t.scene, fitted, t.plan, t.expanded, filled, RefineConfig(steps=0, cull_seen_seeds=cull),
                               FIT, t.store) for cull in (True, False)}
    kept, every = runs[True].refine, runs[False].refine
    assert every.num_culled_seeds == 0 and kept.num_culled_seeds > 0
    assert kept.num_seeded + kept.num_culled_seeds == every.num_seeded
    train = TrainingViews(t.scene, t.store)
    views = [train(i) for i in range(len(train))]
    n = len(load_checkpoint(fitted.checkpoint, t.store).static)

    def painted_by_seeds(refined):
        model = load_checkpoint(refined.checkpoint, t.store)
        return float(input_weights(model, views, train.split.width, train.split.height)[n:len(model.static)].sum())

    # the seeds left paint (almost) nothing of the input frames: they hide behind what those saw
    print(painted_by_seeds(runs[True]), painted_by_seeds(runs[False]))
    assert painted_by_seeds(runs[True]) < 0.1 * painted_by_seeds(runs[False])
