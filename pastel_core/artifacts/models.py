"""Artifact manifests: what each stage produced, where its files are, and
their frame, shape, dtype and units.

Every model is frozen with ``extra="forbid"`` and carries ``schema_version``;
arrays never travel between stages, only ``ArtifactRef``s to files in the
content-addressed store (``pastel_core/fileio/store.py``).
"""

import enum
from typing import Literal

import torch
from pydantic import BaseModel, ConfigDict, Field, model_validator

_FROZEN = ConfigDict(frozen=True, extra="forbid")


class MediaType(enum.StrEnum):
    NPY = "npy"
    NPZ = "npz"
    PNG = "png"
    EXR = "exr"
    PLY = "ply"
    JSON = "json"
    MP4 = "mp4"
    MKV = "mkv"


class ArtifactRef(BaseModel):
    """A file in the store, identified by its content."""

    model_config = _FROZEN
    path: str = Field(pattern=r"^objects/[0-9a-f]{2}/[0-9a-f]{64}\.[a-z0-9]{2,4}$",
                      description="Path relative to the store root (POSIX), objects/<sha[:2]>/<sha>.<ext>: "
                                  "nothing outside the store can be named.")
    sha256: str = Field(pattern=r"^[0-9a-f]{64}$", description="SHA-256 of the file's bytes, checked on read.")
    size_bytes: int = Field(ge=0, description="File size in bytes.")
    media_type: MediaType = Field(description="File format.")
    shape: tuple[int, ...] | None = Field(None, description="Array shape, when the file holds one array.")
    dtype: str | None = Field(None, description="Array dtype (numpy name), when the file holds one array.")
    meaning: str = Field("", description="What the data is: frame, axes order, units.")

    @model_validator(mode="after")
    def _path_is_the_content_address(self) -> "ArtifactRef":
        expected = f"objects/{self.sha256[:2]}/{self.sha256}.{self.media_type.value}"
        if self.path != expected:
            raise ValueError(f"path {self.path!r} is not the content address {expected!r} of this file")
        return self


class Sim3(BaseModel):
    """A similarity transform ``b_from_a``: ``x_b = scale * R x_a + t``."""

    model_config = _FROZEN
    scale: float = Field(gt=0, description="Uniform scale s.")
    rotation: tuple[tuple[float, float, float], tuple[float, float, float], tuple[float, float, float]] = Field(
        ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0)), description="Rotation R, row-major."
    )
    translation: tuple[float, float, float] = Field((0.0, 0.0, 0.0), description="Translation t.")

    def matrix(self) -> torch.Tensor:
        """The 4x4 float64 matrix ``[[s R, t], [0, 1]]``."""
        out = torch.eye(4, dtype=torch.float64)
        out[:3, :3] = self.scale * torch.tensor(self.rotation, dtype=torch.float64)
        out[:3, 3] = torch.tensor(self.translation, dtype=torch.float64)
        return out


class SceneKind(enum.StrEnum):
    DYCHECK = "dycheck"
    KUBRIC4D = "kubric4d"
    NSFF = "nsff"
    VIDEO = "video"
    IMAGES = "images"
    TRANSFORMS = "transforms"
    COLMAP = "colmap"


class SceneSource(BaseModel):
    """A scene folder on disk and a digest of its content (the cache key)."""

    model_config = _FROZEN
    schema_version: Literal[1] = 1
    kind: SceneKind = Field(description="Dataset layout of the folder.")
    name: str = Field(description="Scene name (the folder name).")
    root: str = Field(description="Absolute path of the scene folder.")
    fingerprint: str = Field(pattern=r"^[0-9a-f]{64}$",
                             description="SHA-256 over relative paths, sizes and bytes of every file.")
    num_files: int = Field(ge=0, description="Files covered by the fingerprint.")
    total_bytes: int = Field(ge=0, description="Bytes covered by the fingerprint.")


class SplitArtifact(BaseModel):
    """One split of a scene (train, val, beyond or holdout) in pastel's conventions."""

    model_config = _FROZEN
    name: str = Field(description="Split name: train, val, beyond, or holdout (input frames held out of "
                                  "training, evaluation/holdout.py).")
    item_ids: tuple[str, ...] = Field(description="Dataset frame names, in array order.")
    time_ids: tuple[int, ...] = Field(description="Integer time index t of each frame.")
    camera_ids: tuple[int, ...] = Field(description="Physical camera of each frame (DyCheck: 0 train, 1-2 val).")
    width: int = Field(gt=0, description="Image width in pixels at the scene's factor.")
    height: int = Field(gt=0, description="Image height in pixels at the scene's factor.")
    cam_from_world: ArtifactRef | None = Field(
        None, description="npy float64 [N, 4, 4], OpenCV axes, world in metres (scene units when the scene's "
                          "metric_scale is false); None until the estimate stage when the dataset has none.")
    intrinsics: ArtifactRef | None = Field(
        None, description="npy float64 [N, 3, 3], pixels at the scene's factor, centre origin; None until "
                          "estimated.")
    rgb: ArtifactRef | None = Field(None, description="npy uint8 [N, H, W, 3], RGB as captured.")
    depth_m: ArtifactRef | None = Field(None, description="npy float32 [N, H, W], z-depth in metres, 0 = invalid.")
    dynamic_mask: ArtifactRef | None = Field(None, description="npy bool [N, H, W], True = moving object.")
    covisible: ArtifactRef | None = Field(None, description="npy bool [N, H, W], True = covisible with training views.")
    unseen: ArtifactRef | None = Field(None, description="npy bool [N, H, W], True = surface no training frame saw.")

    @property
    def num_frames(self) -> int:
        return len(self.item_ids)

    def nearest_frame(self, t: int) -> int:
        """Index of the frame whose time is nearest to ``t`` (the first of a tie)."""
        return min(range(len(self.time_ids)), key=lambda i: abs(self.time_ids[i] - t))

    def frame_position(self, t: int) -> float:
        """Where time ``t`` falls among the split's frames: the index of a frame at ``t``; between two frames
        (times increasing), the fraction of the way from one to the next; else the nearest frame's index."""
        if t in self.time_ids:
            return float(self.time_ids.index(t))
        times = self.time_ids
        if all(a < b for a, b in zip(times, times[1:], strict=False)) and times[0] < t < times[-1]:
            hi = next(i for i, s in enumerate(times) if s > t)
            return hi - 1 + (t - times[hi - 1]) / (times[hi] - times[hi - 1])
        return float(self.nearest_frame(t))


class IngestStats(BaseModel):
    """Counts and fractions measured while ingesting."""

    model_config = _FROZEN
    num_train: int = Field(ge=0, description="Training frames ingested.")
    num_val: int = Field(ge=0, description="Validation frames ingested.")
    num_beyond: int = Field(ge=0, description="Beyond-view frames ingested (synthetic scenes only).")
    num_holdout: int = Field(0, ge=0, description="Input frames held out of training for evaluation (the "
                                                  "holdout protocol; moved out of num_train).")
    depth_valid_fraction: float | None = Field(None, ge=0, le=1,
                                               description="Fraction of training pixels with depth.")
    dynamic_fraction: float | None = Field(None, ge=0, le=1,
                                           description="Fraction of training pixels on moving objects.")


class CameraCheck(BaseModel):
    """The residual-flow self-check of estimated cameras (``estimate/selfcheck.py``): measured optical flow
    against the flow the cameras and depth imply, on static pixels, between neighbouring frames."""

    model_config = _FROZEN
    residual_px: tuple[float | None, ...] = Field(
        description="Per input frame, in time order: the median residual (pixels) over its usable static "
                    "pixels; None where too few were usable.")
    median_px: float | None = Field(description="Median over frames (pixels); None when no frame has one.")
    relative: float | None = Field(description="median_px over the image's longer side.")
    max_relative: float = Field(gt=0, description="Above this relative residual the cameras are not trusted.")
    used_fraction: float = Field(ge=0, le=1, description="Mean fraction of pixels the residual was measured on "
                                                         "(static, valid depth, flow consistent both ways).")
    min_used_fraction: float = Field(ge=0, le=1, description="Below this used fraction the cameras are not "
                                                             "trusted: they explain too little of the frames.")
    trusted: bool = Field(description="relative <= max_relative and used_fraction >= min_used_fraction.")

    @property
    def summary(self) -> str:
        """One line for the report page, the log and a dataset job's summary."""
        if self.median_px is None:
            return f"NOT TRUSTED: no static pixel to measure the residual flow on ({self.used_fraction:.0%} usable)"
        figure = (f"residual flow {self.median_px:.2f} px ({self.relative:.2%} of the longer side, limit "
                  f"{self.max_relative:.2%}) on {self.used_fraction:.0%} of the pixels (at least "
                  f"{self.min_used_fraction:.0%})")
        return ("trusted: " if self.trusted else "NOT TRUSTED: ") + figure


class FocalVerdict(BaseModel):
    """The checks of a self-calibrated focal length (``estimate/focal.py``)."""

    model_config = _FROZEN
    focal_px: float = Field(gt=0, description="The whole clip's self-calibrated focal length, pixels.")
    fov_deg: float = Field(description="Its horizontal field of view.")
    plausible: bool = Field(description="The field of view lies in the plausible range.")
    subsets_px: tuple[float | None, ...] = Field(description="The even and the odd frames' own focal lengths; None "
                                                             "where a subset could not be reconstructed.")
    spread: float | None = Field(description="Largest relative difference of a subset's focal length from the "
                                             "whole clip's; None without both.")
    confident: bool = Field(description="Plausible, and both subsets agree within max_spread.")
    reason: str = Field(description="Why it is or is not confident, in words.")
    used: str = Field(description="What the cameras use: 'self-calibrated', or the fallback field of view.")


class SceneArtifact(BaseModel):
    """A validated scene in pastel's conventions: the ingest stage's output (with what the dataset
    lacks left ``None``) and, complete, the estimate stage's."""

    model_config = _FROZEN
    schema_version: Literal[2] = 2
    source: SceneSource
    factor: int = Field(ge=1, description="Image downscale factor relative to the dataset's 1x (DyCheck: 2).")
    fps: float = Field(gt=0, description="Frame rate of the capture.")
    world_up: tuple[float, float, float] | None = Field(
        description="Unit up vector in world coordinates; None = not known (estimated from the cameras).")
    normalized_from_world: Sim3 = Field(
        description="The dataset's normalisation (DyCheck scene.json), recorded, not applied.")
    near_m: float | None = Field(gt=0, description="Near plane in world metres, when the dataset gives one.")
    far_m: float | None = Field(gt=0, description="Far plane in world metres, when the dataset gives one.")
    metric_scale: bool = Field(True, description="False when poses and depth are in arbitrary scene units "
                                                 "(structure from motion without metric depth).")
    estimated: dict[str, str] = Field(default_factory=dict,
                                      description="Quantity -> backend for what the estimate stage computed "
                                                  "(poses, intrinsics, depth, dynamic_mask); empty = all "
                                                  "from the dataset.")
    poses_method: Literal["dataset", "colmap", "rotation_only"] | None = Field(
        None, description="Where the training cameras came from: the dataset's files, pycolmap SfM, or the "
                          "rotation-only fallback; None = not yet estimated (the ingest of a layout without them).")
    registered_fraction: float | None = Field(
        None, ge=0, le=1, description="Fraction of the input frames SfM registered itself, mapped as keyframes or "
                                      "by PnP against their model (the rest interpolated between registered "
                                      "neighbours; 0 under the rotation-only fallback); None when SfM did not "
                                      "run.")
    fov_hint_deg: float | None = Field(None, description="The user's horizontal field of view (ingest.casual.fov_deg): "
                                                       "the focal length used when self-calibration is not "
                                                       "confident.")
    focal_check: FocalVerdict | None = Field(None, description="The checks of a self-calibrated focal length; None "
                                                               "when the intrinsics were known.")
    camera_check: CameraCheck | None = Field(
        None, description="The residual-flow self-check of the cameras, when the estimate stage estimated poses "
                          "or depth.")
    splits: dict[str, SplitArtifact] = Field(description="Splits by name; 'train' always present.")
    stats: IngestStats

    def refs(self) -> list[ArtifactRef]:
        """Every file this manifest points to."""
        out: list[ArtifactRef] = []
        for split in self.splits.values():
            for name in ("cam_from_world", "intrinsics", "rgb", "depth_m", "dynamic_mask", "covisible", "unseen"):
                ref = getattr(split, name)
                if ref is not None:
                    out.append(ref)
        return out
