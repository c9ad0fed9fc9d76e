"""The 4D Gaussian model: motion bases move a bound Gaussian exactly, the 6D
rotation and quaternion helpers invert each other, checkpoints round-trip,
and densification keeps the optimiser state of the Gaussians it keeps."""

import math

import numpy as np
import torch

from pastel_core.fit.config import FitConfig
from pastel_core.fit.loop import make_optimizer
from pastel_core.gaussians.densify import DensifyConfig, densify_set
from pastel_core.gaussians.init import kmeans
from pastel_core.gaussians.model import GaussianScene, GaussianSet
from pastel_core.gaussians.motion import MotionBases
from pastel_core.geometry.camera import intrinsics_matrix
from pastel_core.geometry.se3 import (
    axis_angle_to_rotmat,
    look_at,
    quat_multiply,
    quat_to_rotmat,
    rot6d_to_rotmat,
    rotmat_to_rot6d,
)


def _set(n, seed=0, offset=(0.0, 0.0, 0.0)):
    gen = torch.Generator().manual_seed(seed)
    return GaussianSet(torch.randn(n, 3, generator=gen) * 0.3 + torch.tensor(offset),
                       torch.randn(n, 4, generator=gen), torch.full((n, 3), math.log(0.05)),
                       torch.randn(n, generator=gen), torch.randn(n, 3, generator=gen))


def _scene(num_static=40, num_dynamic=30, num_bases=3, num_frames=5):
    gen = torch.Generator().manual_seed(1)
    rots = axis_angle_to_rotmat(torch.randn(num_bases, num_frames, 3, generator=gen) * 0.4)
    bases = MotionBases(num_bases, num_frames, 0, torch.randn(num_bases, num_frames, 3, generator=gen) * 0.2, rots)
    return GaussianScene(_set(num_static), _set(num_dynamic, 2), torch.randn(num_dynamic, num_bases, generator=gen),
                         bases)


def test_rotation_helpers_invert_each_other():
    rot = axis_angle_to_rotmat(torch.randn(20, 3, dtype=torch.float64))
    torch.testing.assert_close(rot6d_to_rotmat(rotmat_to_rot6d(rot)), rot)
    a, b = torch.nn.functional.normalize(torch.randn(2, 20, 4, dtype=torch.float64), dim=-1)
    torch.testing.assert_close(quat_to_rotmat(quat_multiply(a, b)), quat_to_rotmat(a) @ quat_to_rotmat(b))
    # Gram-Schmidt makes any 6D vector a rotation.
    r = rot6d_to_rotmat(torch.randn(50, 6, dtype=torch.float64))
    torch.testing.assert_close(r @ r.transpose(-1, -2), torch.eye(3, dtype=torch.float64).expand(50, 3, 3))
    assert torch.allclose(torch.linalg.det(r), torch.ones(50, dtype=torch.float64))


def test_a_gaussian_bound_to_one_basis_follows_it_exactly():
    scene = _scene()
    with torch.no_grad():
        scene.motion_logits.fill_(-1e4)
        scene.motion_logits[:, 1] = 0.0  # every dynamic Gaussian bound to basis 1
    for t in range(scene.num_frames):
        g = scene.at_time(t)
        rot = rot6d_to_rotmat(scene.bases.rot6d[1, t])
        expected = scene.dynamic.means @ rot.T + scene.bases.transl[1, t]
        torch.testing.assert_close(g.means[g.num_static:], expected, atol=1e-5, rtol=1e-5)
        # The orientation turns with the basis: R(quat_t) = R_basis R(quat).
        torch.testing.assert_close(quat_to_rotmat(g.quats[g.num_static:]),
                                   rot @ quat_to_rotmat(scene.dynamic.quats), atol=1e-5, rtol=1e-5)
        torch.testing.assert_close(g.means[:g.num_static], scene.static.means)  # static ones do not move
    # At the canonical frame of identity bases nothing moves.
    still = MotionBases(3, 4, 2)
    means, quats = still.move(scene.dynamic.means, scene.dynamic.quats, torch.softmax(scene.motion_logits, -1), 2)
    torch.testing.assert_close(means, scene.dynamic.means)
    torch.testing.assert_close(quat_to_rotmat(quats), quat_to_rotmat(scene.dynamic.quats), atol=1e-6, rtol=1e-6)


def test_checkpoint_round_trip_renders_the_same():
    scene = _scene()
    again = GaussianScene.from_arrays({k: np.array(v) for k, v in scene.arrays().items()})
    cam = look_at(torch.tensor([[0.0, 0.0, -3.0]]), torch.zeros(1, 3), torch.tensor([[0.0, -1.0, 0.0]]))
    K = intrinsics_matrix(40.0, 40.0, 15.5, 11.5)[None].float()
    for t in (0, 3):
        a, b = scene.render(t, cam, K, 32, 24), again.render(t, cam, K, 32, 24)
        assert torch.equal(a.rgb, b.rgb) and torch.equal(a.depth, b.depth)


def test_densify_clones_splits_prunes_and_keeps_adam_state():
    scene = _scene(num_static=50, num_dynamic=20)
    with torch.no_grad():
        scene.static.log_scales[:10] = math.log(0.5)  # large: split when hot
        scene.static.opacity_logits[40:45] = -10.0  # transparent: pruned
    optimizer = make_optimizer(scene, FitConfig(), extent=1.0)
    loss = sum(p.square().sum() for p in scene.parameters())
    loss.backward()
    optimizer.step()
    before = optimizer.state[scene.static.means]["exp_avg"].clone()
    stats = torch.zeros(50)
    stats[:5] = 1.0  # hot and large: split
    stats[20:23] = 1.0  # hot and small: clone
    counts = densify_set(scene, "static", stats, DensifyConfig(1e-3, 0.1, 0.005, 10_000), 1.0, optimizer,
                         torch.Generator().manual_seed(0))
    assert counts == {"cloned": 3, "split": 5, "pruned": 5}
    assert len(scene.static) == 50 - 5 - 5 + 3 + 10
    keep = torch.ones(50, dtype=torch.bool)
    keep[:5] = False
    keep[40:45] = False
    state = optimizer.state[scene.static.means]
    torch.testing.assert_close(state["exp_avg"][:40], before[keep])
    assert (state["exp_avg"][40:] == 0).all()
    assert any(scene.static.means is p for g in optimizer.param_groups for p in g["params"])
    optimizer.step()  # the optimiser still works on the new parameters


def test_kmeans_separates_clusters():
    gen = torch.Generator().manual_seed(0)
    pts = torch.cat([torch.randn(100, 3, generator=gen) * 0.05 + torch.tensor(c) for c in
                     ([0.0, 0, 0], [1.0, 0, 0], [0, 1.0, 0])])
    centres = kmeans(pts, 3)
    assert sorted(torch.round(centres.sum(1)).tolist()) == [0.0, 1.0, 1.0]


def test_between_two_frames_the_motion_is_interpolated():
    """A Gaussian bound to a basis that only translates is halfway between its two frames' positions at
    t + 0.5; at a whole t nothing changes; outside the frames is an error."""
    scene = _scene()
    with torch.no_grad():
        scene.motion_logits.fill_(-1e4)
        scene.motion_logits[:, 0] = 0.0
        scene.bases.rot6d[0] = rotmat_to_rot6d(torch.eye(3).expand(scene.num_frames, 3, 3))
    start, end = scene.at_time(2).means, scene.at_time(3).means
    torch.testing.assert_close(scene.at_time(2.5).means, (start + end) / 2)
    torch.testing.assert_close(scene.at_time(2.0).means, start)
    torch.testing.assert_close(scene.at_time(2.25).means[40:], 0.75 * start[40:] + 0.25 * end[40:])
    for t in (-0.5, scene.num_frames - 0.5):
        try:
            scene.at_time(t)
        except IndexError:
            continue
        raise AssertionError(f"time {t} accepted")
