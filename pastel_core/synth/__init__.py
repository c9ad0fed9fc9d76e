"""Synthetic dynamic scenes, ray cast from analytic shapes, in the DyCheck iPhone layout."""

from pastel_core.synth.config import SynthConfig, SynthPreset, presets
from pastel_core.synth.generate import GENERATOR_VERSION, SynthSummary, generate_scene

__all__ = [
    "GENERATOR_VERSION",
    "SynthConfig",
    "SynthPreset",
    "SynthSummary",
    "generate_scene",
    "presets",
]
