"""Spherical harmonics: the basis is orthonormal on the sphere (exact
quadrature), and colours are evaluated along mean - camera centre."""

import math

import numpy as np
import pytest
import torch

from pastel_core.gaussians.rasterize.sh import C0, C1, num_sh_bases, sh_basis, sh_to_rgb

F64 = torch.float64


def test_the_basis_is_orthonormal_up_to_degree_three():
    # Gauss-Legendre in z (exact to degree 23) times 24 uniform azimuths: exact for products of degree <= 3 bands.
    z, wz = np.polynomial.legendre.leggauss(12)
    phi = np.arange(24) * 2 * math.pi / 24
    zz, pp = np.meshgrid(z, phi, indexing="ij")
    r = np.sqrt(1 - zz**2)
    dirs = torch.tensor(np.stack([r * np.cos(pp), r * np.sin(pp), zz], -1).reshape(-1, 3), dtype=F64)
    weights = torch.tensor(np.repeat(wz, 24) * 2 * math.pi / 24, dtype=F64)
    basis = sh_basis(dirs, 3)  # [Q, 16]
    gram = basis.T @ (basis * weights[:, None])
    torch.testing.assert_close(gram, torch.eye(16, dtype=F64), atol=1e-12, rtol=0)


def test_colours_follow_the_view_direction():
    coeffs = torch.zeros(1, num_sh_bases(1), 3, dtype=F64)
    coeffs[0, 0] = torch.tensor([1.0, 0.0, -2.0])  # DC
    coeffs[0, 2, 1] = 1.0  # the band-1 z term, green only
    means = torch.zeros(1, 3, dtype=F64)
    centres = torch.tensor([[0.0, 0.0, -3.0], [0.0, 0.0, 3.0]], dtype=F64)  # looking along +z, then along -z
    rgb = sh_to_rgb(coeffs, means, centres, 1)
    torch.testing.assert_close(rgb[:, 0, 0], torch.full((2,), C0 + 0.5, dtype=F64))
    torch.testing.assert_close(rgb[:, 0, 1], torch.tensor([0.5 + C1, 0.5 - C1], dtype=F64))
    assert (rgb[:, 0, 2] == 0).all()  # clamped at 0
    with pytest.raises(ValueError, match="needs 16"):
        sh_to_rgb(coeffs, means, centres, 3)
