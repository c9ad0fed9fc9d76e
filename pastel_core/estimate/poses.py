"""Camera poses (and intrinsics when unknown) by pycolmap structure from motion.

SIFT on the CPU, sequential matching for videos (``overlap`` neighbours, no
loop detection: the vocabulary tree would be downloaded) and exhaustive
matching for short clips, incremental mapping with a fixed seed; the largest
model is kept. Known intrinsics are fixed (PINHOLE), unknown ones are one
shared SIMPLE_PINHOLE camera refined by bundle adjustment (pastel has no lens
distortion). Measured on a textured synthetic clip: 24/24 frames registered,
ATE 1.0 cm over a 1.46 m path. The
scale is arbitrary (``scaled``/``metric_scale_from`` fix it from metric depth).

Small frames are upsampled by an integer factor before SIFT (``min_side_px``):
on the ``demo`` scene at 160x120 this takes the ATE from 1.9% to 0.3% of the
path and the per-frame rotation error from 0.14 to 0.04 degrees (x3), at 6x
the time (7 s -> 46 s for 48 frames).

One thread by default, because only then is a run reproducible: with two
threads the seed does not fix the result, and on the 16-frame ``demo`` clip
four runs gave an ATE of 0.3 to 1.5% of the path and a plane-sweep depth
abs-rel of 6 to 16%, where one thread gives 1.5% and 17% every time.

A clip of 100 frames or more is mapped from keyframes chosen by parallax, and
the frames between them are registered against that model by PnP
(``keyframes.py``): on a 200-frame synthetic clip at 360x480, SfM took 140 s
instead of 315 s at the same accuracy (docs/inputs.md).

Frames SfM leaves unregistered between registered ones get poses
interpolated (SLERP and linear) from their registered neighbours; fewer than
``min_registered_fraction`` registered frames, or none at all (a camera that
only rotates, too little texture), is a ``RegistrationError`` (a ``StageError``)
saying so.
"""

import contextlib
import dataclasses
import logging
import math
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
import torch
from pydantic import BaseModel, ConfigDict, Field

from pastel_core.errors import StageError
from pastel_core.estimate.keyframes import FrameFeatures, PnPFrame, register_by_pnp, select_keyframes
from pastel_core.fileio.images import write_png
from pastel_core.geometry.camera import scale_intrinsics
from pastel_core.geometry.se3 import interpolate_cam_from_world

log = logging.getLogger(__name__)


class RegistrationError(StageError):
    """Structure from motion registered no frame, or too few of them."""


class ColmapConfig(BaseModel):
    """pycolmap structure-from-motion settings."""

    model_config = ConfigDict(frozen=True, extra="forbid")
    exhaustive_max_frames: int = Field(40, ge=2, description="Match every pair up to this many frames, "
                                                             "else sequentially.")
    overlap: int = Field(8, ge=1, description="Sequential matching: neighbours matched per frame.")
    max_features: int = Field(4096, ge=256, description="SIFT features per frame.")
    min_registered_fraction: float = Field(0.6, gt=0, le=1, description="Fail when fewer frames register.")
    seed: int = Field(0, description="pycolmap's random seed (with one thread, runs are deterministic).")
    num_threads: int = Field(1, ge=1, description="CPU threads for extraction, matching and mapping (more are "
                                                  "faster, but then runs differ from one another).")
    init_min_tri_angle_deg: float = Field(16.0, gt=0, description="Smallest triangulation angle of the initial "
                                                                  "pair (COLMAP's 16; lower for slow videos).")
    init_min_inliers: int = Field(100, ge=15, description="Inlier matches the initial pair needs (COLMAP's 100).")
    min_side_px: int = Field(480, ge=0, description="Upsample smaller frames (bicubic, integer factor) until "
                                                    "their longer side reaches this (0 = never).")
    keyframe_min_frames: int = Field(100, ge=2, description="Clips of at least this many frames, matched "
                                                            "sequentially, are mapped from keyframes ...")
    keyframe_parallax: float = Field(0.01, ge=0, description="... this far apart in parallax (a fraction of the "
                                                             "longer side), the other frames registered by PnP "
                                                             "(keyframes.py; 0 = map every frame).")
    keyframe_max_gap: int = Field(4, ge=1, description="... or this many frames apart (overlap when that is "
                                                       "smaller: the frames between need matches to them).")
    keyframe_min_inliers: int = Field(100, ge=15, description="... and a keyframe shares at least this many "
                                                              "verified matches with the next.")
    pnp_min_inliers: int = Field(30, ge=6, description="A frame between keyframes is registered with at least "
                                                       "this many PnP inliers (COLMAP's 30) ...")
    pnp_min_inlier_ratio: float = Field(0.25, gt=0, le=1, description="... that are at least this fraction of "
                                                                      "its correspondences (COLMAP's 0.25).")


@dataclass(frozen=True)
class PoseResult:
    cam_from_world: np.ndarray  # [N, 4, 4] float64, OpenCV axes, SfM units
    intrinsics: np.ndarray  # [N, 3, 3] float64, pixel centres at 0
    registered: np.ndarray  # [N] bool
    mapped: np.ndarray  # [N] bool: registered by incremental mapping (the rest of ``registered`` by PnP)
    sparse: list[tuple[np.ndarray, np.ndarray]]  # per frame (uv [M, 2] pixel centres at 0, z [M] SfM units)
    num_points: int
    reprojection_px: float
    seconds: float

    @property
    def num_registered(self) -> int:
        return int(self.registered.sum())

    @property
    def num_pnp(self) -> int:
        return int((self.registered & ~self.mapped).sum())

    def metric_scale_from(self, depth_m: np.ndarray) -> float:
        """Median of metric depth over SfM depth at the registered frames' sparse points."""
        ratios = []
        for i, (uv, z) in enumerate(self.sparse):
            if not self.registered[i] or not len(z):
                continue
            col = np.clip(np.round(uv[:, 0]).astype(int), 0, depth_m.shape[2] - 1)
            row = np.clip(np.round(uv[:, 1]).astype(int), 0, depth_m.shape[1] - 1)
            d = depth_m[i][row, col]
            ok = (d > 0) & (z > 0)
            ratios.append(d[ok] / z[ok])
        values = np.concatenate(ratios) if ratios else np.zeros(0)
        if not len(values):
            raise StageError("no sparse SfM point falls on valid dataset depth: cannot fix the SfM scale")
        return float(np.median(values))

    def median_sparse_depth(self) -> float:
        z = np.concatenate([z for (_, z), ok in zip(self.sparse, self.registered, strict=True) if ok and len(z)])
        return float(np.median(z[z > 0]))

    def scaled(self, scale: float) -> np.ndarray:
        out = self.cam_from_world.copy()
        out[:, :3, 3] *= scale
        return out


def _fill_unregistered(poses: np.ndarray, registered: np.ndarray) -> np.ndarray:
    idx = np.flatnonzero(registered)
    out = poses.copy()
    for i in np.flatnonzero(~registered):
        before, after = idx[idx < i], idx[idx > i]
        if not len(before) or not len(after):
            out[i] = poses[before[-1] if len(before) else after[0]]
            continue
        a, b = before[-1], after[0]
        theta = torch.tensor([(i - a) / (b - a)], dtype=torch.float64)
        out[i] = interpolate_cam_from_world(torch.from_numpy(poses[a]), torch.from_numpy(poses[b]), theta)[0].numpy()
    return out


def estimate_poses(rgb: np.ndarray, known_K: np.ndarray | None, cfg: ColmapConfig, name: str = "scene",
                   moving: np.ndarray | None = None) -> PoseResult:
    """SfM over frames ``rgb [N, H, W, 3]`` (uint8); ``known_K [N, 3, 3]`` fixes the intrinsics; ``moving
    [N, H, W]`` (True = moving object) keeps SIFT features off the dynamic regions (COLMAP image masks)."""
    import pycolmap

    start = time.perf_counter()
    count, height, width = rgb.shape[:3]
    up = max(1, -(-cfg.min_side_px // max(height, width))) if cfg.min_side_px else 1
    if up > 1:
        size = (width * up, height * up)
        rgb = np.stack([cv2.resize(np.asarray(frame), size, interpolation=cv2.INTER_CUBIC) for frame in rgb])
        if moving is not None:
            moving = np.stack([cv2.resize(np.asarray(m, np.uint8), size, interpolation=cv2.INTER_NEAREST) > 0
                               for m in moving])
        known_K = None if known_K is None else scale_intrinsics(torch.from_numpy(known_K), 1.0 / up).numpy()
    quiet = pycolmap.logging.minloglevel
    pycolmap.logging.minloglevel = max(quiet, 1)  # glog INFO is thousands of lines; warnings still show
    try:
        rec, pnp = _reconstruct(pycolmap, rgb, known_K, cfg, name, moving)
    finally:
        pycolmap.logging.minloglevel = quiet
    result = _result(rec, pnp, count, known_K, cfg, name, time.perf_counter() - start)
    if up == 1:
        return result
    return dataclasses.replace(
        result, intrinsics=scale_intrinsics(torch.from_numpy(result.intrinsics), float(up)).numpy(),
        sparse=[((uv + 0.5) / up - 0.5, z) for uv, z in result.sparse])


def _reconstruct(pycolmap, rgb: np.ndarray, known_K: np.ndarray | None, cfg: ColmapConfig, name: str,
                 moving: np.ndarray | None):
    """The largest model of the frames (of their keyframes for a long clip), and the frames between keyframes
    registered by PnP against it."""
    count = len(rgb)
    sequential = count > cfg.exhaustive_max_frames
    keyframing = sequential and cfg.keyframe_parallax > 0 and count >= cfg.keyframe_min_frames
    with tempfile.TemporaryDirectory(prefix="pastel-colmap-") as tmp:
        tmp = Path(tmp)
        images, database = tmp / "images", tmp / "database.db"
        names = [f"{i:05d}.png" for i in range(count)]
        pycolmap.set_random_seed(cfg.seed)
        _extract(pycolmap, rgb, known_K, cfg, moving, tmp, names)
        matching = pycolmap.FeatureMatchingOptions()
        matching.num_threads = cfg.num_threads
        if not sequential:
            pycolmap.match_exhaustive(database, matching_options=matching, device=pycolmap.Device.cpu)
        else:
            pairing = pycolmap.SequentialPairingOptions()
            pairing.overlap = cfg.overlap
            pairing.loop_detection = False
            # COLMAP's default pairs frames 1, 2, 4, ... 2^(overlap - 1) apart; keyframes need every frame
            # matched with each of its overlap neighbours (the parallax to the last keyframe, PnP against both)
            pairing.quadratic_overlap = not keyframing
            pycolmap.match_sequential(database, matching_options=matching, pairing_options=pairing,
                                      device=pycolmap.Device.cpu)
        options = _mapping_options(pycolmap, cfg, known_K is not None)
        if keyframing:
            with _open(pycolmap, database) as db:
                features = FrameFeatures.read(db, names)
                keys = select_keyframes(features, db, count, max(rgb.shape[1:3]), cfg.keyframe_parallax,
                                        min(cfg.keyframe_max_gap, cfg.overlap), cfg.keyframe_min_inliers)
            options.image_names = [names[i] for i in keys]
            log.info("colmap %s: mapping %d keyframes of %d frames", name, len(keys), count)
        (tmp / "sparse").mkdir()
        models = pycolmap.incremental_mapping(database, images, tmp / "sparse", options)
        if not models:
            raise RegistrationError(f"scene {name}: structure from motion registered no frame of {count} (a "
                                    "camera that only rotates, too little texture, or too little overlap between "
                                    "frames)")
        rec = max(models.values(), key=lambda r: r.num_reg_images())
        if not keyframing:
            return rec, {}
        with _open(pycolmap, database) as db:
            return rec, register_by_pnp(pycolmap, rec, features, db, names, cfg.overlap, cfg.pnp_min_inliers,
                                        cfg.pnp_min_inlier_ratio, cfg.seed)


def _extract(pycolmap, rgb: np.ndarray, known_K: np.ndarray | None, cfg: ColmapConfig, moving: np.ndarray | None,
             tmp: Path, names: list[str]) -> None:
    """SIFT features of every frame into ``tmp/database.db``, off the ``moving`` regions."""
    for i, file in enumerate(names):
        write_png(tmp / "images" / file, np.asarray(rgb[i]))
    reader = pycolmap.ImageReaderOptions()
    if moving is not None:  # COLMAP ignores features where the mask image is 0 (black)
        for i, file in enumerate(names):
            write_png(tmp / "masks" / f"{file}.png", np.where(moving[i], 0, 255).astype(np.uint8))
        reader.mask_path = str(tmp / "masks")
    if known_K is not None:
        K = known_K[0]  # one camera: COLMAP's principal point is corner-origin
        reader.camera_model = "PINHOLE"
        reader.camera_params = f"{K[0, 0]},{K[1, 1]},{K[0, 2] + 0.5},{K[1, 2] + 0.5}"
    else:
        reader.camera_model = "SIMPLE_PINHOLE"
    extraction = pycolmap.FeatureExtractionOptions()
    extraction.num_threads = cfg.num_threads
    extraction.sift.max_num_features = cfg.max_features
    pycolmap.extract_features(tmp / "database.db", tmp / "images", camera_mode=pycolmap.CameraMode.SINGLE,
                              reader_options=reader, extraction_options=extraction, device=pycolmap.Device.cpu)


def _mapping_options(pycolmap, cfg: ColmapConfig, known_intrinsics: bool):
    options = pycolmap.IncrementalPipelineOptions()
    options.num_threads = cfg.num_threads
    options.random_seed = cfg.seed
    options.mapper.random_seed = cfg.seed
    options.mapper.init_min_tri_angle = cfg.init_min_tri_angle_deg
    options.mapper.init_min_num_inliers = cfg.init_min_inliers
    if known_intrinsics:
        options.ba_refine_focal_length = False
        options.ba_refine_principal_point = False
    options.ba_refine_extra_params = False
    return options


@contextlib.contextmanager
def _open(pycolmap, path: Path):
    database = pycolmap.Database.open(path)
    try:
        yield database
    finally:
        database.close()


def _result(rec, pnp: dict[int, PnPFrame], count: int, known_K: np.ndarray | None, cfg: ColmapConfig, name: str,
            seconds: float) -> PoseResult:
    names = [f"{i:05d}.png" for i in range(count)]
    registered = np.zeros(count, bool)
    poses = np.tile(np.eye(4), (count, 1, 1))
    sparse: list[tuple[np.ndarray, np.ndarray]] = [(np.zeros((0, 2)), np.zeros(0))] * count
    camera = next(iter(rec.cameras.values()))
    K_est = np.asarray(camera.calibration_matrix(), np.float64).copy()
    K_est[0, 2] -= 0.5
    K_est[1, 2] -= 0.5
    for image in rec.images.values():
        if not image.has_pose:
            continue
        i = names.index(image.name)
        registered[i] = True
        poses[i, :3, :] = np.asarray(image.cam_from_world().matrix())
        xyz = np.array([rec.points3D[p.point3D_id].xyz for p in image.points2D if p.has_point3D()]).reshape(-1, 3)
        uv = np.array([p.xy for p in image.points2D if p.has_point3D()]).reshape(-1, 2) - 0.5
        z = (xyz @ poses[i, :3, :3].T + poses[i, :3, 3])[:, 2] if len(xyz) else np.zeros(0)
        sparse[i] = (uv, z)
    mapped = registered.copy()
    for i, frame in pnp.items():
        registered[i] = True
        poses[i, :3, :] = frame.cam_from_world
        sparse[i] = (frame.uv - 0.5, (frame.xyz @ frame.cam_from_world[:, :3].T + frame.cam_from_world[:, 3])[:, 2])
    fraction = registered.mean()
    if fraction < cfg.min_registered_fraction:
        raise RegistrationError(f"scene {name}: structure from motion registered {registered.sum()} of {count} "
                                f"frames (< {cfg.min_registered_fraction:.0%}); the camera may only rotate, or the "
                                "frames have too little texture or overlap")
    poses = _fill_unregistered(poses, registered)
    K_all = np.repeat((known_K[:1] if known_K is not None else K_est[None]), count, axis=0)
    errors = [pt.error for pt in rec.points3D.values()]
    result = PoseResult(cam_from_world=poses, intrinsics=K_all, registered=registered, mapped=mapped, sparse=sparse,
                        num_points=len(rec.points3D), reprojection_px=float(np.mean(errors)) if errors else math.nan,
                        seconds=seconds)
    log.info("colmap %s: %d/%d frames (%d by PnP), %d points, %.2f px, %.1f s", name, result.num_registered, count,
             result.num_pnp, result.num_points, result.reprojection_px, result.seconds)
    return result
