"""``pastel bench readings``: the planner's readings of what the paper leaves
open (alpha, where a trajectory starts, Omega_R), decided on rendered quality.

On generated scenes (``--presets``, default demo: seeds ``0..--seeds-1`` of the
``arc`` shape and ``0..--shape-seeds-1`` of every other ``--shapes``), the
``readings`` ablation group (``pastel_core.jobs.ablation``) runs the whole
pipeline at the default preset once per reading, all on one store: the stages
a reading does not change are cache hits (the fit of the input video is
shared). Reported per reading and scene shape: mean, standard deviation,
minimum and maximum of the beyond split's ``psnr_unseen`` (the metric the
readings are decided on), and of each scene's difference to pastel's current
readings (paired, so the scene's own difficulty cancels). A ``--work``
folder keeps the store: a second call only scores again.
"""

import statistics
from collections.abc import Callable
from pathlib import Path

from pastel_core.artifacts.jobs import AblationTable, SceneStatus
from pastel_core.jobs.ablation import select_variants

METRIC = "beyond_psnr_unseen"
GROUP = "readings"


def _stats(values: list[float]) -> dict:
    if not values:
        return {"n": 0}
    return {"n": len(values), "mean": statistics.fmean(values),
            "std": statistics.stdev(values) if len(values) > 1 else 0.0, "min": min(values), "max": max(values)}


def summarise(tables: dict[str, tuple[str, AblationTable]], metric: str = METRIC) -> dict:
    """``{scene: (shape, table)}`` -> per reading: the metric and its paired difference to the default row, per
    shape and over all scenes, and the number of scenes where the reading beats the default."""
    variants = select_variants((GROUP,))
    default = next(v.name for v in variants if v.default)
    shapes = sorted({shape for shape, _ in tables.values()})
    out = {"metric": metric, "default": default, "readings": {}}
    for variant in variants:
        per_shape: dict[str, dict] = {}
        values, deltas = {s: [] for s in ["all", *shapes]}, {s: [] for s in ["all", *shapes]}
        for shape, table in tables.values():
            rows = {r.variant: r for r in table.rows if r.status is SceneStatus.COMPLETED and metric in r.metrics}
            if variant.name not in rows or default not in rows:
                continue
            value, base = rows[variant.name].metrics[metric], rows[default].metrics[metric]
            for key in ("all", shape):
                values[key].append(value)
                deltas[key].append(value - base)
        for key in values:
            per_shape[key] = {metric: _stats(values[key]), "minus_default": _stats(deltas[key]),
                              "beats_default": sum(d > 0 for d in deltas[key])}
        out["readings"][variant.name] = {"overrides": variant.overrides, "shapes": per_shape}
    return out


def markdown(summary: dict) -> str:
    """Two tables: per reading and shape the metric's mean +- standard deviation (n scenes), then each other
    reading's paired difference to the default: mean [min, max] and the scenes where it is better."""
    metric, readings = summary["metric"], summary["readings"]
    shapes = [s for s in next(iter(readings.values()))["shapes"] if s != "all"] + ["all"]
    rule = "|---|" + "---|" * len(shapes)
    head = "| reading | " + " | ".join(shapes) + " |"
    values, deltas = [head, rule], [head.replace("| reading |", "| minus the default |"), rule]
    for name, reading in readings.items():
        cells, diffs = [], []
        for shape in shapes:
            value, delta = reading["shapes"][shape][metric], reading["shapes"][shape]["minus_default"]
            cells.append(f"{value['mean']:.2f} +- {value['std']:.2f} ({value['n']})" if value["n"] else "n/a")
            diffs.append(f"{delta['mean']:+.2f} [{delta['min']:+.2f}, {delta['max']:+.2f}], "
                         f"{reading['shapes'][shape]['beats_default']}/{delta['n']} better" if delta["n"] else "n/a")
        values.append(f"| {name} | " + " | ".join(cells) + " |")
        if name != summary["default"]:
            deltas.append(f"| {name} | " + " | ".join(diffs) + " |")
    return "\n".join(values) + "\n\n" + "\n".join(deltas) + "\n"


def bench_readings(work: Path, *, ablate: Callable[..., AblationTable], preset: str = "demo", seeds: int = 5,
                   shapes: list[str] | None = None, shape_seeds: int = 1) -> dict:
    """The readings group of ``ablate(scene=, out=, store=, groups=)`` on every generated scene, in ``work``.

    Prefect must be configured under ``work`` (an embedded server of its own) before ``ablate``'s module
    imported it; ``pastel bench readings`` does so.
    """
    from pastel_core.fileio.store import StoreSpec
    from pastel_core.synth.generate import generate_scene

    shapes = shapes or ["room", "tabletop", "orbit"]
    scenes = [("arc", s) for s in range(seeds)] + [(shape, s) for shape in shapes for s in range(shape_seeds)]
    tables = {}
    for shape, seed in scenes:
        name = f"{preset}-{shape}-seed{seed}"
        scene = work / "scenes" / name
        if not scene.exists():
            generate_scene(scene, preset, seed, shape=shape)
        tables[name] = (shape, ablate(scene=scene, out=work / "runs" / name, store=StoreSpec(root=work / "store"),
                                      groups=(GROUP,)))
    summary = summarise(tables)
    return {"preset": preset, "work": str(work), "scenes": {name: {"shape": shape, "rows": {
        r.variant: r.metrics.get(METRIC) for r in table.rows}} for name, (shape, table) in tables.items()},
        **summary, "markdown": markdown(summary)}
