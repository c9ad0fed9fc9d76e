"""``pastel bench pipeline``: what orchestration costs.

Runs the per-scene flow it is handed (``reconstruct_scene``) on a scene
(default: a generated ``tiny`` one) in a fresh work folder, twice, in this
process, after one empty flow has started the embedded server (its start-up is
reported apart: it is paid once per process, not per scene):

- overhead fraction = (flow wall time - sum of the stage functions' own times)
  / flow wall time, from ``report.json``'s ``compute_seconds``;
- cached fraction = the second run's wall time / the first's (every stage a
  cache hit).

Targets: overhead <= 10% on ``demo``, cached re-run <= 5%.
"""

import time
from collections.abc import Callable
from pathlib import Path

from pastel_core.artifacts.report import RunReport

TARGETS = {"overhead_fraction_max": 0.10, "cached_fraction_max": 0.05}


def bench_pipeline(
    scene: Path | None, work: Path, *, reconstruct: Callable[..., RunReport], preset: str = "tiny"
) -> dict:
    """Time ``reconstruct(scene=, out=, store=)`` on ``scene`` in ``work``, then again with every stage cached.

    Prefect must be configured under ``work`` (an embedded server of its own) before ``reconstruct``'s module
    imported it; ``pastel bench pipeline`` does so.
    """
    from prefect import flow

    from pastel_core.fileio.store import StoreSpec
    from pastel_core.synth.generate import generate_scene

    if scene is None:
        scene = work / "scenes" / f"{preset}-seed0"
        if not scene.exists():
            generate_scene(scene, preset, seed=0)

    @flow(name="bench-warm-up")
    def warm_up() -> None:
        return None

    start = time.perf_counter()
    warm_up()
    server_s = time.perf_counter() - start
    store = StoreSpec(root=work / "store")
    runs = []
    for name in ("first", "cached"):
        start = time.perf_counter()
        report = reconstruct(scene=Path(scene).resolve(), out=work / "runs" / name, store=store)
        wall = time.perf_counter() - start
        compute = sum(s.compute_seconds for s in report.stages)
        runs.append({"wall_s": wall, "compute_s": compute, "overhead_s": wall - compute,
                     "cache_hits": sum(s.cache_hit for s in report.stages), "stages": len(report.stages),
                     "per_stage": {s.name: {"wall_s": round(s.seconds, 3), "compute_s": round(s.compute_seconds, 3)}
                                   for s in report.stages}})
    first, cached = runs
    return {
        "scene": str(scene),
        "server_start_s": server_s,
        "first": first,
        "cached": cached,
        "overhead_fraction": first["overhead_s"] / first["wall_s"],
        "cached_fraction": cached["wall_s"] / first["wall_s"],
        "targets": TARGETS,
        "meets_targets": {
            "overhead": first["overhead_s"] / first["wall_s"] <= TARGETS["overhead_fraction_max"],
            "cached": cached["wall_s"] / first["wall_s"] <= TARGETS["cached_fraction_max"],
        },
    }
