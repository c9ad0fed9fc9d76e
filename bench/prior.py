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
import torch

from pastel_core.expand.points import moving_points
from pastel_core.expand.stage import ExpandConfig, load_frames, splat_view, static_cloud
from pastel_core.expand.warp import SplatPoints, paper_video
from pastel_core.fileio.store import ArtifactStore, StoreSpec
from pastel_core.panorama.stage import PanoramaConfig, build_panorama_stage
from pastel_core.prior.base import PriorInputs, ViewGeometry, make_prior
from pastel_core.prior.stage import PriorConfig, panorama_lookup
from pastel_core.scenes.ingest import IngestConfig, ingest_scene
from pastel_core.scenes.source import describe_scene

BACKENDS = ("inpaint", "panorama")


def _psnr(a: np.ndarray, b: np.ndarray) -> float:
    mse = float(((a.astype(np.float64) - b.astype(np.float64)) ** 2).mean()) if a.size else math.nan
    return 10 * math.log10(1.0 / mse) if mse > 0 else math.inf


def prior_psnr_beyond(scene: Path, store: ArtifactStore) -> dict:
    art = ingest_scene(describe_scene(scene), IngestConfig(), store)
    if "beyond" not in art.splits:
        raise ValueError(f"{scene}: no 'beyond' split (only synthetic scenes have one)")
    pano = build_panorama_stage(art, PanoramaConfig(), store)
    frames = load_frames(art, store)
    ecfg, pcfg = ExpandConfig(), PriorConfig()
    static, _ = static_cloud(frames, ecfg)
    beyond, train = art.splits["beyond"], art.splits["train"]
    gt = store.get_array(beyond.rgb).astype(np.float32) / 255.0
    unseen = store.get_array(beyond.unseen) if beyond.unseen is not None else np.zeros(gt.shape[:3], bool)
    cams, Ks = store.get_array(beyond.cam_from_world), store.get_array(beyond.intrinsics)
    train_index = {t: i for i, t in enumerate(train.time_ids)}
    warped = np.zeros(gt.shape, np.uint8)
    valid = np.zeros(gt.shape[:3], bool)
    for i, t in enumerate(beyond.time_ids):
        pts = SplatPoints.concat([static, moving_points(frames, train_index[t])])
        view = splat_view(pts, torch.from_numpy(cams[i]), torch.from_numpy(Ks[i]), beyond.width, beyond.height, ecfg)
        warped[i], valid[i] = view.rgb.numpy(), view.valid.numpy()
    lookup = panorama_lookup(pano, store)
    reference = np.asarray(store.get_array(train.rgb)[: pcfg.num_reference], np.float32) / 255.0
    result = {"scene": scene.name, "frames": len(gt), "invisible_fraction": float((~valid).mean()),
              "unseen_invisible_fraction": float((unseen & ~valid).mean())}
    for name in BACKENDS:
        prior = make_prior(name, **PriorConfig(backend=name).backend_options())
        refined = np.zeros_like(gt)
        for cam_id in sorted(set(beyond.camera_ids)):
            sel = [i for i, c in enumerate(beyond.camera_ids) if c == cam_id]  # one static camera: a video
            inputs = PriorInputs(paper_video(warped[sel], valid[sel]), valid[sel],
                                 reference, None, ViewGeometry(cams[sel], Ks[sel], lookup))
            refined[sel] = prior.refine(inputs)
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
