"""The scene a benchmark runs on: the one given, or a freshly generated ``bench`` preset."""

from pathlib import Path


def bench_scene(scene: Path | None, tmp: Path) -> Path:
    if scene is not None:
        return scene
    from pastel_core.synth.generate import generate_scene

    generate_scene(tmp / "bench", "bench", seed=0)
    return tmp / "bench"
