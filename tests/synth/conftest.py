"""Generated tiny scenes shared (read-only) by the synth tests."""

from pathlib import Path

import pytest

from pastel_core.synth.generate import generate_scene


@pytest.fixture(scope="session")
def synth_tiny(tmp_path_factory) -> Path:
    """Tiny preset, seed 0."""
    out = tmp_path_factory.mktemp("synth-a") / "tiny-seed0"
    generate_scene(out, "tiny", seed=0)
    return out


@pytest.fixture(scope="session")
def synth_tiny_again(tmp_path_factory) -> Path:
    """Tiny preset, seed 0 again, generated independently (determinism)."""
    out = tmp_path_factory.mktemp("synth-b") / "tiny-seed0"
    generate_scene(out, "tiny", seed=0)
    return out


@pytest.fixture(scope="session")
def synth_tiny_seed1(tmp_path_factory) -> Path:
    """Tiny preset, seed 1."""
    out = tmp_path_factory.mktemp("synth-c") / "tiny-seed1"
    generate_scene(out, "tiny", seed=1)
    return out
