"""``pastel bench synth``: generation time of each synthetic scene preset.

Target: the ``bench`` preset generates in under 60 s on 2 cores.
Reports wall and CPU seconds and throughput in rendered pixels per second, so
runs on noisy machines can be compared by ratio.
"""

import os
import platform
import tempfile
import time
from pathlib import Path

import torch

from pastel_core.synth.generate import generate_scene

TARGET_SECONDS = {"bench": 60.0}


def bench_synth(presets: list[str], seed: int = 0) -> dict:
    results = []
    for preset in presets:
        with tempfile.TemporaryDirectory(prefix="pastel-bench-synth-") as tmp:
            out = Path(tmp) / preset
            wall0, cpu0 = time.perf_counter(), time.process_time()
            summary = generate_scene(out, preset, seed)
            wall, cpu = time.perf_counter() - wall0, time.process_time() - cpu0
            size = sum(p.stat().st_size for p in out.rglob("*") if p.is_file())
        frames = summary.num_train + summary.num_val + summary.num_beyond
        pixels = frames * summary.width_px * summary.height_px
        results.append({
            "preset": preset, "seconds_wall": round(wall, 3), "seconds_cpu": round(cpu, 3),
            "frames": frames, "width_px": summary.width_px, "height_px": summary.height_px,
            "megapixels_per_second": round(pixels / wall / 1e6, 3), "bytes_written": size,
            "target_seconds": TARGET_SECONDS.get(preset),
            "meets_target": None if preset not in TARGET_SECONDS else wall <= TARGET_SECONDS[preset],
        })
    return {
        "benchmark": "synth", "machine": {"cpus": os.cpu_count(), "torch_threads": torch.get_num_threads(),
                                          "platform": platform.platform()},
        "results": results,
    }
