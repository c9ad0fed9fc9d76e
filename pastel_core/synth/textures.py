"""Procedural solid textures for the synthetic scenes.

A texture is a function of a point in its object's own frame (metres), so it
moves rigidly with the object. The albedo is multi-octave 3D value noise
(seeded random values on an integer lattice, smoothstep fade, trilinear blend)
mixing two colours, times a 3D checker of tiles with dark grout lines, which
gives SIFT and optical flow strong corners on walls and floor.

The lattice is a periodic ``[n, n, n]`` table of seeded uniform values (the
"hash" of each integer corner); trilinear interpolation of the faded
coordinates is done by one ``grid_sample`` call over all octaves.
"""

from dataclasses import dataclass

import numpy as np
import torch
import torch.nn.functional as F
from jaxtyping import Float, Int
from torch import Tensor

RGB = tuple[float, float, float]
Vec3 = tuple[float, float, float]


@dataclass(frozen=True)
class Material:
    """A procedural solid texture; all lengths in the object's frame, metres."""

    name: str
    color_a_rgb: RGB  # colour at noise value 0, in [0, 1]
    color_b_rgb: RGB  # colour at noise value 1, in [0, 1]
    noise_freq_per_m: float  # lattice cells per metre of the first octave
    noise_gain: float  # contrast stretch of the noise around 0.5
    noise_offset_m: Vec3  # shifts the lattice so equal materials differ
    tile_m: Vec3  # checker cell size along each object axis
    checker_dark: float  # brightness factor of odd checker cells, in (0, 1]
    grout_frac: float  # half-width of the grout lines, fraction of a cell
    grout_dark: float  # brightness factor on grout lines, in (0, 1]


#: Columns of ``MaterialTable.packed``.
_COLOR_A, _COLOR_B, _FREQ, _GAIN = slice(0, 3), slice(3, 6), 6, 7
_OFFSET, _TILE, _CHECKER, _GROUT_FRAC, _GROUT_DARK = slice(8, 11), slice(11, 14), 14, 15, 16
_NUM_COLUMNS = 17


@dataclass(frozen=True)
class MaterialTable:
    """The materials of a scene packed into one float32 ``[M, 17]`` tensor,
    so that looking up every point's parameters is a single gather."""

    packed: Float[Tensor, "M 17"]

    @staticmethod
    def stack(materials: list[Material]) -> "MaterialTable":
        rows = [
            [
                *m.color_a_rgb,
                *m.color_b_rgb,
                m.noise_freq_per_m,
                m.noise_gain,
                *m.noise_offset_m,
                *m.tile_m,
                m.checker_dark,
                m.grout_frac,
                m.grout_dark,
            ]
            for m in materials
        ]
        packed = torch.tensor(rows, dtype=torch.float32)
        assert packed.shape[1] == _NUM_COLUMNS
        return MaterialTable(packed)


def make_lattice(rng: np.random.Generator, size: int = 32) -> Float[Tensor, "1 1 D D D"]:
    """Seeded lattice values in [0, 1], padded periodically to ``size + 1``
    per axis so that ``grid_sample`` with ``align_corners=True`` wraps."""
    if size < 4:
        raise ValueError(f"lattice size={size} but expected >= 4")
    values = rng.random((size, size, size), dtype=np.float64).astype(np.float32)
    values = np.pad(values, ((0, 1), (0, 1), (0, 1)), mode="wrap")  # [size+1]^3
    return torch.from_numpy(values)[None, None]


def value_noise(
    points_in_object: Float[Tensor, "N 3"],
    freq_per_m: Float[Tensor, " N"],
    offset_m: Float[Tensor, "N 3"],
    lattice: Float[Tensor, "1 1 D D D"],
    octaves: int,
) -> Float[Tensor, " N"]:
    """Fractal value noise in [0, 1]: octave ``o`` has frequency ``freq 2^o``
    and weight ``2^-o``; each octave is shifted so their lattices differ."""
    if octaves < 1:
        raise ValueError(f"octaves={octaves} but expected >= 1")
    size = lattice.shape[-1] - 1
    num = points_in_object.shape[0]
    scales = 2.0 ** torch.arange(octaves, dtype=torch.float32)  # [O]
    shifts = torch.arange(octaves, dtype=torch.float32)[:, None] * torch.tensor([7.31, 3.17, 5.53])
    base = (points_in_object + offset_m).mul_(freq_per_m[:, None])  # [N, 3], lattice units
    coords = torch.addcmul(shifts[:, None, :], base[None], scales[:, None, None])  # [O, N, 3]
    cell = torch.floor(coords)
    frac = coords.sub_(cell)
    fade = frac.mul(-2.0).add_(3.0).mul_(frac).mul_(frac)  # smoothstep (3 - 2 f) f^2
    grid = torch.remainder(cell, size).add_(fade).mul_(2.0 / size).sub_(1.0)  # wrapped, in [-1, 1]
    grid = grid.reshape(1, 1, 1, octaves * num, 3)  # x->W, y->H, z->D
    samples = F.grid_sample(lattice, grid, mode="bilinear", padding_mode="border", align_corners=True)
    weights = 0.5 ** torch.arange(octaves, dtype=torch.float32)
    return (weights / weights.sum()) @ samples.reshape(octaves, num)  # [N]


def tile_factor(
    points_in_object: Float[Tensor, "N 3"],
    tile_m: Float[Tensor, "N 3"],
    checker_dark: Float[Tensor, " N"],
    grout_frac: Float[Tensor, " N"],
    grout_dark: Float[Tensor, " N"],
) -> Float[Tensor, " N"]:
    """Brightness of a 3D checker with grout lines at the cell boundaries.

    A face lying mid-cell along its normal axis (see ``odd_tile``) shows a 2D
    checker and no grout along that axis, so no face flickers on a boundary.
    """
    cells = points_in_object / tile_m  # [N, 3]
    index = torch.floor(cells)
    parity = torch.remainder(index.sum(-1), 2.0)  # 0 or 1
    factor = torch.where(parity > 0.5, checker_dark, torch.ones_like(checker_dark))
    to_edge = 0.5 - (cells - index - 0.5).abs()  # distance to nearest boundary, in cells
    on_grout = to_edge.amin(-1) < grout_frac
    return torch.where(on_grout, factor * grout_dark, factor)


def albedo(
    points_in_object: Float[Tensor, "N 3"],
    material_index: Int[Tensor, " N"],
    table: MaterialTable,
    lattice: Float[Tensor, "1 1 D D D"],
    octaves: int,
) -> Float[Tensor, "N 3"]:
    """Diffuse colour in [0, 1] of each point under its material."""
    params = table.packed[material_index]  # [N, 17]
    noise = value_noise(points_in_object, params[:, _FREQ], params[:, _OFFSET], lattice, octaves)
    mix = noise.sub_(0.5).mul_(params[:, _GAIN]).add_(0.5).clamp_(0.0, 1.0)[:, None]  # [N, 1]
    colour = torch.lerp(params[:, _COLOR_A], params[:, _COLOR_B], mix)
    shade = tile_factor(
        points_in_object,
        params[:, _TILE],
        params[:, _CHECKER],
        params[:, _GROUT_FRAC],
        params[:, _GROUT_DARK],
    )
    return colour.mul_(shade[:, None])


def odd_tile(half_extent_m: float, target_m: float) -> float:
    """Cell size near ``target_m`` that puts both faces at ``+-half_extent_m``
    in the middle of a cell: ``2 h / n`` with ``n`` odd."""
    count = max(1, int(round(2.0 * half_extent_m / target_m)))
    if count % 2 == 0:
        count += 1
    return 2.0 * half_extent_m / count
