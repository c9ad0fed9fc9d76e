"""Generate a synthetic dynamic scene in the DyCheck iPhone layout.

``generate_scene(out_dir, "tiny", seed)`` draws a scene from the seed, renders
the training arc (camera 0), the two static validation cameras (1, 2) and the
"beyond" cameras (3, ...), computes 2x covisibility and unseen masks against
the training frames, and writes everything through ``fileio.dycheck_writer``
into a staging folder that is renamed to ``out_dir`` at the end.

World frame: metres, y-up. Cameras: pastel ``cam_from_world`` (OpenCV) in
memory, Nerfies JSON on disk. Same seed and preset give byte-identical files
(the generation time is reported in ``SynthSummary``, not written).
"""

import logging
import math
import time
from pathlib import Path

import numpy as np
import torch
from pydantic import BaseModel, ConfigDict, Field

from pastel_core.fileio import dycheck_writer as writer
from pastel_core.fileio.dycheck_layout import item_id
from pastel_core.geometry.camera import scale_intrinsics, scaled_image_size
from pastel_core.geometry.conventions import SYNTH_WORLD_UP
from pastel_core.geometry.covisibility import covisibility_masks
from pastel_core.geometry.se3 import camera_centers
from pastel_core.synth.cameras import CameraRig, build_rig
from pastel_core.synth.config import SceneShape, SynthConfig, SynthPreset, presets
from pastel_core.synth.covisibility import EvalCovisibility
from pastel_core.synth.layouts import draw_placement, shaped_config
from pastel_core.synth.render import CameraRays, SceneShader, ViewRenderer
from pastel_core.synth.scene import SynthScene, build_scene

log = logging.getLogger(__name__)

#: Bump when the generated files change for a given preset and seed.
GENERATOR_VERSION = "pastel-synth/1"
#: Downscale factor of the covisibility masks and of DyCheck's ``extra.json``.
EVAL_FACTOR = 2


class SynthSummary(BaseModel):
    """What ``generate_scene`` wrote."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    out_dir: Path = Field(..., description="Scene root in the DyCheck iPhone layout.")
    preset: SynthPreset = Field(..., description="Preset the scene was generated with.")
    shape: SceneShape = Field(..., description="Scene shape.")
    seed: int = Field(..., description="Seed of the scene.")
    num_train: int = Field(..., description="Training frames (camera 0).")
    num_val: int = Field(..., description="Validation frames (cameras 1 and 2).")
    num_beyond: int = Field(..., description="Beyond frames (cameras >= 3).")
    width_px: int = Field(..., description="1x image width.")
    height_px: int = Field(..., description="1x image height.")
    seconds: float = Field(..., description="Wall-clock generation time.")


def _to_u8(rgb: torch.Tensor) -> np.ndarray:
    return (rgb.clamp(0.0, 1.0) * 255.0).round().to(torch.uint8).numpy()


def _draw(cfg: SynthConfig, seed: int) -> tuple[SynthScene, CameraRig]:
    """Scene and rig from independent streams of one seed."""
    layout_seq, camera_seq = np.random.SeedSequence(seed).spawn(2)
    rng = np.random.default_rng(layout_seq)
    num_static = int(rng.integers(cfg.min_static_objects, cfg.max_static_objects + 1))
    num_moving = int(rng.integers(cfg.min_moving_objects, cfg.max_moving_objects + 1))
    azimuth = float(rng.uniform(0.0, 2.0 * math.pi))
    placement = draw_placement(rng, cfg.shape, tuple(0.5 * s for s in cfg.room_size_m), azimuth)
    scene = build_scene(
        rng,
        room_size_m=cfg.room_size_m,
        num_frames=cfg.num_train_frames,
        num_static=num_static,
        num_moving=min(num_moving, placement.max_moving or num_moving),
        placement=placement,
        lattice_size=cfg.lattice_size,
    )
    rig = build_rig(np.random.default_rng(camera_seq), cfg, scene.lookat_m, placement.camera_azimuth_rad)
    _check_inside(scene, rig, cfg, seed)
    return scene, rig


def _check_inside(scene: SynthScene, rig: CameraRig, cfg: SynthConfig, seed: int) -> None:
    """Every camera stands inside the room, 0.2 m from its walls, floor and ceiling."""
    lo, hi = scene.room_bounds_m()
    cams = torch.cat([rig.train_cam_from_world, rig.val_cam_from_world, rig.beyond_cam_from_world])
    centres = camera_centers(cams)
    outside = ((centres < lo + 0.2) | (centres > hi - 0.2)).any(-1)
    if outside.any():
        raise RuntimeError(f"synth shape {cfg.shape.value} seed {seed}: {int(outside.sum())} cameras stand outside "
                           f"the room (first at {centres[outside][0].tolist()}); the shape's ranges do not fit")


def _render_train(
    root: Path,
    shader: SceneShader,
    rig: CameraRig,
    cfg: SynthConfig,
    out: writer.BackgroundWriter,
) -> torch.Tensor:
    """Write camera 0's frames; returns their z-depth maps ``[T, H, W]``."""
    depths = []
    rays = CameraRays(rig.K, rig.width_px, rig.height_px, cfg.supersample)
    for t in rig.train_time_ids.tolist():
        cam_from_world = rig.train_cam_from_world[t]
        view = ViewRenderer(shader, cam_from_world, rays, octaves=cfg.noise_octaves, chunk_rays=cfg.chunk_rays).render(
            t
        )
        item = item_id(0, t)
        out.submit(writer.write_camera, root, item, cam_from_world, rig.K, rig.width_px, rig.height_px)
        out.submit(writer.write_rgb, root, item, _to_u8(view.rgb))
        out.submit(writer.write_depth, root, item, view.depth_m.numpy(), view.object_index.numpy())
        out.submit(writer.write_dynamic_mask, root, item, view.moving.numpy())
        depths.append(view.depth_m)
    return torch.stack(depths)


def _render_eval(
    root: Path,
    split: str,
    camera_ids: list[int],
    cams: torch.Tensor,
    time_ids: list[int],
    shader: SceneShader,
    rig: CameraRig,
    cfg: SynthConfig,
    train_depth_m: torch.Tensor,
    out: writer.BackgroundWriter,
) -> list[tuple[int, int]]:
    """Write a static-camera split with its covisibility masks; returns its items."""
    K_eval = scale_intrinsics(rig.K, EVAL_FACTOR)
    eval_w, eval_h = scaled_image_size(rig.width_px, rig.height_px, EVAL_FACTOR)
    num_train = train_depth_m.shape[0]
    items = []
    rays = CameraRays(rig.K, rig.width_px, rig.height_px, cfg.supersample)
    for camera_id, cam_from_world in zip(camera_ids, cams, strict=True):
        renderer = ViewRenderer(shader, cam_from_world, rays, octaves=cfg.noise_octaves, chunk_rays=cfg.chunk_rays)
        covis = EvalCovisibility(
            shader,
            cam_from_world,
            K_eval,
            eval_w,
            eval_h,
            rig.train_cam_from_world,
            rig.K,
            train_depth_m,
            rel_tol=cfg.covisible_rel_tol,
            chunk_rays=cfg.chunk_rays,
        )
        for t in time_ids:
            item = item_id(camera_id, t)
            view = renderer.render(t)
            covisible, unseen = covisibility_masks(covis.counts(t), num_train)
            out.submit(writer.write_camera, root, item, cam_from_world, rig.K, rig.width_px, rig.height_px)
            out.submit(writer.write_rgb, root, item, _to_u8(view.rgb))
            out.submit(writer.write_dynamic_mask, root, item, view.moving.numpy())
            out.submit(
                writer.write_covisibility,
                root,
                split,
                item,
                covisible.numpy(),
                unseen.numpy(),
                EVAL_FACTOR,
            )
            items.append((camera_id, t))
    return items


def _render_eval_splits(
    root: Path,
    shader: SceneShader,
    rig: CameraRig,
    cfg: SynthConfig,
    train_depth_m: torch.Tensor,
    out: writer.BackgroundWriter,
) -> tuple[list[tuple[int, int]], list[tuple[int, int]]]:
    """Write the validation cameras (1, 2) and the beyond cameras (3, ...); returns their items."""
    val_items = _render_eval(
        root,
        "val",
        [1, 2],
        rig.val_cam_from_world,
        rig.val_time_ids.tolist(),
        shader,
        rig,
        cfg,
        train_depth_m,
        out,
    )
    beyond_ids = list(range(3, 3 + rig.beyond_cam_from_world.shape[0]))
    beyond_items = _render_eval(
        root,
        "beyond",
        beyond_ids,
        rig.beyond_cam_from_world,
        rig.beyond_time_ids.tolist(),
        shader,
        rig,
        cfg,
        train_depth_m,
        out,
    )
    return val_items, beyond_items


def _write_splits(
    root: Path,
    train_items: list[tuple[int, int]],
    val_items: list[tuple[int, int]],
    beyond_items: list[tuple[int, int]],
) -> None:
    """``splits/*.json``, ``dataset.json`` and ``metadata.json``: which item is in which split."""
    train_names = writer.write_split(root, "train", train_items)
    val_names = writer.write_split(root, "val", val_items)
    beyond_names = writer.write_split(root, "beyond", beyond_items)
    writer.write_dataset_json(root, train_names, val_names, beyond_names)
    writer.write_metadata_json(root, train_items + val_items + beyond_items)


def _write_normalisation(root: Path, scene: SynthScene, cfg: SynthConfig, train_depth_m: torch.Tensor) -> None:
    """``scene.json`` and ``extra.json``: DyCheck's normalisation p' = (p - center) scale, which takes the
    look-at point to 0 and the room's half extent to 1, the near and far planes, the bounding box."""
    center = torch.tensor(scene.lookat_m, dtype=torch.float64)
    scale = 1.0 / max(scene.room_half_extent_m)
    writer.write_scene_json(
        root,
        center.tolist(),
        scale,
        0.9 * float(train_depth_m.min()),
        1.1 * float(train_depth_m.max()),
    )
    room_min, room_max = scene.room_bounds_m()
    writer.write_extra_json(
        root,
        factor=EVAL_FACTOR,
        fps=cfg.fps,
        bbox_normalised=[
            ((room_min - center) * scale).tolist(),
            ((room_max - center) * scale).tolist(),
        ],
        lookat_normalised=((center - center) * scale).tolist(),
        up=list(SYNTH_WORLD_UP),
    )


def _write_provenance(
    root: Path, preset: SynthPreset, seed: int, scene: SynthScene, rig: CameraRig, cfg: SynthConfig
) -> None:
    """How the scene was made: generator version, preset, seed, config, the objects drawn, the rig."""
    writer.write_provenance(
        root,
        {
            "generator": GENERATOR_VERSION,
            "torch_version": torch.__version__,
            "preset": preset.value,
            "seed": int(seed),
            "config": cfg.model_dump(mode="json"),
            "objects": scene.describe(),
            "lookat_m": list(scene.lookat_m),
            "intrinsics_pastel": rig.K.tolist(),
            "train_arc_deg": rig.arc_deg,
            "train_radius_m": rig.radius_m,
            "duration_s": cfg.num_train_frames / cfg.fps,
        },
    )


def generate_scene(
    out_dir: Path,
    preset: SynthPreset | str = "tiny",
    seed: int = 0,
    *,
    shape: SceneShape | str = SceneShape.ARC,
    config: SynthConfig | None = None,
) -> SynthSummary:
    """Generate one synthetic scene into ``out_dir`` (DyCheck iPhone layout).

    Args:
        out_dir: scene root; must not exist or be an empty folder.
        preset: ``tiny`` (tests), ``demo`` or ``bench``.
        seed: scene seed; the same seed gives byte-identical files.
        shape: ``arc``, ``room``, ``tabletop`` or ``orbit`` (``synth.layouts``).
        config: overrides the preset's and shape's numbers (their names are still recorded).

    Raises:
        FileExistsError: if ``out_dir`` exists and is not empty.
    """
    start = time.perf_counter()
    preset = SynthPreset(preset)
    cfg = shaped_config(presets[preset], shape) if config is None else config
    out_dir = Path(out_dir)
    scene, rig = _draw(cfg, seed)
    shader = SceneShader(scene)
    with writer.staging_dir(out_dir) as root:
        train_items = [(0, t) for t in rig.train_time_ids.tolist()]
        with writer.BackgroundWriter() as out:
            train_depth_m = _render_train(root, shader, rig, cfg, out)
            log.info("synth %s seed %d: %d train frames in %.1f s", preset.value, seed, len(train_items),
                     time.perf_counter() - start)
            val_items, beyond_items = _render_eval_splits(root, shader, rig, cfg, train_depth_m, out)
        _write_splits(root, train_items, val_items, beyond_items)
        _write_normalisation(root, scene, cfg, train_depth_m)
        seconds = time.perf_counter() - start
        _write_provenance(root, preset, seed, scene, rig, cfg)
    log.info("synth %s %s seed %d written to %s in %.1f s", preset.value, cfg.shape.value, seed, out_dir, seconds)
    return SynthSummary(
        out_dir=out_dir,
        preset=preset,
        shape=cfg.shape,
        seed=seed,
        num_train=len(train_items),
        num_val=len(val_items),
        num_beyond=len(beyond_items),
        width_px=rig.width_px,
        height_px=rig.height_px,
        seconds=seconds,
    )
