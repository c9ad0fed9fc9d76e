"""What ``pastel bench NAME`` runs: each benchmark of ``bench/``, handed what it measures.

``bench/`` is a library of measurements and never imports ``flows`` (``tests/test_layers.py``); the
benchmarks of the orchestration get the flow they time, and the crash matrix the environment of the
``pastel`` processes it kills, from here. Every benchmark module is imported when its benchmark runs
(they import torch, Numba or Prefect), so that building the parser stays cheap.
"""

import argparse
import importlib
import os
import tempfile
from collections.abc import Callable
from pathlib import Path

from flows.environment import child_environment, configure_prefect


def _bench(name: str) -> Callable[..., dict]:
    """``bench.<name>.bench_<name>``."""
    return getattr(importlib.import_module(f"bench.{name}"), f"bench_{name}")


def _prefect_work(work: Path | None, name: str) -> Path:
    """``work`` (default: a new temporary folder), with Prefect configured under it: an embedded server of its
    own, not the caller's, unless ``PREFECT_API_URL`` names a real one. Call it before anything imports Prefect."""
    work = Path(work or tempfile.mkdtemp(prefix=f"pastel-bench-{name}-")).resolve()
    if "PREFECT_API_URL" not in os.environ:
        os.environ["PREFECT_HOME"] = str(work / "prefect")
    configure_prefect(work)
    return work


def _pipeline(args: argparse.Namespace) -> dict:
    work = _prefect_work(args.work, "pipeline")
    from flows.reconstruct import reconstruct_scene

    return _bench("pipeline")(args.scene, work, reconstruct=reconstruct_scene)


def _readings(args: argparse.Namespace) -> dict:
    work = _prefect_work(args.work, "readings")
    from flows.ablate import ablate

    return _bench("readings")(work, ablate=ablate, preset=(args.presets or ["demo"])[0], seeds=args.seeds,
                              shapes=args.shapes, shape_seeds=args.shape_seeds)


def _gaussians(args: argparse.Namespace) -> dict:
    work = _prefect_work(args.work, "gaussians")
    from flows.ablate import ablate

    return _bench("gaussians")(work, ablate=ablate, preset=(args.presets or ["demo"])[0], seeds=args.seeds,
                               shapes=args.shapes, shape_seeds=args.shape_seeds, groups=tuple(args.groups or ["4d"]))


def _scale(args: argparse.Namespace) -> dict:
    work = _prefect_work(args.work, "scale")
    from flows.reconstruct import reconstruct_scene

    return _bench("scale")(work, reconstruct=reconstruct_scene, preset=(args.presets or ["default"])[0])


def _gpu(args: argparse.Namespace) -> dict:
    work = _prefect_work(args.work, "gpu")
    from flows.reconstruct import reconstruct_scene

    return _bench("gpu")(work, reconstruct=reconstruct_scene)


#: Benchmark name -> what runs it on the parsed ``pastel bench`` arguments; returns the JSON-ready result.
BENCHES: dict[str, Callable[[argparse.Namespace], dict]] = {
    "synth": lambda args: _bench("synth")(args.presets or ["tiny", "demo", "bench"]),
    "panorama": lambda args: _bench("panorama")(args.scene),
    "coverage": lambda args: _bench("coverage")(args.presets or ["tiny", "demo"], args.seeds),
    "readings": _readings,
    "gaussians": _gaussians,
    "warp": lambda args: _bench("warp")(args.scene),
    "prior": lambda args: _bench("prior")([args.scene] if args.scene else None),
    "raster": lambda args: _bench("raster")(),
    "pipeline": _pipeline,
    "scale": _scale,
    "gpu": _gpu,
    "estimate": lambda args: _bench("estimate")(args.scene),
    "reliability": lambda args: _bench("reliability")(args.scene, args.work, args.trials,
                                                      child_environment=child_environment),
}
