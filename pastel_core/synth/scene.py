"""Scene description of a synthetic capture, drawn from a seed: a textured
room, static objects on its floor and rigidly moving objects.

World frame: metres, y-up (``conventions.SYNTH_WORLD_UP``), floor at y = 0,
room centred on the y axis. Object index 0 is the room; objects ``1..K``
follow. Each object has its own frame (``<object>_from_world``) centred on
the primitive, in which its texture is evaluated. Time is the integer frame
index ``t = 0..T-1``; motions are smooth functions of ``u = t / (T - 1)``,
so every preset shows the same motion however many frames it has.
"""

import colorsys
import math
from dataclasses import asdict, dataclass

import numpy as np
import torch
from jaxtyping import Bool, Float, Int
from torch import Tensor

from pastel_core.geometry.se3 import axis_angle_to_rotmat, make_transform, se3_inverse
from pastel_core.synth.layouts import Placement, Table
from pastel_core.synth.shapes import ShapeKind
from pastel_core.synth.textures import Material, MaterialTable, make_lattice, odd_tile

_F64 = torch.float64
ROOM_FACES = ("wall_-x", "wall_+x", "floor", "ceiling", "wall_-z", "wall_+z")


@dataclass(frozen=True)
class RigidMotion:
    """Translation along a sum of sinusoids plus a rotation about a fixed axis."""

    base_m: tuple[float, float, float]
    amplitude_m: tuple[float, float, float]
    cycles: tuple[float, float, float]  # per clip, per axis
    phase_rad: tuple[float, float, float]
    axis: tuple[float, float, float]  # unit rotation axis, world frame
    total_angle_rad: float  # rotation over the whole clip
    initial_axis_angle: tuple[float, float, float]

    def world_from_object(self, u: Float[Tensor, " T"]) -> Float[Tensor, "T 4 4"]:
        u = u.to(_F64)[:, None]  # [T, 1]
        phase = 2.0 * math.pi * torch.tensor(self.cycles, dtype=_F64) * u + torch.tensor(self.phase_rad, dtype=_F64)
        position = torch.tensor(self.base_m, dtype=_F64) + torch.tensor(self.amplitude_m, dtype=_F64) * torch.sin(phase)
        spin = axis_angle_to_rotmat(torch.tensor(self.axis, dtype=_F64) * (self.total_angle_rad * u))  # [T, 3, 3]
        initial = axis_angle_to_rotmat(torch.tensor(self.initial_axis_angle, dtype=_F64))
        return make_transform(spin @ initial, position)


@dataclass(frozen=True)
class SceneObject:
    """A sphere or oriented box; static objects have a fixed pose."""

    name: str
    kind: ShapeKind
    half_extent_m: tuple[float, float, float]  # a sphere's radius thrice
    material: Material
    static_world_from_object: tuple[tuple[float, ...], ...] | None  # 4x4 rows
    motion: RigidMotion | None

    @property
    def moving(self) -> bool:
        return self.motion is not None

    @property
    def bound_radius_m(self) -> float:
        return float(np.linalg.norm(self.half_extent_m)) if self.kind == ShapeKind.BOX else self.half_extent_m[0]


@dataclass(frozen=True)
class SynthScene:
    """Geometry, materials and light of a scene; cameras live in ``cameras``."""

    room_half_extent_m: tuple[float, float, float]
    room_center_m: tuple[float, float, float]
    room_materials: tuple[Material, ...]  # one per face, ``ROOM_FACES`` order
    objects: tuple[SceneObject, ...]  # object index = position + 1
    lookat_m: tuple[float, float, float]
    key_light_dir: tuple[float, float, float]  # unit, towards the light
    fill_light_dir: tuple[float, float, float]
    ambient: float
    key_strength: float
    fill_strength: float
    num_frames: int
    lattice: Float[Tensor, "1 1 D D D"]

    @property
    def num_objects(self) -> int:
        """Room included."""
        return 1 + len(self.objects)

    def kinds(self) -> Int[Tensor, " K"]:
        return torch.tensor([int(ShapeKind.ROOM)] + [int(o.kind) for o in self.objects])

    def half_extents_m(self) -> Float[Tensor, "K 3"]:
        return torch.tensor([self.room_half_extent_m] + [o.half_extent_m for o in self.objects], dtype=torch.float32)

    def moving(self) -> Bool[Tensor, " K"]:
        return torch.tensor([False] + [o.moving for o in self.objects])

    def material_table(self) -> MaterialTable:
        """Rows: the six room faces, then objects 1..K (material ``5 + k``)."""
        return MaterialTable.stack(list(self.room_materials) + [o.material for o in self.objects])

    def world_from_object(self, time_ids: Int[Tensor, " T"]) -> Float[Tensor, "T K 4 4"]:
        """Poses of the room and every object at integer times, float64."""
        u = time_ids.to(_F64) / max(self.num_frames - 1, 1)
        room = make_transform(torch.eye(3, dtype=_F64), torch.tensor(self.room_center_m, dtype=_F64))
        poses = [room.expand(len(u), 4, 4)]
        for obj in self.objects:
            if obj.motion is not None:
                poses.append(obj.motion.world_from_object(u))
            else:
                poses.append(torch.tensor(obj.static_world_from_object, dtype=_F64).expand(len(u), 4, 4))
        return torch.stack(poses, dim=1)

    def object_from_world(self, time_ids: Int[Tensor, " T"]) -> Float[Tensor, "T K 4 4"]:
        return se3_inverse(self.world_from_object(time_ids))

    def room_bounds_m(self) -> tuple[Float[Tensor, "3"], Float[Tensor, "3"]]:
        center = torch.tensor(self.room_center_m, dtype=_F64)
        half = torch.tensor(self.room_half_extent_m, dtype=_F64)
        return center - half, center + half

    def describe(self) -> list[dict]:
        """Provenance: kind, pose or motion and material of the room faces and objects."""
        out = [
            {"name": f"room_{face}", "kind": "room", "moving": False, "material": m.name, "material_params": asdict(m)}
            for face, m in zip(ROOM_FACES, self.room_materials, strict=True)
        ]
        for obj in self.objects:
            entry = {
                "name": obj.name,
                "kind": obj.kind.name.lower(),
                "moving": obj.moving,
                "material": obj.material.name,
                "material_params": asdict(obj.material),
                "half_extent_m": [float(v) for v in obj.half_extent_m],
            }
            if obj.motion is not None:
                entry["motion"] = asdict(obj.motion)
            else:
                entry["world_from_object"] = [list(row) for row in obj.static_world_from_object]
            out.append(entry)
        return out


def _colours(rng: np.random.Generator) -> tuple[tuple[float, ...], tuple[float, ...]]:
    hue = rng.uniform(0.0, 1.0)
    dark = colorsys.hsv_to_rgb(hue, rng.uniform(0.35, 0.85), rng.uniform(0.25, 0.5))
    light = colorsys.hsv_to_rgb((hue + rng.uniform(0.08, 0.5)) % 1.0, rng.uniform(0.2, 0.7), rng.uniform(0.75, 0.98))
    return tuple(float(c) for c in dark), tuple(float(c) for c in light)


def _material(
    rng: np.random.Generator,
    name: str,
    tile_m: tuple[float, float, float],
    freq: tuple[float, float],
) -> Material:
    dark, light = _colours(rng)
    return Material(
        name=name,
        color_a_rgb=dark,
        color_b_rgb=light,
        noise_freq_per_m=float(rng.uniform(*freq)),
        noise_gain=float(rng.uniform(1.6, 2.4)),
        noise_offset_m=tuple(float(v) for v in rng.uniform(0.0, 50.0, 3)),
        tile_m=tile_m,
        checker_dark=float(rng.uniform(0.55, 0.72)),
        grout_frac=float(rng.uniform(0.03, 0.06)),
        grout_dark=0.35,
    )


def _room_materials(rng: np.random.Generator, half: tuple[float, float, float]) -> tuple[Material, ...]:
    out = []
    for face in ROOM_FACES:
        base = float(rng.uniform(0.4, 0.7))
        # Bricks on walls (flatter cells vertically), square tiles on floor and ceiling.
        target = (base, base, base) if face in ("floor", "ceiling") else (base * 1.6, base * 0.5, base * 1.6)
        tile = tuple(odd_tile(h, s) for h, s in zip(half, target, strict=True))
        out.append(_material(rng, f"{face}_tiles", tile, (1.5, 3.0)))
    return tuple(out)


def _moving_objects(rng: np.random.Generator, count: int, lookat: np.ndarray, placement: Placement,
                    room_half: tuple[float, float, float]) -> list[SceneObject]:
    objects: list[SceneObject] = []
    u = torch.linspace(0.0, 1.0, 65, dtype=_F64)
    centres: list[tuple[np.ndarray, float]] = []  # sampled paths [65, 3] and bounds of accepted objects
    lane0 = rng.uniform(0.0, 2.0 * math.pi)
    for k in range(count):
        for _ in range(200):
            kind = ShapeKind.SPHERE if rng.random() < 0.5 else ShapeKind.BOX
            half = (
                (float(rng.uniform(0.18, 0.3)),) * 3
                if kind == ShapeKind.SPHERE
                else tuple(float(v) for v in rng.uniform(0.12, 0.24, 3))
            )
            # One lane per object around the look-at point, so paths rarely cross.
            azimuth = lane0 + 2.0 * math.pi * k / count + rng.uniform(-0.4, 0.4)
            radius = placement.moving_reach * (rng.uniform(0.0, 0.4) if count == 1 else rng.uniform(0.45, 0.7))
            reach = placement.moving_reach * (0.4 if count == 1 else 0.25)
            base = lookat + np.array(
                [
                    radius * math.cos(azimuth),
                    rng.uniform(*placement.moving_height_m) - lookat[1],
                    radius * math.sin(azimuth),
                ]
            )
            axis = rng.normal(size=3)
            motion = RigidMotion(
                base_m=tuple(float(v) for v in base),
                amplitude_m=(
                    float(rng.uniform(0.5, 1.0) * reach),
                    float(rng.uniform(0.05, 0.15)),
                    float(rng.uniform(0.5, 1.0) * reach),
                ),
                cycles=tuple(float(v) for v in rng.uniform(0.4, 0.9, 3)),
                phase_rad=tuple(float(v) for v in rng.uniform(0.0, 2.0 * math.pi, 3)),
                axis=tuple(float(v) for v in axis / np.linalg.norm(axis)),
                total_angle_rad=float(rng.choice([-1.0, 1.0]) * rng.uniform(0.6, 1.2) * math.pi),
                initial_axis_angle=tuple(float(v) for v in rng.uniform(-math.pi, math.pi, 3) * 0.5),
            )
            path = motion.world_from_object(u)[:, :3, 3].numpy()
            bound = float(np.linalg.norm(half)) if kind == ShapeKind.BOX else half[0]
            floor = placement.table.top_m if placement.table is not None else 0.0
            if path[:, 1].min() - bound < floor + 0.05:
                continue
            if (np.abs(path[:, [0, 2]]).max(0) + bound > np.array(room_half)[[0, 2]] - 0.05).any():
                continue  # through a wall
            if any(np.linalg.norm(path - other, axis=-1).min() < bound + r + 0.08 for other, r in centres):
                continue
            tile = tuple(odd_tile(h, 0.12) for h in half) if kind == ShapeKind.BOX else (0.13, 0.13, 0.13)
            material = _material(rng, f"moving_{k}_{kind.name.lower()}", tile, (3.0, 6.0))
            objects.append(SceneObject(f"moving_{k}", kind, half, material, None, motion))
            centres.append((path, bound))
            break
        else:
            raise RuntimeError(f"could not place moving object {k} without collisions")
    return objects


def _static_objects(
    rng: np.random.Generator,
    count: int,
    lookat: np.ndarray,
    away_azimuth: float,
    room_half: tuple[float, float, float],
    avoid: list[tuple[np.ndarray, float]],
    placement: Placement,
) -> list[SceneObject]:
    objects: list[SceneObject] = []
    placed = list(avoid)  # (points [P, 3], bounding radius)
    for k in range(count):
        for _ in range(500):
            kind = (
                ShapeKind.BOX
                if k == 0
                else ShapeKind.SPHERE
                if k == 1
                else (ShapeKind.SPHERE if rng.random() < 0.4 else ShapeKind.BOX)
            )
            if kind == ShapeKind.SPHERE:
                radius = float(rng.uniform(0.22, 0.42))
                half, height = (radius,) * 3, radius
            else:
                half = (
                    float(rng.uniform(0.2, 0.42)),
                    float(rng.uniform(0.2, 0.55)),
                    float(rng.uniform(0.2, 0.42)),
                )
                height = half[1]
            azimuth = away_azimuth + rng.uniform(-1.0, 1.0) * placement.static_spread_rad
            dist = rng.uniform(*placement.static_distance_m)
            centre = lookat + np.array([dist * math.cos(azimuth), 0.0, dist * math.sin(azimuth)])
            centre[1] = height
            bound = float(np.linalg.norm(half)) if kind == ShapeKind.BOX else radius
            if max(abs(centre[0]), abs(centre[2])) + bound > min(room_half[0], room_half[2]) - 0.15:
                continue
            if any(np.linalg.norm(pts - centre, axis=-1).min() < bound + r + 0.08 for pts, r in placed):
                continue
            yaw = float(rng.uniform(0.0, math.pi))
            rot = axis_angle_to_rotmat(torch.tensor([0.0, yaw, 0.0], dtype=_F64))
            pose = make_transform(rot, torch.tensor(centre, dtype=_F64))
            tile = tuple(odd_tile(h, 0.16) for h in half) if kind == ShapeKind.BOX else (0.15, 0.15, 0.15)
            material = _material(rng, f"static_{k}_{kind.name.lower()}", tile, (2.5, 5.0))
            objects.append(SceneObject(f"static_{k}", kind, half, material, tuple(map(tuple, pose.tolist())), None))
            placed.append((centre[None], bound))
            break
        else:
            raise RuntimeError(f"could not place static object {k} without collisions")
    return objects


def _table_objects(rng: np.random.Generator, count: int, table: Table,
                   avoid: list[tuple[np.ndarray, float]]) -> list[SceneObject]:
    """The table (static object 0) and ``count - 1`` small boxes and spheres standing on its top."""
    top = table.top_m
    material = _material(rng, "static_0_table", tuple(odd_tile(h, 0.2) for h in table.half_extent_m), (2.0, 4.0))
    pose = make_transform(torch.eye(3, dtype=_F64), torch.tensor(table.centre_m, dtype=_F64))
    objects = [SceneObject("static_0", ShapeKind.BOX, table.half_extent_m, material,
                           tuple(map(tuple, pose.tolist())), None)]
    placed = list(avoid)
    for k in range(1, count):
        for _ in range(500):
            kind = ShapeKind.SPHERE if rng.random() < 0.4 else ShapeKind.BOX
            half = ((float(rng.uniform(0.07, 0.13)),) * 3 if kind == ShapeKind.SPHERE
                    else tuple(float(v) for v in rng.uniform(0.06, 0.14, 3)))
            room_for = [table.half_extent_m[i] - half[i] - 0.02 for i in (0, 2)]
            centre = np.array(table.centre_m) + np.array([rng.uniform(-room_for[0], room_for[0]), 0.0,
                                                          rng.uniform(-room_for[1], room_for[1])])
            centre[1] = top + half[1]
            bound = float(np.linalg.norm(half)) if kind == ShapeKind.BOX else half[0]
            if any(np.linalg.norm(pts - centre, axis=-1).min() < bound + r + 0.03 for pts, r in placed):
                continue
            tile = tuple(odd_tile(h, 0.08) for h in half) if kind == ShapeKind.BOX else (0.08, 0.08, 0.08)
            material = _material(rng, f"static_{k}_{kind.name.lower()}", tile, (4.0, 8.0))
            pose = make_transform(torch.eye(3, dtype=_F64), torch.tensor(centre, dtype=_F64))
            objects.append(SceneObject(f"static_{k}", kind, half, material, tuple(map(tuple, pose.tolist())), None))
            placed.append((centre[None], bound))
            break
        else:
            raise RuntimeError(f"could not place object {k} on the table without collisions")
    return objects


def build_scene(
    rng: np.random.Generator,
    *,
    room_size_m: tuple[float, float, float],
    num_frames: int,
    num_static: int,
    num_moving: int,
    placement: Placement,
    lattice_size: int,
) -> SynthScene:
    """Draw the room, objects and light. Static objects stand on the far side
    of the look-at point as seen from ``placement.camera_azimuth_rad`` (the
    direction, in the xz plane, from the look-at point towards the training
    cameras), or on the placement's table."""
    half = tuple(0.5 * float(s) for s in room_size_m)
    room_center = (0.0, half[1], 0.0)
    if placement.lookat_m is None:
        lookat = np.array([rng.uniform(-0.4, 0.4), rng.uniform(0.6, 0.9), rng.uniform(-0.4, 0.4)])
    else:
        lookat = np.array(placement.lookat_m)
    moving = _moving_objects(rng, num_moving, lookat, placement, half)
    u = torch.linspace(0.0, 1.0, 65, dtype=_F64)
    avoid = [(m.motion.world_from_object(u)[:, :3, 3].numpy(), m.bound_radius_m) for m in moving]
    if placement.table is not None:
        static = _table_objects(rng, num_static, placement.table, avoid)
    else:
        static = _static_objects(rng, num_static, lookat, placement.camera_azimuth_rad + math.pi, half, avoid,
                                 placement)
    light_azimuth = rng.uniform(0.0, 2.0 * math.pi)
    key = np.array([0.6 * math.cos(light_azimuth), 1.0, 0.6 * math.sin(light_azimuth)])
    fill = np.array([-key[0], 0.3, -key[2]])
    return SynthScene(
        room_half_extent_m=half,
        room_center_m=room_center,
        room_materials=_room_materials(rng, half),
        objects=tuple(static + moving),
        lookat_m=tuple(float(v) for v in lookat),
        key_light_dir=tuple(float(v) for v in key / np.linalg.norm(key)),
        fill_light_dir=tuple(float(v) for v in fill / np.linalg.norm(fill)),
        ambient=0.35,
        key_strength=0.55,
        fill_strength=0.25,
        num_frames=num_frames,
        lattice=make_lattice(rng, lattice_size),
    )
