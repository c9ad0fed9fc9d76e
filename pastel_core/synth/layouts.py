"""Scene shapes of the synthetic generator: where the walls, the look-at point,
the objects and the camera arc sit relative to each other.

* ``arc`` (the original shape): a handheld arc of 50-65 degrees at 2.7-3.2 m
  around a look-at point near the middle of an 8 x 3 x 8 m room; the far
  walls are 4-5 m behind the look-at point.
* ``room``: a room seen from inside near one wall. A 5.2 x 2.8 x 5.0 m room;
  the handheld camera stands 2.2-2.6 m from the look-at point, close to one
  wall, and pans over 10-20 degrees into the room, whose back wall, 0.8-1.1 m
  behind the look-at point, is the farthest surface (validation cameras
  10-15 degrees outside the pan). The spherical centre lands less than R in
  front of that wall, so in many frames, or all, no point lies R behind its
  depth.
* ``tabletop``: objects on a table pushed against a wall of a 6 x 3 x 6 m
  room, filmed from 1.4-1.8 m over 40-60 degrees; the wall is 0.6-0.8 m
  behind the look-at point; one moving object hovers over the table.
* ``orbit``: the camera orbits the objects at 1.8-2.3 m over 120-160 degrees
  in the 8 x 3 x 8 m room.

In ``room`` and ``tabletop`` the camera faces one of the four walls (the
arc's azimuth is snapped to the nearest wall normal, keeping 30% of its
offset), so the back wall is the farthest surface. A shape only moves things
around: every preset (size) has every shape.
"""

import math
from dataclasses import dataclass

import numpy as np

from pastel_core.synth.config import SceneShape, SynthConfig

#: Overrides of the preset's numbers per shape.
_CONFIG: dict[SceneShape, dict] = {
    SceneShape.ARC: {},
    SceneShape.ROOM: {"room_size_m": (5.2, 2.8, 5.0), "camera_radius_m": (2.2, 2.6), "arc_deg": (10.0, 20.0),
                      "val_offset_deg": (10.0, 15.0)},
    SceneShape.TABLETOP: {"room_size_m": (6.0, 3.0, 6.0), "camera_radius_m": (1.4, 1.8),
                          "camera_height_m": (1.15, 1.4), "arc_deg": (40.0, 60.0)},
    SceneShape.ORBIT: {"camera_radius_m": (1.8, 2.3), "arc_deg": (120.0, 160.0)},
}


def shaped_config(cfg: SynthConfig, shape: SceneShape | str) -> SynthConfig:
    """The preset's config with the shape's room size and camera ranges."""
    shape = SceneShape(shape)
    return cfg.model_copy(update={**_CONFIG[shape], "shape": shape})


@dataclass(frozen=True)
class Table:
    """A table (a box standing on the floor) and the height of its top."""

    centre_m: tuple[float, float, float]
    half_extent_m: tuple[float, float, float]

    @property
    def top_m(self) -> float:
        return 2.0 * self.half_extent_m[1]


@dataclass(frozen=True)
class Placement:
    """Where ``build_scene`` puts the look-at point and the objects."""

    camera_azimuth_rad: float  # direction from the look-at point towards the cameras (xz plane)
    lookat_m: tuple[float, float, float] | None  # None: drawn near the room's centre
    moving_height_m: tuple[float, float] = (0.55, 1.05)  # range of the moving objects' base height
    moving_reach: float = 1.0  # scale of the moving objects' lateral reach
    static_distance_m: tuple[float, float] = (1.35, 2.3)  # static objects: distance from the look-at point
    static_spread_rad: float = math.radians(100.0)  # ... and angle either side of the far direction
    table: Table | None = None  # tabletop: the static objects stand on it
    max_moving: int | None = None  # at most this many moving objects (None: the preset's range)


def _snap_to_wall(azimuth: float) -> tuple[float, float]:
    """(wall normal azimuth, camera azimuth): the nearest multiple of 90 degrees and 30% of the offset."""
    wall = round(azimuth / (math.pi / 2)) * (math.pi / 2)
    return wall, wall + 0.3 * (azimuth - wall)


def draw_placement(rng: np.random.Generator, shape: SceneShape, room_half_m: tuple[float, float, float],
                   azimuth: float) -> Placement:
    """The shape's placement; ``arc`` and ``orbit`` draw nothing here (the look-at point is drawn in
    ``build_scene``, as the original shape always did, so their scenes stay as they were)."""
    if shape in (SceneShape.ARC, SceneShape.ORBIT):
        return Placement(azimuth, None)
    wall, camera_azimuth = _snap_to_wall(azimuth)
    towards = np.array([math.cos(wall), 0.0, math.sin(wall)])  # from the back wall towards the cameras
    side = np.array([-towards[2], 0.0, towards[0]])
    along_x = abs(towards[0]) > 0.5
    depth_half = room_half_m[0] if along_x else room_half_m[2]
    if shape is SceneShape.ROOM:
        back = float(rng.uniform(0.8, 1.1))
        lookat = -towards * (depth_half - back) + side * rng.uniform(-0.3, 0.3)
        lookat[1] = rng.uniform(0.6, 0.9)
        return Placement(camera_azimuth, tuple(float(v) for v in lookat), static_distance_m=(0.6, 1.7),
                         static_spread_rad=math.radians(150.0))
    table_depth, table_height = float(rng.uniform(0.3, 0.35)), float(rng.uniform(0.36, 0.4))
    table_width = float(rng.uniform(0.55, 0.7))
    half = (table_depth, table_height, table_width) if along_x else (table_width, table_height, table_depth)
    centre = -towards * (depth_half - table_depth - 0.01) + side * rng.uniform(-0.3, 0.3)
    centre[1] = table_height
    table = Table(tuple(float(v) for v in centre), half)
    lookat = centre + towards * rng.uniform(0.3, 0.45)
    lookat[1] = table.top_m + rng.uniform(0.2, 0.3)
    return Placement(camera_azimuth, tuple(float(v) for v in lookat),
                     moving_height_m=(table.top_m + 0.45, table.top_m + 0.65), moving_reach=0.6, table=table,
                     max_moving=1)
