"""Procedural textures: range, smoothness, determinism, tiles mid-cell on faces."""

import numpy as np
import torch

from pastel_core.synth.textures import (
    Material,
    MaterialTable,
    albedo,
    make_lattice,
    odd_tile,
    tile_factor,
    value_noise,
)


def _lattice(seed=0):
    return make_lattice(np.random.default_rng(seed), 16)


def test_lattice_is_periodic_and_seeded():
    a, b = _lattice(0), _lattice(0)
    assert torch.equal(a, b) and not torch.equal(a, _lattice(1))
    assert torch.equal(a[..., 0, :, :], a[..., -1, :, :])  # wrap padding


def test_value_noise_range_smooth_and_varied():
    points = torch.rand(4096, 3, generator=torch.Generator().manual_seed(0)) * 4.0
    freq, offset = torch.full((4096,), 3.0), torch.zeros(4096, 3)
    noise = value_noise(points, freq, offset, _lattice(), octaves=3)
    assert noise.min() >= 0.0 and noise.max() <= 1.0 and noise.std() > 0.08
    nudged = value_noise(points + 1e-4, freq, offset, _lattice(), octaves=3)
    assert (nudged - noise).abs().max() < 1e-2  # continuous


def test_odd_tile_puts_faces_mid_cell():
    for half in (0.13, 0.5, 1.5, 4.0):
        cell = odd_tile(half, 0.3)
        frac = (half / cell) % 1.0
        assert abs(frac - 0.5) < 1e-9


def test_tile_factor_checker_and_grout():
    cell = torch.full((3, 3), 1.0)
    points = torch.tensor([[0.5, 0.5, 0.5], [1.5, 0.5, 0.5], [1.01, 0.5, 0.5]])
    factor = tile_factor(points, cell, torch.full((3,), 0.6), torch.full((3,), 0.05), torch.full((3,), 0.3))
    assert torch.allclose(factor, torch.tensor([1.0, 0.6, 0.6 * 0.3]))


def test_albedo_uses_each_material():
    def flat(name: str, rgb: tuple[float, float, float]) -> Material:
        return Material(name, rgb, rgb, 2.0, 2.0, (0.0, 0.0, 0.0), (1.0, 1.0, 1.0), 1.0, 0.0, 1.0)

    red, blue = flat("red", (1.0, 0.0, 0.0)), flat("blue", (0.0, 0.0, 1.0))
    table = MaterialTable.stack([red, blue])
    colours = albedo(torch.full((2, 3), 0.5), torch.tensor([0, 1]), table, _lattice(), octaves=2)
    assert colours.tolist() == [[1.0, 0.0, 0.0], [0.0, 0.0, 1.0]]
