"""Named parameter presets: fixed, comparable settings for benchmarks and
ablations (a preset is a set of dotted overrides on ``ReconstructParams``)."""

from typing import Any

from pastel_core.errors import ConfigError
from pastel_core.params import ReconstructParams, with_overrides

PRESETS: dict[str, dict[str, Any]] = {
    # pastel's defaults: CPU-friendly step counts, the paper's M, L, epsilon and panorama size.
    "default": {},
    # The paper's optimisation length (Sec. 4.1: 6000 steps); for CUDA machines.
    "paper": {"fit.steps": 6000, "fit.densify_from": 500, "fit.densify_until": 4500, "fit.max_gaussians": 500_000,
              "refine.steps": 3000},
    # A quick check that every stage runs (CI, smoke tests): a fraction of the steps, no baseline planners.
    "smoke": {"fit.steps": 120, "fit.densify_from": 40, "fit.densify_until": 100, "fit.densify_every": 40,
              "refine.steps": 40, "trajectory.compare_baselines": False},
}


def preset_params(name: str, base: ReconstructParams | None = None) -> ReconstructParams:
    """``base`` (default: the defaults) with the preset's overrides."""
    if name not in PRESETS:
        raise ConfigError(f"unknown preset {name!r} (known: {', '.join(PRESETS)})")
    return with_overrides(base or ReconstructParams(), PRESETS[name], origin=f"preset {name}")
