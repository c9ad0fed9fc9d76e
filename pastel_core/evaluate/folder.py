"""Scoring any method's predictions: a folder of images, one per evaluation
frame, against a scene's ground truth under a named protocol. Images named
by the frames' item ids (DyCheck's layout, and ``pastel export``'s
``renders/novel_view/<split>/``) are matched by name; any other names
(MoSca's layout) are matched to the split's frames in sorted order.

``pastel eval PRED_DIR SCENE --protocol dycheck --json`` calls this, so other
methods are scored by the same code as pastel's own renders.
"""

from pathlib import Path

import numpy as np

from pastel_core.artifacts.evaluate import SplitScore
from pastel_core.artifacts.models import SceneArtifact
from pastel_core.errors import ArtifactError, SceneError
from pastel_core.evaluate.holdout import resolve_protocol
from pastel_core.evaluate.protocols import get_protocol
from pastel_core.evaluate.stage import EvaluateConfig, Truth, lpips_or_reason, score_split
from pastel_core.evaluate.table import metric_table
from pastel_core.fileio.images import read_png
from pastel_core.fileio.store import ArtifactStore

IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg")


def read_predictions(pred_dir: Path, item_ids: tuple[str, ...], width: int, height: int) -> np.ndarray:
    """uint8 [N, H, W, 3] for the split's frames ``item_ids``: the images named by item id (DyCheck's layout,
    ``pastel export``'s) when there is one for each, else the sorted image files of ``pred_dir``."""
    pred_dir = Path(pred_dir)
    if not pred_dir.is_dir():
        raise SceneError(pred_dir, "prediction folder does not exist")
    files = sorted(p for p in pred_dir.iterdir() if p.suffix.lower() in IMAGE_SUFFIXES)
    count = len(item_ids)
    if len(files) != count:
        raise SceneError(pred_dir, f"{len(files)} prediction images but the split has {count} frames "
                                   "(one image per frame, named by item id or in sorted name order)")
    by_id = {p.stem: p for p in files}
    if set(by_id) == set(item_ids):
        files = [by_id[i] for i in item_ids]
    out = np.zeros((count, height, width, 3), np.uint8)
    for i, path in enumerate(files):
        try:
            image = read_png(path)
        except ArtifactError as exc:
            raise SceneError(path, exc.problem) from None
        if image.dtype != np.uint8 or image.ndim != 3 or image.shape[2] not in (3, 4):
            raise SceneError(path, f"image {image.shape} {image.dtype}; expected uint8 RGB")
        if image.shape[:2] != (height, width):
            raise SceneError(path, f"size {image.shape[1]}x{image.shape[0]} (WxH) but the ground truth is "
                                   f"{width}x{height}")
        out[i] = image[..., :3]
    return out


def evaluate_folder(pred_dir: Path, scene: SceneArtifact, split: str, cfg: EvaluateConfig,
                    store: ArtifactStore) -> dict:
    """Per-frame and mean metrics of the predictions in ``pred_dir`` for ``split`` of ``scene``."""
    if split not in scene.splits or scene.splits[split].rgb is None:
        raise SceneError(Path(scene.source.root), f"no '{split}' split with images to evaluate against")
    s = scene.splits[split]
    pred = read_predictions(pred_dir, s.item_ids, s.width, s.height)
    protocol = get_protocol(resolve_protocol(cfg.protocol, scene))
    model, reason = lpips_or_reason(cfg)
    method = Path(pred_dir).name
    score: SplitScore = score_split(method, s, pred, Truth.load(s, store), protocol, model, cfg, store)
    return {"protocol": protocol.name, "protocol_description": protocol.description, "split": split,
            "scene": scene.source.name, "method": method, "width": s.width, "height": s.height,
            "frames": [{"item_id": f.item_id, **f.metrics} for f in score.frames], "mean": score.mean,
            "lpips_unavailable": reason, "table_markdown": metric_table(scene.source.name, protocol, [score], reason)}
