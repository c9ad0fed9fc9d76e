"""The pipeline's stages and the code each one depends on.

A stage's *code version* is a digest of its explicit ``version`` number and
the source of every ``pastel_core`` package it uses. Cache keys include it, so
editing the code behind a stage invalidates that stage's cached results
(Prefect's ``TASK_SOURCE`` only hashes the thin task wrapper), while unrelated edits keep them.
"""

import functools
import hashlib
from dataclasses import dataclass
from pathlib import Path

_CORE_ROOT = Path(__file__).resolve().parent


@dataclass(frozen=True)
class StageInfo:
    name: str
    packages: tuple[str, ...]  # pastel_core sub-packages / modules the stage runs
    version: int  # bump when outputs change for a reason the source digest cannot see


# What every stage that loads or renders the 4D Gaussian scene runs.
_GAUSSIANS = ("gaussians/__init__.py", "gaussians/model.py", "gaussians/motion.py", "gaussians/checkpoint.py",
              "gaussians/rasterize", "fileio", "geometry", "artifacts", "errors.py")

STAGES: dict[str, StageInfo] = {
    "ingest": StageInfo("ingest", ("scenes", "fileio", "geometry", "artifacts", "errors.py"), 1),
    "estimate": StageInfo("estimate", ("estimate", "fileio", "geometry", "artifacts", "errors.py"), 1),
    "panorama": StageInfo("panorama", ("panorama", "fileio", "geometry", "artifacts", "errors.py"), 1),
    "trajectory": StageInfo("trajectory", ("trajectory", "panorama", "viz", "fileio", "geometry", "artifacts",
                                           "errors.py"), 1),
    "expand": StageInfo("expand", ("expand", "fileio", "geometry", "artifacts", "errors.py"), 1),
    "prior": StageInfo("prior", ("prior", "expand", "fileio", "geometry", "artifacts", "errors.py"), 1),
    "fit": StageInfo("fit", _GAUSSIANS + ("gaussians/stage.py", "gaussians/init.py", "gaussians/fit.py",
                                          "gaussians/densify.py",
                                          "expand", "evaluate/__init__.py", "evaluate/metrics.py", "viz"), 1),
    "refine": StageInfo("refine", ("gaussians", "expand", "evaluate", "viz", "fileio", "geometry", "artifacts",
                                   "errors.py"), 1),
    "render": StageInfo("render", _GAUSSIANS + ("gaussians/outputs.py", "gaussians/background.py"), 1),
    "evaluate": StageInfo("evaluate", ("evaluate", "prior", "expand", "fileio", "geometry", "artifacts",
                                       "errors.py"), 2),
}


def _sources(entry: str) -> list[Path]:
    path = _CORE_ROOT / entry
    if path.is_file():
        return [path]
    if not path.is_dir():
        raise KeyError(f"stage code entry {entry!r} is not in pastel_core ({path})")
    return sorted(path.rglob("*.py"))


@functools.cache
def stage_code_version(stage: str) -> str:
    """Digest of a stage's version number and the source it depends on."""
    info = STAGES[stage]
    digest = hashlib.sha256(f"{info.name}:{info.version}".encode())
    for entry in info.packages:
        for path in _sources(entry):
            digest.update(str(path.relative_to(_CORE_ROOT)).encode() + b"\0")
            digest.update(path.read_bytes())
    return digest.hexdigest()
