"""Presets of the synthetic scene generator: image size, frame counts, scene
layout ranges and render settings. Lengths in metres, angles in degrees."""

import enum

from pydantic import BaseModel, ConfigDict, Field, model_validator


class SynthPreset(enum.Enum):
    """Named sizes of a synthetic scene."""

    TINY = "tiny"  # tests: seconds
    DEMO = "demo"  # a quick look
    BENCH = "bench"  # DyCheck-iPhone-like portrait frames


class SceneShape(enum.StrEnum):
    """Where walls, objects and cameras sit (``synth.layouts``); every preset has every shape."""

    ARC = "arc"  # a handheld arc around the middle of a large room
    ROOM = "room"  # a room seen from inside near one wall; the back wall is the farthest surface
    TABLETOP = "tabletop"  # objects on a table against a wall
    ORBIT = "orbit"  # the camera orbits the objects over 120-160 degrees


class SynthConfig(BaseModel):
    """All numbers of one synthetic scene except the seed."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    width_px: int = Field(..., ge=8, description="1x image width in pixels; must be even.")
    height_px: int = Field(..., ge=8, description="1x image height in pixels; must be even.")
    num_train_frames: int = Field(..., ge=2, description="Training frames T (camera 0, t = 0..T-1).")
    val_time_stride: int = Field(..., ge=1, description="Validation cameras render every n-th time step.")
    num_beyond_cameras: int = Field(..., ge=1, description="Static 'beyond' cameras (ids 3, 4, ...).")
    num_beyond_times: int = Field(..., ge=1, description="Time steps each beyond camera renders.")
    supersample: int = Field(..., ge=1, le=4, description="Colour samples per pixel axis (2 = 2x2).")
    min_static_objects: int = Field(..., ge=3, description="Fewest static objects on the floor.")
    max_static_objects: int = Field(..., ge=3, description="Most static objects on the floor.")
    min_moving_objects: int = Field(..., ge=1, description="Fewest rigidly moving objects.")
    max_moving_objects: int = Field(..., ge=1, le=3, description="Most rigidly moving objects.")
    room_size_m: tuple[float, float, float] = Field(..., description="Room extent along world x, y (height), z.")
    focal_over_width: float = Field(..., gt=0.5, lt=2.0, description="Focal length as a fraction of the width.")
    camera_radius_m: tuple[float, float] = Field(
        ..., description="Range of the training arc's radius around the look-at point."
    )
    camera_height_m: tuple[float, float] = Field(
        ..., description="Range of the training cameras' height above the floor."
    )
    arc_deg: tuple[float, float] = Field(..., description="Range of the training arc's angular extent.")
    val_offset_deg: tuple[float, float] = Field(
        ..., description="Range of how far the val cameras sit outside the arc."
    )
    beyond_yaw_deg: tuple[float, float] = Field(
        ..., description="Range of the beyond cameras' yaw away from the look-at direction."
    )
    jitter_position_m: float = Field(..., ge=0.0, description="Amplitude of the handheld position jitter.")
    jitter_look_m: float = Field(..., ge=0.0, description="Amplitude of the handheld look-at jitter.")
    jitter_roll_deg: float = Field(..., ge=0.0, description="Amplitude of the handheld roll jitter.")
    noise_octaves: int = Field(..., ge=1, le=6, description="Octaves of the value-noise textures.")
    lattice_size: int = Field(..., ge=8, le=128, description="Period of the noise lattice in cells.")
    covisible_rel_tol: float = Field(
        ..., gt=0.0, lt=0.2, description="Relative z tolerance for a training frame to see a point."
    )
    fps: float = Field(..., gt=0.0, description="Frame rate written to extra.json.")
    chunk_rays: int = Field(..., ge=1024, description="Rays cast per chunk (bounds memory).")
    shape: SceneShape = Field(SceneShape.ARC, description="Scene shape (``synth.layouts.shaped_config``).")

    @model_validator(mode="after")
    def _check(self) -> "SynthConfig":
        if self.width_px % 2 or self.height_px % 2:
            raise ValueError(f"image size {self.width_px}x{self.height_px} but expected even sizes")
        if self.min_static_objects > self.max_static_objects:
            raise ValueError(f"static objects {self.min_static_objects}..{self.max_static_objects} is empty")
        if self.min_moving_objects > self.max_moving_objects:
            raise ValueError(f"moving objects {self.min_moving_objects}..{self.max_moving_objects} is empty")
        for name in (
            "camera_radius_m",
            "camera_height_m",
            "arc_deg",
            "val_offset_deg",
            "beyond_yaw_deg",
        ):
            lo, hi = getattr(self, name)
            if lo > hi:
                raise ValueError(f"{name}=({lo}, {hi}) but expected lo <= hi")
        return self


_COMMON = dict(
    min_static_objects=3,
    max_static_objects=5,
    room_size_m=(8.0, 3.0, 8.0),
    focal_over_width=0.95,
    camera_radius_m=(2.7, 3.2),
    camera_height_m=(1.4, 1.7),
    arc_deg=(50.0, 65.0),
    val_offset_deg=(20.0, 25.0),
    beyond_yaw_deg=(50.0, 75.0),  # partly beyond the training coverage: 20-85% unseen
    jitter_position_m=0.03,
    jitter_look_m=0.05,
    jitter_roll_deg=1.0,
    noise_octaves=3,
    lattice_size=32,
    covisible_rel_tol=0.015,
    fps=30.0,
    chunk_rays=1 << 17,
)

presets: dict[SynthPreset, SynthConfig] = {
    SynthPreset.TINY: SynthConfig(
        width_px=64,
        height_px=48,
        num_train_frames=12,
        val_time_stride=2,
        num_beyond_cameras=2,
        num_beyond_times=2,
        supersample=2,
        min_moving_objects=1,
        max_moving_objects=1,
        **_COMMON,
    ),
    SynthPreset.DEMO: SynthConfig(
        width_px=160,
        height_px=120,
        num_train_frames=48,
        val_time_stride=2,
        num_beyond_cameras=2,
        num_beyond_times=4,
        supersample=2,
        min_moving_objects=1,
        max_moving_objects=3,
        **_COMMON,
    ),
    SynthPreset.BENCH: SynthConfig(
        width_px=360,
        height_px=480,
        num_train_frames=200,
        val_time_stride=2,
        num_beyond_cameras=2,
        num_beyond_times=4,
        supersample=1,
        min_moving_objects=1,
        max_moving_objects=3,
        **_COMMON,
    ),
}
