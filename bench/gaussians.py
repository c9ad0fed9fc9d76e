"""``pastel bench gaussians``: what limits the 4D scene, and which change to
the fit and the refinement wins.

On generated scenes (``--presets``, default demo: seeds ``0..--seeds-1`` of
the ``arc`` shape and ``0..--shape-seeds-1`` of every other ``--shapes``), an
ablation group (``--groups``, default ``4d``: today's defaults beside the
previous ones and each change alone; ``steps``: the fit's step count) runs
the whole pipeline once per variant, all on one store, so the stages a
variant does not change are cache hits. Per variant and scene it reports:

* from the evaluate stage: val mPSNR (covisible) of the refined scene
  (pastel) and of the fitted one, their difference, and the beyond split's
  PSNR on never-seen pixels, both methods;
* from the checkpoints (``pastel_core.gaussians.diagnose``), for the fitted
  and the refined scene: PSNR of the scene's own render on the training
  frames against the val views (the overfitting gap), inside against
  outside the dynamic masks, and the Gaussians' count, scale, anisotropy and
  opacity distributions.

Then, per variant, the mean over scenes and the paired difference to the
group's default row (the scene's own difficulty cancels). A ``--work``
folder keeps the store and the diagnoses: a second call only scores again.
"""

import json
import statistics
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING

from pastel_core.artifacts.evaluate import EvaluationArtifact
from pastel_core.artifacts.gaussians import GaussianSceneArtifact
from pastel_core.artifacts.jobs import AblationTable, SceneStatus
from pastel_core.jobs.ablation import select_variants

if TYPE_CHECKING:
    from pastel_core.report.load import RunFolder

#: (name, method, split, metric key) of the figures taken from the evaluate stage.
SCORES = (("val_mpsnr", "pastel", "val", "mpsnr"), ("val_mpsnr_fit", "4DGS fit only (no prior)", "val", "mpsnr"),
          ("val_psnr", "pastel", "val", "psnr"), ("beyond_unseen", "pastel", "beyond", "psnr_unseen"),
          ("beyond_unseen_fit", "4DGS fit only (no prior)", "beyond", "psnr_unseen"))
#: The figures summarised per variant (evaluate's, then the diagnoses').
HEADLINE = ("val_mpsnr", "val_mpsnr_fit", "refine_gain", "beyond_unseen", "beyond_unseen_fit", "fit_train_psnr",
            "fit_val_psnr", "fit_val_dynamic", "fit_val_static", "fit_gaussians", "fit_large_faint")


def scores(run: "RunFolder") -> dict[str, float]:
    evaluation = run.manifest("evaluate", EvaluationArtifact)
    out: dict[str, float] = {}
    for name, method, split, key in SCORES:
        found = next((s for s in (evaluation.splits if evaluation else ()) if s.method == method and s.split == split),
                     None)
        if found is not None and found.mean.get(key) is not None:
            out[name] = found.mean[key]
    if "val_mpsnr" in out and "val_mpsnr_fit" in out:
        out["refine_gain"] = out["val_mpsnr"] - out["val_mpsnr_fit"]
    return out


def diagnose_run(run: "RunFolder", cache: Path) -> dict:
    """The fitted and the refined scene's diagnoses (cached under ``cache`` by checkpoint digest)."""
    import torch

    from pastel_core.fit.loop import scene_extent
    from pastel_core.gaussians.checkpoint import load_checkpoint
    from pastel_core.gaussians.diagnose import gaussian_stats, render_errors

    scene, out = run.scene, {}
    for key, stage in (("fit", "fit"), ("refined", "refine")):
        artifact = run.manifest(stage, GaussianSceneArtifact)
        if artifact is None or scene is None or run.store is None:
            continue
        path = cache / f"{artifact.checkpoint.sha256}.json"
        if path.is_file():
            out[key] = json.loads(path.read_text())
            continue
        model = load_checkpoint(artifact.checkpoint, run.store)
        train = scene.splits["train"]
        cams = torch.from_numpy(run.store.get_array(train.cam_from_world)).float()
        result = {"gaussians": gaussian_stats(model, scene_extent(model, cams)),
                  "train": render_errors(model, train, train, run.store, every=4)}
        for name in ("val", "holdout"):
            if name in scene.splits and scene.splits[name].rgb is not None:
                result[name] = render_errors(model, scene.splits[name], train, run.store)
        cache.mkdir(parents=True, exist_ok=True)
        path.write_text(json.dumps(result))
        out[key] = result
    return out


def headline(scored: dict[str, float], diagnosis: dict) -> dict[str, float]:
    out = dict(scored)
    fit = diagnosis.get("fit")
    if fit:
        evaluation = fit.get("val") or fit.get("holdout") or {}
        figures = {"fit_train_psnr": fit["train"].get("psnr"), "fit_val_psnr": evaluation.get("psnr"),
                   "fit_val_dynamic": evaluation.get("psnr_dynamic"), "fit_val_static": evaluation.get("psnr_static"),
                   "fit_gaussians": fit["gaussians"]["static"]["count"] + fit["gaussians"]["dynamic"]["count"],
                   "fit_large_faint": fit["gaussians"]["static"]["large_faint_fraction"]}
        out |= {k: v for k, v in figures.items() if v is not None}
    return out


def _stats(values: list[float]) -> dict:
    if not values:
        return {"n": 0}
    return {"n": len(values), "mean": statistics.fmean(values), "min": min(values), "max": max(values)}


def summarise(rows: dict[str, dict[str, dict[str, float]]], default: str) -> dict:
    """``{scene: {variant: figures}}`` -> per variant and figure: the mean over scenes, and the paired difference
    to ``default``'s row."""
    variants = list(dict.fromkeys(v for per in rows.values() for v in per))
    out = {}
    for variant in variants:
        figures = {}
        for key in HEADLINE:
            values = [per[variant][key] for per in rows.values() if key in per.get(variant, {})]
            deltas = [per[variant][key] - per[default][key] for per in rows.values()
                      if key in per.get(variant, {}) and key in per.get(default, {})]
            figures[key] = {"value": _stats(values), "minus_default": _stats(deltas)}
        out[variant] = figures
    return out


def markdown(summary: dict, default: str) -> str:
    """One table: per variant the mean of each headline figure, and beside it the paired difference to the
    default row."""
    head = "| variant | " + " | ".join(HEADLINE) + " |"
    lines = [head, "|---|" + "---|" * len(HEADLINE)]
    for variant, figures in summary.items():
        cells = []
        for key in HEADLINE:
            value, delta = figures[key]["value"], figures[key]["minus_default"]
            if not value["n"]:
                cells.append("n/a")
            elif variant == default or not delta["n"]:
                cells.append(f"{value['mean']:.3g}")
            else:
                cells.append(f"{value['mean']:.3g} ({delta['mean']:+.2g})")
        lines.append(f"| {variant} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def bench_gaussians(work: Path, *, ablate: Callable[..., AblationTable], preset: str = "demo", seeds: int = 5,
                    shapes: list[str] | None = None, shape_seeds: int = 1, groups: tuple[str, ...] = ("4d",)) -> dict:
    """``ablate(scene=, out=, store=, groups=)`` on every generated scene in ``work``, scored and diagnosed.

    Prefect must be configured under ``work`` before ``ablate``'s module imported it (``pastel bench gaussians``
    does so).
    """
    from pastel_core.fileio.store import StoreSpec
    from pastel_core.report.load import load_run
    from pastel_core.synth.generate import generate_scene

    shapes = shapes if shapes is not None else ["room", "tabletop", "orbit"]
    scenes = [("arc", s) for s in range(seeds)] + [(shape, s) for shape in shapes for s in range(shape_seeds)]
    out: dict = {"preset": preset, "work": str(work), "groups": {}}
    for group in groups:
        default = next(v.name for v in select_variants((group,)) if v.default)
        rows: dict[str, dict[str, dict[str, float]]] = {}
        diagnoses: dict[str, dict[str, dict]] = {}
        for shape, seed in scenes:
            name = f"{preset}-{shape}-seed{seed}"
            scene = work / "scenes" / name
            if not scene.exists():
                generate_scene(scene, preset, seed, shape=shape)
            table = ablate(scene=scene, out=work / "runs" / name, store=StoreSpec(root=work / "store"),
                           groups=(group,))
            rows[name], diagnoses[name] = {}, {}
            for row in table.rows:
                if row.status is SceneStatus.COMPLETED:
                    run = load_run(Path(row.run_dir))
                    diagnosis = diagnose_run(run, work / "diagnoses")
                    rows[name][row.variant] = headline(scores(run), diagnosis)
                    diagnoses[name][row.variant] = diagnosis
        summary = summarise(rows, default)
        out["groups"][group] = {"default": default, "scenes": rows, "diagnoses": diagnoses, "summary": summary,
                                "markdown": markdown(summary, default)}
    return out
