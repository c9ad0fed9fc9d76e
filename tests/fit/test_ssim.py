"""The fused SSIM against kornia's, its independent reference: values and gradients, float64 and float32, odd
sizes and flat images, and the same bits whatever the thread count."""

import kornia
import numba
import numpy as np
import pytest
import torch

from pastel_core.fit.ssim import WINDOW, gaussian_window, ssim_mean


def _kornia(x, y):
    return kornia.metrics.ssim(x.permute(2, 0, 1)[None], y.permute(2, 0, 1)[None], WINDOW).mean()


def _pair(h, w, c, dtype, seed=0):
    gen = torch.Generator().manual_seed(seed)
    y = torch.rand(h, w, c, generator=gen, dtype=torch.float64)
    x = (y + 0.2 * torch.randn(h, w, c, generator=gen, dtype=torch.float64)).clamp(0, 1)  # a render near its target
    return x.to(dtype), y.to(dtype)


def _value_and_grad(fn, x, y):
    x = x.clone().requires_grad_()
    value = fn(x, y)
    value.backward()
    return value.detach(), x.grad


def test_the_window_is_kornias():
    reference = kornia.filters.get_gaussian_kernel1d(WINDOW, 1.5, dtype=torch.float64).reshape(-1).numpy()
    np.testing.assert_allclose(gaussian_window(), reference, rtol=1e-12)


@pytest.mark.parametrize("shape", [(37, 29, 3), (12, 40, 4), (6, 7, 1)])
def test_values_and_gradients_agree_with_kornia_in_float64(shape):
    x, y = _pair(*shape, torch.float64)
    ours, grad = _value_and_grad(ssim_mean, x, y)
    ref, ref_grad = _value_and_grad(_kornia, x, y)
    torch.testing.assert_close(ours, ref, atol=1e-12, rtol=0)
    torch.testing.assert_close(grad, ref_grad, atol=1e-12, rtol=1e-9)


def test_float32_agrees_with_kornia_in_float64_to_1e_5():
    x, y = _pair(96, 72, 3, torch.float64, seed=3)
    ours, grad = _value_and_grad(ssim_mean, x.float(), y.float())
    ref, ref_grad = _value_and_grad(_kornia, x, y)
    assert grad.dtype == torch.float32
    torch.testing.assert_close(ours.double(), ref, atol=1e-5, rtol=0)
    torch.testing.assert_close(grad.double(), ref_grad, atol=1e-5 * float(ref_grad.abs().max()), rtol=0)


def test_masked_and_flat_images_stay_finite_and_agree():
    """The refinement's masked loss zeroes regions, and a flat patch has no variance (C1, C2 keep it finite)."""
    x, y = _pair(30, 30, 3, torch.float64, seed=5)
    mask = torch.zeros(30, 30, 1, dtype=torch.float64)
    mask[5:20, 8:25] = 1
    x, y = x * mask, y * mask
    y[:, :4] = 0.5  # flat in the target only
    ours, grad = _value_and_grad(ssim_mean, x, y)
    ref, ref_grad = _value_and_grad(_kornia, x, y)
    assert torch.isfinite(grad).all()
    torch.testing.assert_close(ours, ref, atol=1e-12, rtol=0)
    torch.testing.assert_close(grad, ref_grad, atol=1e-12, rtol=1e-9)


def test_gradcheck():
    x, y = _pair(9, 8, 2, torch.float64, seed=7)
    assert torch.autograd.gradcheck(lambda a: ssim_mean(a, y), (x.requires_grad_(),), eps=1e-6, atol=1e-8)


def test_the_same_bits_whatever_the_thread_count():
    x, y = _pair(64, 48, 3, torch.float32, seed=9)
    before = numba.get_num_threads()
    try:
        numba.set_num_threads(1)
        one = _value_and_grad(ssim_mean, x, y)
        numba.set_num_threads(numba.config.NUMBA_NUM_THREADS)
        many = _value_and_grad(ssim_mean, x, y)
    finally:
        numba.set_num_threads(before)
    assert torch.equal(one[0], many[0]) and torch.equal(one[1], many[1])


def test_a_target_that_needs_a_gradient_is_refused():
    x, y = _pair(8, 8, 3, torch.float64)
    with pytest.raises(ValueError, match="target"):
        ssim_mean(x, y.requires_grad_())
