"""``pastel bench prior``: what each offline prior recovers where the warp is
blind, measured against ground truth the benchmark datasets do not have.

On synthetic scenes, the ``beyond`` cameras (static, 50-75 degrees outside
the training arc) are warped like trajectory views (merged static cloud plus
the moving points of the training frame at the same time), each camera's
frames form one video for the prior, and PSNR is taken against the rendered
ground truth on the warp's invisible pixels, and on those of them whose
surface no training frame saw (the generator's ``unseen`` mask).
"""

import math
import tempfile
from pathlib import Path

import numpy as np

from pastel_core.expand.stage import ExpandConfig, load_frames, static_cloud, warp_split
from pastel_core.fileio.store import ArtifactStore, StoreSpec
from pastel_core.panorama.stage import PanoramaConfig, panorama_stage
from pastel_core.prior.base import make_prior
from pastel_core.prior.stage import PriorConfig, fill_split, panorama_lookup
from pastel_core.scenes.source import describe_scene
from pastel_core.scenes.stage import IngestConfig, ingest_stage

BACKENDS = ("inpaint", "panorama")


def _psnr(a: np.ndarray, b: np.ndarray) -> float:
    mse = float(((a.astype(np.float64) - b.astype(np.float64)) ** 2).mean()) if a.size else math.nan
    return 10 * math.log10(1.0 / mse) if mse > 0 else math.inf


def prior_psnr_beyond(scene: Path, store: ArtifactStore) -> dict:
    art = ingest_stage(describe_scene(scene), IngestConfig(), store)
    if "beyond" not in art.splits:
        raise ValueError(f"{scene}: no 'beyond' split (only synthetic scenes have one)")
    pano = panorama_stage(art, PanoramaConfig(), store)
    frames = load_frames(art, store)
    ecfg = ExpandConfig()
    static, _ = static_cloud(frames, ecfg)
    beyond = art.splits["beyond"]
    gt = store.get_array(beyond.rgb).astype(np.float32) / 255.0
    unseen = store.get_array(beyond.unseen) if beyond.unseen is not None else np.zeros(gt.shape[:3], bool)
    warped = warp_split(beyond, art.splits["train"], frames, static, ecfg, store)
    valid = store.get_array(warped.valid)
    lookup = panorama_lookup(pano, store)
    result = {"scene": scene.name, "frames": len(gt), "invisible_fraction": float((~valid).mean()),
              "unseen_invisible_fraction": float((unseen & ~valid).mean())}
    for name in BACKENDS:
        cfg = PriorConfig(backend=name)
        filled_ref = fill_split(make_prior(name, **cfg.backend_options()), beyond, art.splits["train"], warped,
                                lookup, cfg, store)
        refined = store.get_array(filled_ref).astype(np.float32) / 255.0
        result[name] = {"psnr_invisible": _psnr(refined[~valid], gt[~valid]),
                        "psnr_unseen_invisible": _psnr(refined[unseen & ~valid], gt[unseen & ~valid]),
                        "psnr_full": _psnr(refined, gt)}
    return result


def bench_prior(scenes: list[Path] | None = None) -> dict:
    with tempfile.TemporaryDirectory(prefix="pastel-bench-prior-") as tmp:
        tmp = Path(tmp)
        if not scenes:
            from pastel_core.synth.generate import generate_scene

            scenes = []
            for seed in range(3):
                generate_scene(tmp / f"demo-seed{seed}", "demo", seed=seed)
                scenes.append(tmp / f"demo-seed{seed}")
        rows = [prior_psnr_beyond(s, ArtifactStore(StoreSpec(root=tmp / f"store-{i}"))) for i, s in enumerate(scenes)]
    mean = {name: float(np.mean([r[name]["psnr_invisible"] for r in rows])) for name in BACKENDS}
    return {"benchmark": "prior", "scenes": rows, "mean_psnr_invisible": mean,
            "panorama_beats_inpaint": mean["panorama"] > mean["inpaint"]}
