"""The fit's depth term against its definition, computed independently in numpy: the mean absolute error
over the target's valid pixels divided by the median valid target depth; its gradient against autograd
through a boolean-indexed version; a target with no valid pixel gives no term."""

import numpy as np
import torch

from pastel_core.fit.loop import depth_loss


def _pair(seed=0):
    gen = torch.Generator().manual_seed(seed)
    target = torch.rand(30, 40, generator=gen, dtype=torch.float64) * 4 + 0.5
    target[torch.rand(30, 40, generator=gen) < 0.3] = 0.0  # invalid
    depth = (torch.rand(30, 40, generator=gen, dtype=torch.float64) * 4 + 0.5).requires_grad_()
    return depth, target


def test_the_depth_term_is_the_mean_valid_error_over_the_median():
    depth, target = _pair()
    d, t = depth.detach().numpy(), target.numpy()
    valid = t > 0
    expected = np.abs(d - t)[valid].mean() / np.sort(t[valid])[(valid.sum() - 1) // 2]  # torch's lower median
    assert abs(float(depth_loss(depth, target).detach()) - expected) < 1e-12
    assert abs(float(depth_loss(depth, target, scale=2.0).detach()) - np.abs(d - t)[valid].mean() / 2.0) < 1e-12


def test_its_gradient_is_that_of_the_indexed_mean():
    depth, target = _pair(1)
    depth_loss(depth, target).backward()
    ours = depth.grad.clone()
    depth.grad = None
    valid = target > 0
    ((depth - target).abs()[valid].mean() / target[valid].median()).backward()
    torch.testing.assert_close(ours, depth.grad, atol=1e-15, rtol=0)
    assert float(ours[~valid].abs().max()) == 0.0


def test_no_valid_pixel_gives_no_term():
    depth, _ = _pair()
    assert depth_loss(depth, torch.zeros(30, 40, dtype=torch.float64)) is None
