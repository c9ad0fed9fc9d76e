"""``pastel bench coverage``: the planner's claim, measured. On generated synthetic scenes (``--presets``, seeds
``0..--seeds-1``), the share of the sphere around P^c that PASTEL's trajectories add beyond what the input
frames saw, against the two Cartesian baselines of the paper's Table 4 (``linear`` and ``cartesian-topk``),
with the measure of ``pastel_core/trajectory/coverage.py`` and the default stage configs (ingest factor 2,
alpha 60 degrees, M = 8, L = 49). The stage functions run directly (no Prefect): ingest, panorama, trajectory.
"""

import tempfile
import time
from pathlib import Path

from pastel_core.fileio.store import ArtifactStore, StoreSpec
from pastel_core.panorama.stage import PanoramaConfig, panorama_stage
from pastel_core.scenes.source import describe_scene
from pastel_core.scenes.stage import IngestConfig, ingest_stage
from pastel_core.synth.generate import generate_scene
from pastel_core.trajectory.config import TrajectoryConfig, TrajectoryMethod
from pastel_core.trajectory.stage import trajectory_stage

PLANNERS = tuple(m.value for m in TrajectoryMethod)


def scene_coverage(scene: Path, store_root: Path) -> dict:
    """The three planners' coverage on one scene."""
    store = ArtifactStore(StoreSpec(root=store_root))
    art = ingest_stage(describe_scene(scene), IngestConfig(splits=("train",)), store)
    pano = panorama_stage(art, PanoramaConfig(), store)
    plan = trajectory_stage(art, pano, TrajectoryConfig(), store)
    reports = {plan.method: plan.coverage, **plan.baseline_coverage}
    new = {m: reports[m].new_fraction for m in PLANNERS}
    best_baseline = max(v for m, v in new.items() if m != TrajectoryMethod.PANORAMA.value)
    return {
        "observed_fraction": plan.coverage.observed_fraction,
        "new_fraction": new,
        "redundancy": {m: reports[m].redundancy for m in PLANNERS},
        "mean_pairwise_iou": {m: reports[m].mean_pairwise_iou for m in PLANNERS},
        "panorama_margin": new[TrajectoryMethod.PANORAMA.value] - best_baseline,
        "panorama_wins": new[TrajectoryMethod.PANORAMA.value] > best_baseline,
    }


def bench_coverage(presets: list[str], seeds: int) -> dict:
    rows = []
    with tempfile.TemporaryDirectory(prefix="pastel-bench-coverage-") as tmp:
        for preset in presets:
            for seed in range(seeds):
                scene = Path(tmp) / f"{preset}-seed{seed}"
                start = time.perf_counter()
                generate_scene(scene, preset, seed=seed)
                generated = time.perf_counter()
                row = scene_coverage(scene, Path(tmp) / f"store-{preset}-{seed}")
                rows.append({"preset": preset, "seed": seed, **row, "generate_seconds": generated - start,
                             "measure_seconds": time.perf_counter() - generated})
    return {
        "scenes": rows,
        "panorama_wins": sum(r["panorama_wins"] for r in rows),
        "num_scenes": len(rows),
        "mean_new_fraction": {m: sum(r["new_fraction"][m] for r in rows) / len(rows) for m in PLANNERS},
    }
