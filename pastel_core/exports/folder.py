"""A run's results in the formats other tools read, in ``OUT/exports/``
(after the evaluate stage; the cameras are ``scenes/camera_export.py``'s):

- ``splat.ply``: the refined scene at its canonical frame, the reference 3DGS
  layout (``fileio/splat_ply.py``), which SuperSplat, the 3DGS viewers and
  nerfstudio's open;
- ``frames/<t>.ply``: the same at the frames ``render.export_frames`` and
  ``render.export_every`` chose (none by default);
- ``scene4d.npz``: the whole dynamic scene (``scene4d.py``; its schema and a
  NumPy snippet that moves it are in ``docs/artifacts.md``);
- ``renders/novel_view/<split>/``: pastel's predictions of each scored split
  in DyCheck's layout: ``<item id>.png`` per frame (the prediction alone;
  DyCheck's own renders put ground truth, prediction and masked prediction
  side by side), ``metrics_dict.npz`` (``frame_name`` and one float array per
  metric, NaN where a metric is undefined) and ``mean_metrics_dict.json``
  (the means over the frames where each is defined, as the evaluate stage
  reports them). ``pastel eval`` scores the folder back to the same numbers.
- ``videos/trajectory-<i>.mp4``: each novel-view trajectory rendered by the
  refined scene (H.264).

Every file is written atomically from the store; files a previous export
left in the managed folders (``frames/``, ``renders/novel_view/<split>/``,
``videos/``) that this one does not write again are removed, so the folder
never mixes two runs.
"""

import json
from pathlib import Path

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from pastel_core.artifacts.evaluate import EvaluationArtifact, SplitScore
from pastel_core.artifacts.gaussians import RenderArtifact
from pastel_core.artifacts.models import SceneArtifact
from pastel_core.evaluate.protocols import DYCHECK_KEYS
from pastel_core.exports.scene4d import encode_scene4d
from pastel_core.fileio.atomic import atomic_open, atomic_write_bytes, atomic_write_text
from pastel_core.fileio.images import encode_png
from pastel_core.fileio.store import ArtifactStore
from pastel_core.gaussians.checkpoint import load_checkpoint

NOVEL_VIEW = Path("renders") / "novel_view"


class ResultExports(BaseModel):
    """What ``export_results`` wrote, relative to its folder."""

    model_config = ConfigDict(frozen=True, extra="forbid")
    splat_ply: str = Field(description="The canonical frame's 3DGS PLY.")
    scene4d: str = Field(description="The dynamic scene's NPZ.")
    frames: dict[str, str] = Field(description="Frame index -> its 3DGS PLY.")
    novel_view: dict[str, str] = Field(description="Split -> its DyCheck-layout folder.")
    videos: tuple[str, ...] = Field(description="The trajectories' MP4s, in trajectory order.")

    def paths(self) -> dict[str, str]:
        """Kind -> path, as the run report lists them."""
        out = {"splat_ply": self.splat_ply, "scene4d": self.scene4d}
        out |= {f"novel_view_{split}": path for split, path in self.novel_view.items()}
        if self.frames:
            out["frames"] = "frames"
        if self.videos:
            out["videos"] = "videos"
        return out


def _prune(folder: Path, suffix: str, keep: set[str]) -> None:
    """Remove ``folder``'s ``*suffix`` files whose names are not in ``keep``."""
    if folder.is_dir():
        for path in folder.glob(f"*{suffix}"):
            if path.name not in keep:
                path.unlink()


def metrics_arrays(score: SplitScore) -> dict[str, np.ndarray]:
    """``metrics_dict.npz``'s arrays: ``frame_name`` and, per metric (DyCheck's first), float64 per frame."""
    keys = [k for k in DYCHECK_KEYS if k in score.mean] + sorted(k for k in score.mean if k not in DYCHECK_KEYS)
    out = {"frame_name": np.array([f.item_id for f in score.frames])}
    for key in keys:
        values = [f.metrics.get(key) for f in score.frames]
        out[key] = np.array([np.nan if v is None else v for v in values], np.float64)
    return out


def write_novel_view(folder: Path, score: SplitScore, store: ArtifactStore) -> None:
    """One split's predictions and metrics in DyCheck's layout."""
    predictions = store.get_array(score.predictions, mmap=True)
    names = {f"{f.item_id}.png" for f in score.frames}
    _prune(folder, ".png", names)
    for frame, image in zip(score.frames, predictions, strict=True):
        atomic_write_bytes(folder / f"{frame.item_id}.png", encode_png(np.asarray(image)))
    arrays = metrics_arrays(score)
    with atomic_open(folder / "metrics_dict.npz") as handle:
        np.savez(handle, **arrays)
    atomic_write_text(folder / "mean_metrics_dict.json",
                      json.dumps({k: score.mean.get(k) for k in arrays if k != "frame_name"}, indent=2) + "\n")


def export_results(dest: Path, scene: SceneArtifact, rendered: RenderArtifact, scores: EvaluationArtifact | None,
                   store: ArtifactStore) -> ResultExports:
    """Write the render and evaluate stages' results into ``dest`` (see the module's docstring)."""
    dest = Path(dest)
    atomic_write_bytes(dest / "splat.ply", store.get_bytes(rendered.splat_ply))
    frames = {t: f"frames/{t}.ply" for t in rendered.frame_plys}
    _prune(dest / "frames", ".ply", {Path(p).name for p in frames.values()})
    for t, ref in rendered.frame_plys.items():
        atomic_write_bytes(dest / frames[t], store.get_bytes(ref))
    model = load_checkpoint(rendered.motion, store)
    atomic_write_bytes(dest / "scene4d.npz", encode_scene4d(model, scene.splits["train"].time_ids))
    videos = tuple(f"videos/trajectory-{i}.mp4" for i in range(len(rendered.trajectory_videos)))
    _prune(dest / "videos", ".mp4", {Path(v).name for v in videos})
    for path, ref in zip(videos, rendered.trajectory_videos, strict=True):
        atomic_write_bytes(dest / path, store.get_bytes(ref))
    novel_view = {}
    for score in (scores.splits if scores is not None else ()):
        if score.method == scores.primary:
            folder = NOVEL_VIEW / score.split
            write_novel_view(dest / folder, score, store)
            novel_view[score.split] = folder.as_posix()
    return ResultExports(splat_ply="splat.ply", scene4d="scene4d.npz", frames=frames, novel_view=novel_view,
                         videos=videos)


def export_run(run_dir: Path, dest: Path, store_root: Path | None = None) -> dict[str, str]:
    """A finished run's exports (cameras and results) written again into ``dest``, from its run folder and its
    store: the one ``report.json`` names, or ``store_root`` (a run folder copied away from its store, or a
    store moved). Returns kind -> path relative to ``dest``."""
    from pastel_core.errors import ArtifactError
    from pastel_core.fileio.store import StoreSpec
    from pastel_core.report.load import load_run
    from pastel_core.scenes.camera_export import export_cameras

    run = load_run(run_dir)
    store = run.store
    if store_root is not None:
        if not (Path(store_root) / "objects").is_dir():
            raise ArtifactError(store_root, "not an artifact store (no objects/ folder)")
        store = ArtifactStore(StoreSpec(root=Path(store_root).resolve()))
    if store is None:
        raise ArtifactError(run.root, f"its store {run.report.store_root} is not on this machine; pass the "
                                      "store's folder (pastel export RUN --to DIR --store STORE)")
    scene, rendered = run.scene, run.manifest("render", RenderArtifact)
    if scene is None or rendered is None:
        raise ArtifactError(run.root, f"the run has no render stage to export (status {run.report.status}, "
                                      f"until {run.report.until or 'the end'})")
    cameras = export_cameras(scene, store, dest)
    written = export_results(dest, scene, rendered, run.manifest("evaluate", EvaluationArtifact), store)
    return {kind: getattr(cameras, kind) for kind in ("transforms", "colmap", "images")} | written.paths()
