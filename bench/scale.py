"""``pastel bench scale``: what a scene costs as it grows to DyCheck's size.

Runs the real per-scene flow (``reconstruct_scene``, the ``default`` preset) on the ``bench``
synthetic scene, generated at 1/factor of its 360x480 and with the given number of training
frames, and ingested at factor 1, under each setting of ``SETTINGS`` (the last, 360x480 with
200 frames, is the size of a DyCheck iPhone scene at its 2x evaluation factor). Per setting:

- every stage's wall time, compute time and peak resident memory (``report.json``);
- the Gaussian count after the fit and after the refinement, and both loops' steps per second;
- where a step's time goes in both loops (``step_profile``), measured inside the run.

Then, on the largest setting's refined scene and frames, the time of a training step (the real
loop, ``steps_per_count`` steps) at more Gaussians: the scene's own, and copies of its static
Gaussians (jittered by a tenth of their scale) up to ``counts``. From these it fits a cost model
(``cost_model``): per stage, seconds against pixels and frames (a power law through the points),
and per step, seconds against the Gaussian count (a line), and projects the ``default`` and
``paper`` presets on a 360x480 scene of 400 frames, here and on a GPU at gsplat's published rate.

A run of the ``smoke`` preset on a tiny scene comes first, so that no setting pays for compiling
the Numba kernels. The sgemm rate of the machine is measured at the start and at the end, so that
absolute times can be read against it. Targets (360x480, 200 frames, 2 cores): the default preset end to end in
at most 20 minutes and under 8 GiB; everything in a fit step but rasterization (projection,
binning, compositing) at most 30% of it.
"""

import json
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
import torch

from bench.raster import machine_limits
from bench.scale_figure import write_ladder_figure
from bench.step_profile import profile_steps
from pastel_core.artifacts.gaussians import GaussianSceneArtifact
from pastel_core.artifacts.report import RunReport
from pastel_core.fileio.store import StoreSpec
from pastel_core.jobs.presets import PRESETS, preset_params
from pastel_core.params import with_overrides
from pastel_core.report.load import load_run

SETTINGS = ((4, 48), (2, 48), (1, 48), (1, 200))  # (factor, training frames)
FULL_SIZE = (360, 480)  # the bench preset's 1x (width, height)
COUNTS = (100_000, 250_000, 500_000)  # Gaussians the per-step cost is also measured at
TARGETS = {"total_minutes_max": 20.0, "peak_rss_gib_max": 8.0, "outside_rasterization_share_max": 0.30}
PROJECTED = {"width": 360, "height": 480, "frames": 400}  # a full DyCheck iPhone scene at its 2x factor
# gsplat's documentation: 30k steps on Mip-NeRF 360 (images of about 1 M pixels, 3.24 M Gaussians at the end) in
# 19.39 min on one A100: 39 ms per step, for far more work per step than a 360x480 frame with at most 500k
# Gaussians, so steps x 39 ms bounds a loop on such a GPU from above.
GSPLAT_SECONDS_PER_STEP = 19.39 * 60 / 30_000


def ladder_scene(root: Path, factor: int, frames: int) -> Path:
    """The bench scene at 1/factor of its size with ``frames`` training frames (generated once under ``root``)."""
    from pastel_core.synth.config import SceneShape, SynthPreset, presets
    from pastel_core.synth.generate import generate_scene
    from pastel_core.synth.layouts import shaped_config

    out = root / f"bench-f{factor}-t{frames}"
    if not (out / "dataset.json").is_file():
        base = shaped_config(presets[SynthPreset.BENCH], SceneShape.ARC)
        cfg = type(base).model_validate(base.model_dump() | {
            "width_px": base.width_px // factor, "height_px": base.height_px // factor, "num_train_frames": frames})
        generate_scene(out, SynthPreset.BENCH, seed=0, config=cfg)
    return out


def _row(factor: int, frames: int, report: RunReport, run: Path, profile: dict) -> dict:
    folder = load_run(run)
    fitted = folder.manifest("fit", GaussianSceneArtifact).stats
    refined = folder.manifest("refine", GaussianSceneArtifact).stats
    width, height = FULL_SIZE[0] // factor, FULL_SIZE[1] // factor
    peaks = [s.peak_rss_gib for s in report.stages if s.peak_rss_gib is not None]
    return {
        "factor": factor, "frames": frames, "width": width, "height": height, "status": report.status,
        "total_seconds": report.seconds, "peak_rss_gib": max(peaks) if peaks else None,
        "stages": {s.name: {"seconds": s.seconds, "compute_seconds": s.compute_seconds,
                            "peak_rss_gib": s.peak_rss_gib} for s in report.stages},
        "gaussians": {"fit": fitted.num_static + fitted.num_dynamic,
                      "refine": refined.num_static + refined.num_dynamic},
        "steps": {"fit": fitted.steps, "refine": refined.steps},
        "steps_per_second": {"fit": fitted.steps_per_second, "refine": refined.steps_per_second},
        "step_breakdown": profile,
    }


def _replicated(scene, total: int, seed: int = 0):
    """``scene`` with its static Gaussians copied (means jittered by 0.1 of their scale) up to ``total``."""
    from pastel_core.gaussians.model import GaussianScene

    arrays = scene.arrays()
    num_static = len(arrays["static.means"])
    extra = total - num_static - len(arrays["dynamic.means"])
    if extra <= 0:
        return scene
    rng = np.random.default_rng(seed)
    pick = rng.integers(0, num_static, extra)
    for name in [k for k in arrays if k.startswith("static.")]:
        copies = arrays[name][pick]
        if name == "static.means":
            scale = np.exp(arrays["static.log_scales"][pick]).mean(1, keepdims=True)
            copies = copies + 0.1 * scale * rng.standard_normal(copies.shape).astype(np.float32)
        arrays[name] = np.concatenate([arrays[name], copies])
    return GaussianScene.from_arrays(arrays)


def per_step_by_count(run: Path, counts=COUNTS, steps: int = 12, *, backend: str = "auto",
                      device: str = "cpu") -> list[dict]:
    """Seconds per real training step (no densification) of the run's refined scene at its own Gaussian count
    and at ``counts``, on the run's training frames (median and best of the steps after a warm-up step)."""
    from pastel_core.fit.loop import FitLog, LoopOptions, optimise, scene_extent
    from pastel_core.fit.views import TrainingViews
    from pastel_core.gaussians.checkpoint import load_checkpoint

    folder = load_run(run)
    refined = folder.manifest("refine", GaussianSceneArtifact)
    fit_cfg = preset_params("default").fit.model_copy(update={"backend": backend, "device": device})
    base = load_checkpoint(refined.checkpoint, folder.store)
    views = TrainingViews(folder.scene, folder.store, torch.device(device))
    own = len(base.static) + len(base.dynamic)
    sync = torch.cuda.synchronize if device.startswith("cuda") else (lambda: None)
    rows = []
    for total in (own, *[c for c in counts if c > own]):
        model = _replicated(base, total).to(device)
        times: list[float] = []
        last = time.perf_counter()

        def tick(_done, _steps, _terms, times=times):
            nonlocal last
            sync()
            now = time.perf_counter()
            times.append(now - last)
            last = now

        loop = LoopOptions(steps=steps, width=views.split.width, height=views.split.height,
                           extent=scene_extent(model, views.cams.to(device)))
        last = time.perf_counter()
        optimise(model, views, fit_cfg, loop, num_views=len(views), log=FitLog(), progress=tick)
        rows.append({"gaussians": total, "backend": backend, "device": device,
                     "seconds_per_step": float(np.median(times[1:])), "min_seconds_per_step": float(min(times[1:]))})
    return rows


def cost_model(rows: list[dict], by_count: list[dict]) -> dict:
    """Per stage, ``seconds = a * pixels^alpha * frames^beta`` through the ladder's points (least squares in
    logs; alpha from the settings of equal frames, beta from those of equal size); per training step,
    ``seconds = c + d * gaussians`` through ``by_count``."""
    done = [r for r in rows if r["status"] == "completed"]
    stages = list(done[0]["stages"]) if done else []
    model: dict = {"stages": {}}
    for stage in stages:
        pts = [(r["width"] * r["height"], r["frames"], r["stages"][stage]["compute_seconds"]) for r in done]
        pts = [p for p in pts if p[2] > 0]
        if len(pts) < 3:
            continue
        A = np.array([[1.0, np.log(p), np.log(f)] for p, f, _ in pts])
        y = np.log([s for *_, s in pts])
        (log_a, alpha, beta), *_ = np.linalg.lstsq(A, y, rcond=None)
        model["stages"][stage] = {"a": float(np.exp(log_a)), "alpha_pixels": float(alpha), "beta_frames": float(beta)}
    if len(by_count) >= 2:
        n = np.array([r["gaussians"] for r in by_count], float)
        s = np.array([r["seconds_per_step"] for r in by_count])
        slope, intercept = np.polyfit(n, s, 1)
        model["step"] = {"seconds_at_zero": float(intercept), "seconds_per_gaussian": float(slope),
                         "width": by_count[0].get("width"), "height": by_count[0].get("height")}
    return model


def _stage_seconds(model: dict, stage: str, pixels: float, frames: float) -> float:
    m = model["stages"][stage]
    return m["a"] * pixels ** m["alpha_pixels"] * frames ** m["beta_frames"]


def project(model: dict, rows: list[dict]) -> dict:
    """The default and paper presets on a ``PROJECTED`` scene: the other stages from their power laws, the two
    loops from the per-step line at the Gaussian count the default reached (``low``) and at the preset's
    Gaussian budget (``high``); on a GPU, the loops bounded from above by gsplat's published time per step
    (the other stages as here: they run on the CPU)."""
    if "step" not in model or not model["stages"]:
        return {}
    pixels, frames = PROJECTED["width"] * PROJECTED["height"], PROJECTED["frames"]
    largest = max((r for r in rows if r["status"] == "completed"), key=lambda r: (r["width"] * r["height"],
                                                                                  r["frames"]))
    per_step_scale = pixels / (largest["width"] * largest["height"])
    step = model["step"]
    others = sum(_stage_seconds(model, s, pixels, frames) for s in model["stages"] if s not in ("fit", "refine"))
    reached = largest["gaussians"]["refine"]
    out = {"scene": PROJECTED, "other_stages_seconds": others}
    for preset in ("default", "paper"):
        params = preset_params(preset)
        steps = params.fit.steps + params.refine.steps
        budget = params.fit.max_gaussians
        low = steps * (step["seconds_at_zero"] + step["seconds_per_gaussian"] * reached) * per_step_scale
        high = steps * (step["seconds_at_zero"] + step["seconds_per_gaussian"] * max(budget, reached)) * per_step_scale
        out[preset] = {"steps": steps, "gaussian_budget": budget,
                       "cpu_total_minutes": {"low": (others + low) / 60, "high": (others + high) / 60},
                       "gpu_loops_minutes_at_most": steps * GSPLAT_SECONDS_PER_STEP / 60,
                       "gpu_total_minutes_at_most": (others + steps * GSPLAT_SECONDS_PER_STEP) / 60,
                       "overrides": PRESETS[preset]}
    return out


def _warm_up(work: Path, reconstruct: Callable[..., RunReport], store: StoreSpec) -> float:
    """The smoke preset on a tiny scene first, so that the first setting does not pay for compiling the Numba
    kernels (cached under the work folder) and loading the libraries."""
    from pastel_core.synth.generate import generate_scene

    scene = work / "scenes" / "warm-up-tiny"
    if not (scene / "dataset.json").is_file():
        generate_scene(scene, "tiny", seed=0)
    start = time.perf_counter()
    reconstruct(scene=scene.resolve(), out=work / "runs" / "warm-up", store=store, params=preset_params("smoke"))
    return time.perf_counter() - start


def bench_scale(work: Path, *, reconstruct: Callable[..., RunReport], settings=SETTINGS, preset: str = "default",
                counts=COUNTS) -> dict:
    """Run the ladder under ``work`` (scenes/, runs/, store/); ``scale.json`` there is rewritten after each
    setting, so that a stopped ladder keeps its finished rows; ``scale.png`` is the log-log figure.

    Prefect must be configured under ``work`` before ``reconstruct``'s module imported it (``pastel bench scale``
    does so).
    """
    work = Path(work)
    result: dict = {"benchmark": "scale", "preset": preset, "settings": [list(s) for s in settings],
                    "machine_before": machine_limits(), "torch_threads": torch.get_num_threads(), "rows": [],
                    "targets": TARGETS}
    params = with_overrides(preset_params(preset), {"ingest.factor": 1}, origin="bench scale")
    store_spec = StoreSpec(root=work / "store")
    result["warm_up_seconds"] = _warm_up(work, reconstruct, store_spec)
    for factor, frames in settings:
        scene = ladder_scene(work / "scenes", factor, frames)
        run = work / "runs" / scene.name
        with profile_steps() as prof:
            report = reconstruct(scene=scene.resolve(), out=run, store=store_spec, params=params)
        result["rows"].append(_row(factor, frames, report, run, {k: v.as_json() for k, v in prof.loops.items()}))
        (work / "scale.json").write_text(json.dumps(result, indent=2))
    largest = max(result["rows"], key=lambda r: (r["width"] * r["height"], r["frames"]))
    by_count = per_step_by_count(work / "runs" / f"bench-f{largest['factor']}-t{largest['frames']}", counts)
    for r in by_count:
        r |= {"width": largest["width"], "height": largest["height"]}
    result["per_step_by_count"] = by_count
    result["cost_model"] = cost_model(result["rows"], by_count)
    result["projection"] = project(result["cost_model"], result["rows"])
    result["machine_after"] = machine_limits()
    full = [r for r in result["rows"] if (r["width"], r["height"], r["frames"]) == (*FULL_SIZE, 200)]
    if full:
        row = full[0]
        fit_share = row["step_breakdown"].get("fit", {}).get("outside_rasterization_share")
        result["targets_met"] = {
            "total_minutes": row["total_seconds"] / 60 <= TARGETS["total_minutes_max"],
            "peak_rss_gib": row["peak_rss_gib"] is not None and row["peak_rss_gib"] < TARGETS["peak_rss_gib_max"],
            "outside_rasterization_share": fit_share is not None
            and fit_share <= TARGETS["outside_rasterization_share_max"]}
    (work / "scale.json").write_text(json.dumps(result, indent=2))
    result["figure"] = str(write_ladder_figure(result, work / "scale.png"))
    return result
