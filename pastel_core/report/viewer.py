"""The report's 4D viewer: the refined scene, quantised, with the cameras it can fly to.

``report_files/viewer-data.js`` sets ``window.PASTEL_VIEWER = {meta, buffer}``: ``meta`` is JSON (the
cameras, trajectories, panorama and the layout of ``buffer``), ``buffer`` the base64 of one
little-endian binary of named sections (``meta.sections``: offset, dtype, shape). ``viewer-scene.js``
decodes it exactly as :func:`dequantise` does (a browser test compares the two) and moves the Gaussians;
``viewer.js`` draws them (WebGL2).
A script beside the page, not ``fetch``: browsers refuse ``fetch`` of ``file://`` URLs, and a script
file keeps ``report.html`` small (``docs/reports.md`` has both measured).

Quantisation (per Gaussian set, static and dynamic):

* positions: 16 bits per axis in the set's bounding box;
* scales: 8 bits of ``log(scale)`` between the set's smallest and largest;
* orientations: 8 bits per quaternion component (``round(127 q)``, ``w >= 0``), normalised on decoding;
* colour and opacity: 8 bits each;
* motion weights: 8 bits each, renormalised to sum 1 on decoding; motion bases and cameras in float32.

What this costs is measured when the page is written: the quantised scene against the stored one,
rendered by ``rasterize()`` at a few input cameras (``ViewerData.quantisation_psnr``).
"""

import base64
import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from pastel_core.artifacts.gaussians import RenderArtifact
from pastel_core.artifacts.models import SceneArtifact
from pastel_core.artifacts.panorama import PanoramaArtifact
from pastel_core.artifacts.trajectory import TrajectoryArtifact
from pastel_core.evaluate.metrics import psnr
from pastel_core.exports.scene4d import scene4d_arrays
from pastel_core.gaussians.background import PanoramaBackground
from pastel_core.gaussians.checkpoint import load_checkpoint
from pastel_core.gaussians.model import GaussianScene, GaussianSet
from pastel_core.gaussians.motion import MotionBases
from pastel_core.render.stage import render_view
from pastel_core.report.load import RunFolder
from pastel_core.report.media import MediaFolder
from pastel_core.report.render import TEMPLATES

FORMAT = "pastel-viewer"
VERSION = 1
#: Input cameras at which the quantised scene is compared with the stored one (and shown without WebGL).
COMPARED_FRAMES = 4
_LOGIT_EPS = 1e-6
#: The viewer's files in the page's ``report_files/``: its data, and its code (from ``templates/``: decoding and
#: motion, then drawing and controls), in the order the page loads them.
DATA_FILE, CODE_FILES = "viewer-data.js", ("viewer-scene.js", "viewer.js")


@dataclass(frozen=True)
class ViewerData:
    """What ``write_viewer`` wrote: the data script, and the stills and figures the page shows."""

    script: str  # path of viewer-data.js relative to the page
    code: tuple[str, ...]  # paths of the code's scripts
    stills: list[tuple[str, str]]  # (src, caption): the scene rendered at input cameras, for browsers without WebGL
    quantisation_psnr: float  # dB, mean over the compared frames
    num_gaussians: int
    data_bytes: int


def _quantise_set(prefix: str, arrays: dict[str, np.ndarray]) -> tuple[dict[str, np.ndarray], dict]:
    means = arrays[f"{prefix}_means"].astype(np.float64)
    lo, hi = (means.min(0), means.max(0)) if len(means) else (np.zeros(3), np.ones(3))
    span = np.where(hi > lo, hi - lo, 1.0)
    pos = np.round((means - lo) / span * 65535).astype(np.uint16)
    log_s = np.log(arrays[f"{prefix}_scales"].astype(np.float64))
    s_lo, s_hi = (float(log_s.min()), float(log_s.max())) if log_s.size else (0.0, 1.0)
    s_span = s_hi - s_lo if s_hi > s_lo else 1.0
    scale = np.round((log_s - s_lo) / s_span * 255).astype(np.uint8)
    quats = arrays[f"{prefix}_quats_wxyz"].astype(np.float64)
    quats = quats * np.where(quats[:, :1] < 0, -1.0, 1.0)
    quat = np.round(quats * 127).astype(np.int8)
    rgba = np.round(np.concatenate([arrays[f"{prefix}_colors"], arrays[f"{prefix}_opacities"][:, None]], 1)
                    .astype(np.float64).clip(0, 1) * 255).astype(np.uint8)
    ranges = {"position_lo": lo.tolist(), "position_hi": (lo + span).tolist(), "log_scale_lo": s_lo,
              "log_scale_hi": s_lo + s_span}
    return {f"{prefix}_position": pos, f"{prefix}_log_scale": scale, f"{prefix}_quat": quat,
            f"{prefix}_rgba": rgba}, ranges


def pack(arrays: dict[str, np.ndarray], extra: dict[str, np.ndarray]) -> tuple[dict, bytes]:
    """(``meta``'s ``sections`` and ``ranges``, buffer) of a ``scene4d_arrays`` dict, plus ``extra`` arrays
    stored as they are (cameras, panorama)."""
    sections, ranges = {}, {}
    for prefix in ("static", "dynamic"):
        quantised, ranges[prefix] = _quantise_set(prefix, arrays)
        sections |= quantised
    sections["motion_weights"] = np.round(arrays["motion_weights"].astype(np.float64).clip(0, 1) * 255).astype(
        np.uint8)
    sections["basis_rot6d"] = arrays["basis_rot6d"].astype(np.float32)
    sections["basis_translations"] = arrays["basis_translations"].astype(np.float32)
    sections |= extra
    layout, chunks, offset = {}, [], 0
    for name, value in sections.items():
        data = np.ascontiguousarray(value).astype(value.dtype.newbyteorder("<"), copy=False).tobytes()
        layout[name] = {"offset": offset, "dtype": value.dtype.name, "shape": list(value.shape)}
        pad = -len(data) % 4  # every section starts 4-byte aligned, so JS typed arrays view it in place
        chunks += [data, b"\0" * pad]
        offset += len(data) + pad
    return {"sections": layout, "ranges": ranges}, b"".join(chunks)


def section(meta: dict, buffer: bytes, name: str) -> np.ndarray:
    spec = meta["sections"][name]
    count = int(np.prod(spec["shape"])) if spec["shape"] else 1
    return np.frombuffer(buffer, np.dtype(spec["dtype"]).newbyteorder("<"), count,
                         spec["offset"]).reshape(spec["shape"])


def dequantise(meta: dict, buffer: bytes) -> dict[str, np.ndarray]:
    """The Gaussians as the viewer decodes them (float32, ``scene4d_arrays``' names and meanings)."""
    out = {}
    for prefix in ("static", "dynamic"):
        r = meta["ranges"][prefix]
        lo, hi = np.array(r["position_lo"], np.float32), np.array(r["position_hi"], np.float32)
        out[f"{prefix}_means"] = lo + section(meta, buffer, f"{prefix}_position").astype(np.float32) / np.float32(
            65535) * (hi - lo)
        s_lo, s_hi = np.float32(r["log_scale_lo"]), np.float32(r["log_scale_hi"])
        out[f"{prefix}_scales"] = np.exp(s_lo + section(meta, buffer, f"{prefix}_log_scale").astype(np.float32)
                                         / np.float32(255) * (s_hi - s_lo))
        q = section(meta, buffer, f"{prefix}_quat").astype(np.float32)
        out[f"{prefix}_quats_wxyz"] = q / np.maximum(np.linalg.norm(q, axis=1, keepdims=True), np.float32(1e-12))
        rgba = section(meta, buffer, f"{prefix}_rgba").astype(np.float32) / np.float32(255)
        out[f"{prefix}_colors"], out[f"{prefix}_opacities"] = rgba[:, :3], rgba[:, 3]
    w = section(meta, buffer, "motion_weights").astype(np.float32)
    out["motion_weights"] = w / np.maximum(w.sum(1, keepdims=True), np.float32(1e-12))
    out["basis_rot6d"] = section(meta, buffer, "basis_rot6d").copy()
    out["basis_translations"] = section(meta, buffer, "basis_translations").copy()
    return out


def has_viewer(run_dir: Path) -> bool:
    """Whether ``run_dir/report.html`` was written with a viewer (its data and code are beside it)."""
    page = Path(run_dir) / "report.html"
    html = page.read_text(encoding="utf-8") if page.is_file() else ""
    return all(f'src="report_files/{name}"' in html and (page.parent / "report_files" / name).is_file()
               for name in (DATA_FILE, *CODE_FILES))


def _logit(p: np.ndarray) -> torch.Tensor:
    p = torch.from_numpy(np.asarray(p, np.float64)).clamp(_LOGIT_EPS, 1 - _LOGIT_EPS)
    return torch.log(p) - torch.log1p(-p)


def scene_from_arrays(arrays: dict[str, np.ndarray], canonical_t: int) -> GaussianScene:
    """A ``GaussianScene`` that renders activated arrays (``scene4d_arrays``' or ``dequantise``'s)."""
    sets = []
    for prefix in ("static", "dynamic"):
        a = {k: arrays[f"{prefix}_{k}"] for k in ("means", "quats_wxyz", "scales", "opacities", "colors")}
        sets.append(GaussianSet(torch.from_numpy(np.asarray(a["means"])), torch.from_numpy(np.asarray(a["quats_wxyz"])),
                                torch.log(torch.from_numpy(np.asarray(a["scales"]))), _logit(a["opacities"]),
                                _logit(a["colors"])))
    rot6d = torch.from_numpy(np.asarray(arrays["basis_rot6d"]))
    bases = MotionBases(rot6d.shape[0], rot6d.shape[1], canonical_t)
    with torch.no_grad():
        bases.rot6d.copy_(rot6d)
        bases.transl.copy_(torch.from_numpy(np.asarray(arrays["basis_translations"])))
    weights = torch.from_numpy(np.asarray(arrays["motion_weights"], np.float64))
    return GaussianScene(sets[0], sets[1], torch.log(weights.clamp_min(1e-12)), bases)


def _camera(cam_from_world: np.ndarray, K: np.ndarray) -> dict:
    return {"cam_from_world": np.asarray(cam_from_world, np.float64).reshape(16).tolist(),
            "K": [float(K[0, 0]), float(K[1, 1]), float(K[0, 2]), float(K[1, 2])]}


def _cameras(run: RunFolder, scene: SceneArtifact, plan: TrajectoryArtifact | None) -> dict | None:
    """Every camera the viewer can fly to, or None when the input cameras are not in the store."""
    train = scene.splits["train"]
    cams, Ks = run.array(train.cam_from_world), run.array(train.intrinsics)
    if cams is None or Ks is None:
        return None
    inputs = [_camera(cams[i], Ks[i]) | {"frame": float(i), "time": train.time_ids[i], "item": train.item_ids[i]}
              for i in range(train.num_frames)]
    views = []
    for name, split in scene.splits.items():
        if name == "train" or split.cam_from_world is None:
            continue
        vc, vk = run.array(split.cam_from_world), run.array(split.intrinsics)
        views += [_camera(vc[i], vk[i]) | {"split": name, "index": i, "item": split.item_ids[i],
                                            "time": split.time_ids[i], "frame": train.frame_position(t),
                                            "width": split.width, "height": split.height}
                  for i, t in enumerate(split.time_ids)]
    trajectories = []
    for record in plan.trajectories if plan is not None else ():
        tc, tk = run.array(record.cam_from_world), run.array(record.intrinsics)
        if tc is None or tk is None:
            continue
        trajectories.append({"index": record.index, "width": record.width_px, "height": record.height_px,
                             "steps": [_camera(tc[i], tk[i]) | {"frame": float(f)}
                                       for i, f in enumerate(record.source_frames)]})
    return {"width": train.width, "height": train.height, "fps": scene.fps, "inputs": inputs, "views": views,
            "trajectories": trajectories}


def _compared_frames(num_frames: int) -> list[int]:
    return sorted(set(np.linspace(0, num_frames - 1, min(num_frames, COMPARED_FRAMES)).round().astype(int).tolist()))


def _focus_distance(static_means: np.ndarray, first_camera: dict) -> float:
    """Where orbiting turns about, ahead of a camera: the median distance from the first input camera to the
    static Gaussians."""
    m = np.reshape(first_camera["cam_from_world"], (4, 4))
    centre = -m[:3, :3].T @ m[:3, 3]
    return float(np.median(np.linalg.norm(static_means - centre, axis=1))) if len(static_means) else 1.0


def write_viewer(run: RunFolder, media: MediaFolder) -> ViewerData | None:
    """Write ``viewer-data.js`` and the stills into the page's ``report_files/``, or None
    when the run has no rendered scene (the render stage did not complete, or the store is gone)."""
    rendered, scene = run.manifest("render", RenderArtifact), run.scene
    if rendered is None or scene is None or run.store is None or not run.store.is_intact(rendered.motion):
        return None
    train = scene.splits["train"]
    cameras = _cameras(run, scene, run.manifest("trajectory", TrajectoryArtifact))
    if cameras is None:
        return None
    model = load_checkpoint(rendered.motion, run.store)
    arrays = scene4d_arrays(model, train.time_ids)
    extra, panorama_meta = {}, None
    pano = run.manifest("panorama", PanoramaArtifact)
    shown = rendered.background is not None and run.store.is_intact(rendered.background)
    if pano is not None and (shown or (run.store.is_intact(pano.rgb) and run.store.is_intact(pano.frame_count))):
        # the render stage's own background; for a run that rendered without one (or before the render stage
        # stored it) it is made here, shown as the run's renders were
        extra["panorama_rgb"] = (run.array(rendered.background) if shown else
                                 PanoramaBackground.from_panorama(pano, run.store).uint8())
        panorama_meta = {"pano_from_world": pano.pano_from_world.matrix().double().reshape(16).tolist(),
                         "radius": pano.median_distance_m, "up": list(pano.world_up),
                         "centre": list(pano.centre_in_world),
                         "on": shown or bool(run.report.params.get("render", {}).get("panorama_background"))}
    layout, buffer = pack(arrays, extra)
    quantised = scene_from_arrays(dequantise(layout, buffer), model.bases.canonical_t)
    compared = _compared_frames(train.num_frames)
    stills, scores = [], []
    for i in compared:
        cam = torch.tensor(cameras["inputs"][i]["cam_from_world"], dtype=torch.float32).reshape(4, 4)
        fx, fy, cx, cy = cameras["inputs"][i]["K"]
        K = torch.tensor([[fx, 0, cx], [0, fy, cy], [0, 0, 1]], dtype=torch.float32)
        with torch.no_grad():
            stored = render_view(model, i, cam, K, train.width, train.height, None)
            packed = render_view(quantised, i, cam, K, train.width, train.height, None)
        scores.append(psnr(stored, packed))
        stills.append((media.png(f"viewer-still-{i:04d}.png", stored), f"input camera {i}, t = {train.time_ids[i]}"))
    finite = [s for s in scores if np.isfinite(s)]
    mean_psnr = float(np.mean(finite)) if finite else float("inf")
    focus = _focus_distance(arrays["static_means"], cameras["inputs"][0])
    meta = {"format": FORMAT, "version": VERSION, "scene": run.report.scene,
            "counts": {"static": int(len(arrays["static_means"])), "dynamic": int(len(arrays["dynamic_means"])),
                       "bases": int(arrays["basis_rot6d"].shape[0]), "frames": int(arrays["basis_rot6d"].shape[1])},
            "canonical_frame": int(model.bases.canonical_t), "panorama": panorama_meta, "focus_distance": focus,
            "quantisation_psnr": {"frames": compared,
                                  "psnr": [float(s) if np.isfinite(s) else None for s in scores],
                                  "mean": mean_psnr if np.isfinite(mean_psnr) else None},
            **cameras, **layout}
    script = ("window.PASTEL_VIEWER = {\"meta\": " + json.dumps(meta, separators=(",", ":"))
              + ", \"buffer\": \"" + base64.b64encode(buffer).decode("ascii") + "\"};\n")
    src = media.write(DATA_FILE, script.encode("ascii"))
    code = tuple(media.write(name, (TEMPLATES / name).read_bytes()) for name in CODE_FILES)
    return ViewerData(script=src, code=code, stills=stills, quantisation_psnr=mean_psnr,
                      num_gaussians=meta["counts"]["static"] + meta["counts"]["dynamic"],
                      data_bytes=len(script))
