"""``pastel bench gpu``: the fit on a CUDA device, timed against the CPU in the same run.

On the ``bench`` scene at 360x480 with 48 training frames (``bench.scale.ladder_scene``):

1. the ``default`` preset end to end with the fit and the refinement on CUDA (``fit.device=cuda``),
   through the real per-scene flow: every stage's time and peak host memory;
2. one training step of that run's refined scene under each rasterizer backend there is: ``gsplat``
   (when it imports) and ``torch`` on CUDA, ``fused`` on the CPU, at the scene's own Gaussian
   count and at ``counts``;
3. the ``paper`` preset's fit (``paper_steps`` of its 6000 steps, densifying from step 500 as it
   does) on CUDA, and from its measured steps per second the projected time of its two loops
   (6000 + 3000 steps) and of the whole run (the other stages as measured in 1).

Without a CUDA device it says so and measures nothing. ``scripts/gpu-check`` installs the ``gpu``
extra, runs the tests marked ``gpu`` and then this.
"""

import time
from collections.abc import Callable
from pathlib import Path

import torch

from bench.scale import ladder_scene, per_step_by_count
from pastel_core.artifacts.expand import ExpandArtifact
from pastel_core.artifacts.report import RunReport
from pastel_core.fileio.store import StoreSpec
from pastel_core.jobs.presets import preset_params
from pastel_core.params import with_overrides
from pastel_core.report.load import load_run

COUNTS = (250_000, 500_000)


def _paper_fit(run: Path, steps: int) -> dict:
    from pastel_core.fit.stage import fit_stage

    folder = load_run(run)
    cloud = folder.manifest("expand", ExpandArtifact).static_cloud
    cfg = preset_params("paper").fit.model_copy(update={"steps": steps, "device": "cuda"})
    start = time.perf_counter()
    stats = fit_stage(folder.scene, cloud, cfg, folder.store).stats
    return {"steps": steps, "stage_seconds": time.perf_counter() - start, "loop_seconds": stats.seconds,
            "steps_per_second": stats.steps_per_second, "gaussians": stats.num_static + stats.num_dynamic,
            "densify_events": len(stats.densify_events)}


def bench_gpu(work: Path, *, reconstruct: Callable[..., RunReport], paper_steps: int = 1500,
              counts=COUNTS) -> dict:
    """Prefect must be configured under ``work`` before ``reconstruct``'s module imported it."""
    from pastel_core.gaussians.rasterize.gsplat_backend import gsplat_available

    result: dict = {"benchmark": "gpu", "cuda": torch.cuda.is_available(), "torch": torch.__version__,
                    "torch_cuda": torch.version.cuda}
    if not torch.cuda.is_available():
        result["error"] = "torch sees no CUDA device: nothing measured"
        return result
    result |= {"device": torch.cuda.get_device_name(), "gsplat": gsplat_available()}
    work = Path(work)
    scene = ladder_scene(work / "scenes", 1, 48)
    run = work / "runs" / scene.name
    store_spec = StoreSpec(root=work / "store")
    params = with_overrides(preset_params("default"), {"ingest.factor": 1, "fit.device": "cuda"},
                            origin="bench gpu")
    report = reconstruct(scene=scene.resolve(), out=run, store=store_spec, params=params)
    result["default_run"] = {"status": report.status, "seconds": report.seconds,
                             "stages": {s.name: {"seconds": s.seconds, "peak_rss_gib": s.peak_rss_gib}
                                        for s in report.stages}}
    if report.status != "completed":
        return result
    steps = {}
    for backend, device in (("gsplat", "cuda"), ("torch", "cuda"), ("fused", "cpu")):
        if backend == "gsplat" and not gsplat_available():
            steps[backend] = "gsplat does not import (or sees no CUDA): not measured"
            continue
        steps[backend] = per_step_by_count(run, counts if device == "cuda" else (), backend=backend, device=device)
    result["seconds_per_step"] = steps
    paper = _paper_fit(run, paper_steps)
    params = preset_params("paper")
    loops = (params.fit.steps + params.refine.steps) / paper["steps_per_second"]
    others = sum(s.compute_seconds for s in report.stages if s.name not in ("fit", "refine"))
    result["paper"] = paper | {"projected_loops_minutes": loops / 60,
                               "projected_total_minutes": (loops + others) / 60,
                               "note": "the loops at the measured rate of the first steps; the Gaussian count "
                                       "grows until step 4500, so the later steps are slower"}
    return result
