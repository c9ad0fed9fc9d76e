"""Generated tiny scenes shared (read-only) by the synth tests."""

from pathlib import Path

import pytest

from pastel_core.synth.generate import generate_scene


def _generate_tiny(tmp_path_factory, seed: int) -> Path:
    out = tmp_path_factory.mktemp("synth") / f"tiny-seed{seed}"
    generate_scene(out, "tiny", seed=seed)
    return out


@pytest.fixture(scope="session")
def synth_tiny(tiny_scene) -> Path:
    """Tiny preset, seed 0 (the session's shared ``tiny_scene``)."""
    return tiny_scene


@pytest.fixture(scope="session")
def synth_tiny_again(tmp_path_factory) -> Path:
    """Tiny preset, seed 0 again, generated independently (determinism)."""
    return _generate_tiny(tmp_path_factory, 0)


@pytest.fixture(scope="session")
def synth_tiny_seed1(tmp_path_factory) -> Path:
    """Tiny preset, seed 1."""
    return _generate_tiny(tmp_path_factory, 1)
