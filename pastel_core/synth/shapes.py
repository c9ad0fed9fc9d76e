"""Analytic ray intersection of the synthetic scene's primitives.

All rays of one pinhole camera share one origin, so every function takes a
single ``origin_in_world`` ``[3]`` and directions ``dirs_in_world`` ``[N, 3]``.
Directions need not be unit: the returned ``t`` is the ray parameter, so
with camera directions scaled to ``z_cam = 1`` it is the z-depth in metres.
Misses are ``+inf``. Object frames are centred on the primitive: a sphere of
radius ``r`` or a box with half-extents ``h`` around the origin; the room is
the inside of such a box.
"""

import enum

import torch
from jaxtyping import Float, Int
from torch import Tensor

#: Hits closer than this ray parameter are ignored (metres at z = 1).
MIN_T = 1e-4


class ShapeKind(enum.IntEnum):
    """Primitive types; the room is seen from inside, the others from outside."""

    ROOM = 0
    BOX = 1
    SPHERE = 2


def intersect_room(
    origin_in_world: Float[Tensor, "3"],
    dirs_in_world: Float[Tensor, "N 3"],
    room_min_m: Float[Tensor, "3"],
    room_max_m: Float[Tensor, "3"],
) -> Float[Tensor, " N"]:
    """Exit distance of rays starting inside an axis-aligned box."""
    inf = torch.full_like(dirs_in_world, float("inf"))
    t_max = torch.where(dirs_in_world > 0, (room_max_m - origin_in_world) / dirs_in_world, inf)
    t_min = torch.where(dirs_in_world < 0, (room_min_m - origin_in_world) / dirs_in_world, inf)
    return torch.minimum(t_max, t_min).amin(-1)


def intersect_spheres(
    origin_in_world: Float[Tensor, "3"],
    dirs_in_world: Float[Tensor, "N 3"],
    centers_in_world: Float[Tensor, "S 3"],
    radii_m: Float[Tensor, " S"],
) -> Float[Tensor, "S N"]:
    """Nearest front hit of each ray on each sphere (origin outside the spheres)."""
    oc = origin_in_world - centers_in_world  # [S, 3]
    a = (dirs_in_world * dirs_in_world).sum(-1)  # [N]
    b = oc @ dirs_in_world.T  # [S, N]
    c = (oc * oc).sum(-1) - radii_m**2  # [S]
    disc = b * b - a * c[:, None]
    t = (-b - disc.clamp_min(0.0).sqrt()) / a
    hit = (disc >= 0) & (t > MIN_T)
    return torch.where(hit, t, torch.full_like(t, float("inf")))


def intersect_boxes(
    origin_in_world: Float[Tensor, "3"],
    dirs_in_world: Float[Tensor, "N 3"],
    box_from_world: Float[Tensor, "B 4 4"],
    half_extent_m: Float[Tensor, "B 3"],
) -> Float[Tensor, "B N"]:
    """Nearest front hit of each ray on each oriented box (slab method)."""
    rot = box_from_world[:, :3, :3]  # [B, 3, 3]
    origin_in_box = (rot @ origin_in_world + box_from_world[:, :3, 3])[:, None, :]  # [B, 1, 3]
    dirs_in_box = torch.einsum("bij,nj->bni", rot, dirs_in_world)  # [B, N, 3]
    inv = 1.0 / dirs_in_box
    half = half_extent_m[:, None, :]
    t1 = (-half - origin_in_box) * inv
    t2 = (half - origin_in_box) * inv
    t_near = torch.fmin(t1, t2).amax(-1)  # fmin/fmax ignore 0 * inf = NaN
    t_far = torch.fmax(t1, t2).amin(-1)
    hit = (t_near <= t_far) & (t_near > MIN_T)
    return torch.where(hit, t_near, torch.full_like(t_near, float("inf")))


def normals_in_object(
    points_in_object: Float[Tensor, "N 3"],
    kind: Int[Tensor, " N"],
    half_extent_m: Float[Tensor, "N 3"],
) -> Float[Tensor, "N 3"]:
    """Outward surface normal (inward for the room) at points on a primitive.

    ``half_extent_m`` holds a box's or room's half-extents and a sphere's
    radius in every column.
    """
    scaled = points_in_object / half_extent_m
    axis = scaled.abs().argmax(-1, keepdim=True)  # [N, 1]
    sign = torch.sign(torch.gather(scaled, 1, axis))
    sign = torch.where(kind[:, None] == ShapeKind.ROOM, -sign, sign)
    box_normal = torch.zeros_like(points_in_object).scatter_(1, axis, sign)
    sphere_normal = points_in_object / points_in_object.norm(dim=-1, keepdim=True).clamp_min(1e-9)
    return torch.where((kind == ShapeKind.SPHERE)[:, None], sphere_normal, box_normal)


def room_face(points_in_room: Float[Tensor, "N 3"], half_extent_m: Float[Tensor, "3"]) -> Int[Tensor, " N"]:
    """Face of the room a point lies on: ``2 axis + (coordinate > 0)``, i.e.
    0/1 = -x/+x wall, 2 = floor, 3 = ceiling, 4/5 = -z/+z wall."""
    scaled = points_in_room / half_extent_m
    axis = scaled.abs().argmax(-1)
    positive = torch.gather(scaled, 1, axis[:, None])[:, 0] > 0
    return 2 * axis + positive.long()
