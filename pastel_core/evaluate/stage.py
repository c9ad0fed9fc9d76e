"""The evaluation stage: every evaluation view of a scene scored under a
named protocol (``protocols.py``), with per-frame error maps and DyCheck's
``mean_metrics_dict.json``.

* ``val`` (DyCheck's multi-camera validation views): full-image metrics and,
  for dycheck and som, the covisibility-masked ones.
* ``beyond`` (synthetic scenes): the same, plus the metrics restricted to the
  surface no training frame saw (the generator's ``unseen`` mask), which the
  real benchmarks cannot measure. Any split with an ``unseen`` mask gets them.
* ``holdout`` (scenes without evaluation views, ``holdout.py``): the input
  frames held out of training, full image and over the static region (outside
  their dynamic masks). Any split with dynamic masks gets the static metrics.
"""

import json
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

import cv2
import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from pastel_core.artifacts.evaluate import EvaluationArtifact, FrameScore, SplitScore
from pastel_core.artifacts.gaussians import BACKGROUND_KEY, RenderArtifact
from pastel_core.artifacts.models import ArtifactRef, MediaType, SceneArtifact, SplitArtifact
from pastel_core.artifacts.prior import PriorArtifact
from pastel_core.errors import StageError
from pastel_core.evaluate.holdout import resolve_protocol
from pastel_core.evaluate.lpips import (
    AlexLpips,
    LpipsUnavailable,
    default_alexnet_path,
    default_linear_path,
    load_lpips,
)
from pastel_core.evaluate.protocols import DYCHECK_KEYS, Protocol, frame_metrics, get_protocol, mean_metrics
from pastel_core.evaluate.table import metric_table
from pastel_core.fileio.images import encode_png
from pastel_core.fileio.store import ArtifactStore
from pastel_core.stages import NOT_IN_CACHE_KEY


class EvaluateConfig(BaseModel):
    """Evaluation: protocol, splits and the LPIPS weight files."""

    model_config = ConfigDict(frozen=True, extra="forbid")
    protocol: Literal["auto", "dycheck", "som", "kubric4d", "cognvs", "nvidia", "holdout"] = Field(
        "auto", description="auto (for a scene with val or beyond views its dataset's: kubric4d for Kubric-4D, "
                            "nvidia for NSFF, else dycheck; for one without, holdout) | dycheck | som | kubric4d | "
                            "cognvs | nvidia | holdout (every holdout_every-th input frame left out of training and "
                            "scored; docs/evaluation.md).")
    holdout_every: int = Field(8, ge=2, description="The holdout protocol's stride: every k-th input frame is "
                                                    "held out.")
    splits: tuple[str, ...] = Field(("val", "beyond", "holdout"),
                                    description="Splits to evaluate, where the scene has them.")
    lpips_alexnet: Path | None = Field(
        None, json_schema_extra=NOT_IN_CACHE_KEY,
        description="torchvision alexnet-owt-7be5be79.pth (default: $TORCH_HOME/hub/checkpoints/).")
    lpips_linear: Path | None = Field(
        None, json_schema_extra=NOT_IN_CACHE_KEY,
        description="LPIPS v0.1 alex.pth (default: the installed lpips package's file).")
    error_map_max: float = Field(0.25, gt=0, description="Mean absolute RGB error shown as the top of the map.")

    def model_files(self) -> dict[str, Path | None]:
        """The LPIPS weight files the stage reads, defaults resolved: their content, or that they are missing
        (LPIPS unavailable), is in the cache key, so installing them later scores LPIPS on the next run."""
        return {"lpips_alexnet": self.lpips_alexnet or default_alexnet_path(),
                "lpips_linear": self.lpips_linear or default_linear_path()}


def error_map_png(pred: np.ndarray, gt: np.ndarray, vmax: float) -> bytes:
    """|pred - gt| averaged over RGB, scaled to ``vmax``, with OpenCV's turbo colour map."""
    err = np.abs(pred.astype(np.float32) - gt.astype(np.float32)).mean(-1) / 255.0
    level = np.clip(err / vmax * 255.0, 0, 255).astype(np.uint8)
    return encode_png(cv2.cvtColor(cv2.applyColorMap(level, cv2.COLORMAP_TURBO), cv2.COLOR_BGR2RGB))


def lpips_or_reason(cfg: EvaluateConfig) -> tuple[AlexLpips | None, str | None]:
    try:
        return load_lpips(cfg.lpips_alexnet, cfg.lpips_linear), None
    except LpipsUnavailable as err:
        return None, str(err)


@dataclass(frozen=True)
class Truth:
    """A split's ground truth, read once however many methods are scored on it."""

    rgb: np.ndarray  # uint8 [N, H, W, 3]
    covisible: np.ndarray | None  # bool [N, H, W]
    regions: dict[str, np.ndarray]  # name -> bool [N, H, W]: unseen, static

    @staticmethod
    def load(split: SplitArtifact, store: ArtifactStore) -> "Truth":
        regions = {}
        if split.unseen is not None:
            regions["unseen"] = store.get_array(split.unseen)
        if split.dynamic_mask is not None:
            regions["static"] = ~store.get_array(split.dynamic_mask)
        return Truth(store.get_array(split.rgb),
                     None if split.covisible is None else store.get_array(split.covisible), regions)


def score_split(method: str, split: SplitArtifact, pred: np.ndarray, truth: Truth, protocol: Protocol,
                model: AlexLpips | None, cfg: EvaluateConfig, store: ArtifactStore,
                pred_ref: ArtifactRef | None = None) -> SplitScore:
    """Per-frame metrics and error maps of ``pred``; ``pred_ref`` when the predictions are already stored."""
    frames = []
    for i, item in enumerate(split.item_ids):
        covisible = None if truth.covisible is None else truth.covisible[i]
        regions = {name: mask[i] for name, mask in truth.regions.items()}
        metrics = frame_metrics(pred[i], truth.rgb[i], protocol, covisible, regions, model)
        png = store.put_bytes(error_map_png(pred[i], truth.rgb[i], cfg.error_map_max), MediaType.PNG,
                              f"error map {item}")
        frames.append(FrameScore(item_id=item, time_id=split.time_ids[i], camera_id=split.camera_ids[i],
                                 metrics=metrics, error_map=png))
    return SplitScore(method=method, split=split.name, width=split.width, height=split.height, frames=tuple(frames),
                      mean=mean_metrics([f.metrics for f in frames]),
                      predictions=pred_ref or store.put_array(pred, f"{split.name} predictions uint8 [N, H, W, 3]"))


#: Methods scored: the refined 4D scene alone (as the paper renders: the primary, compared with its tables),
#: the same over the panorama background, and the fitted scene alone (the no-prior baseline).
PASTEL, PASTEL_BACKGROUND, FIT_ONLY = "pastel", "pastel + panorama background", "4DGS fit only (no prior)"
_RENDERED = (("refined", PASTEL), (BACKGROUND_KEY, PASTEL_BACKGROUND), ("fit", FIT_ONLY))


def evaluate_stage(scene: SceneArtifact, rendered: RenderArtifact | None, filled: PriorArtifact | None,
                   cfg: EvaluateConfig, store: ArtifactStore) -> EvaluationArtifact:
    """Scores the 4D scene's renders (refined: ``pastel``, alone and over the panorama background; fitted only:
    the no-prior baseline) and the warp + prior predictions (the prior stage's fill of the warped evaluation
    views), those that are given. The primary method, whose means are ``mean_metrics_dict.json`` and the
    headline metrics, is ``pastel`` alone: rendered as the paper renders, so comparable with its tables."""
    if rendered is None and filled is None:
        raise StageError(f"scene {scene.source.name}: nothing to evaluate (neither renders nor prior fills given)")
    start = time.perf_counter()
    protocol = get_protocol(resolve_protocol(cfg.protocol, scene))
    model, reason = lpips_or_reason(cfg)
    # method -> split -> (predictions, their store ref when the render stage stored them)
    methods: dict[str, dict[str, tuple[np.ndarray, ArtifactRef | None]]] = {}
    if rendered is not None:
        for key, label in _RENDERED:
            if key in rendered.predictions:
                methods[label] = {n: (store.get_array(r), r) for n, r in rendered.predictions[key].items()}
    warp_label = None
    if filled is not None:
        warp_label = f"warp + {filled.backend} prior"
        methods[warp_label] = {n: (store.get_array(r), r) for n, r in filled.evaluation.items()}
    truths = {n: Truth.load(scene.splits[n], store) for n in cfg.splits
              if n in scene.splits and scene.splits[n].rgb is not None}
    scores = []
    for method, per_split in methods.items():
        for name in cfg.splits:
            if name in per_split and name in truths:
                pred, ref = per_split[name]
                scores.append(score_split(method, scene.splits[name], pred, truths[name], protocol, model, cfg,
                                          store, ref))
    primary = PASTEL if PASTEL in methods else warp_label
    val = next((s for s in scores if s.split == "val" and s.method == primary), None)
    mean_ref = None
    if val is not None:
        payload = {k: val.mean.get(k) for k in DYCHECK_KEYS if k in val.mean}
        mean_ref = store.put_bytes(json.dumps(payload, indent=2).encode(), MediaType.JSON, "mean_metrics_dict.json")
    return EvaluationArtifact(protocol=protocol.name, protocol_description=protocol.description, primary=primary,
                              splits=tuple(scores), mean_metrics=mean_ref, lpips_unavailable=reason,
                              table_markdown=metric_table(scene.source.name, protocol, scores, reason),
                              seconds=time.perf_counter() - start)
