"""The paper's ablations as parameter variants, and their tables.

Table 4 (components) and the supplementary sweeps (M, L, epsilon) and
robustness tables (depth and pose noise). Each variant is a set of dotted
overrides; variants that change only late stages share the early ones
through the cache (an epsilon sweep re-runs refine, render and evaluate).
"""

from dataclasses import dataclass, field
from typing import Any

from pastel_core.artifacts.jobs import AblationRow, Metrics, SceneStatus
from pastel_core.errors import ConfigError
from pastel_core.evaluate.table import format_metric
from pastel_core.jobs.dataset import LOWER_IS_BETTER
from pastel_core.jobs.paper import ABLATION, SUSPECT


@dataclass(frozen=True)
class Variant:
    group: str
    name: str
    overrides: dict[str, Any] = field(default_factory=dict)
    default: bool = False  # the row with the paper's default setting (the full model)


def _sweep(group: str, key: str, values: tuple, default: Any, label: str = "{}") -> list[Variant]:
    return [Variant(group, label.format(v), {} if v == default else {key: v}, v == default) for v in values]


VARIANTS: tuple[Variant, ...] = (
    Variant("components", "Full model", {}, True),
    Variant("components", "w/o panorama (linear)", {"trajectory.method": "linear"}),
    Variant("components", "Cartesian-TopK", {"trajectory.method": "cartesian-topk"}),
    Variant("components", "w/o trajectory alignment", {"trajectory.align": False}),
    Variant("components", "w/o view expansion", {"expand.merge_static": False}),
    Variant("components", "w/o strategic supervision", {"refine.strategic": False}),
    *_sweep("M", "trajectory.num_directions", (2, 8, 32), 8),
    *_sweep("L", "trajectory.num_steps", (12, 49, 196), 49),
    *_sweep("epsilon", "refine.unreliable_ssim", (0.1, 0.3, 0.5), 0.3),
    *[Variant("depth noise", f"{round(v * 100)}%", {"ingest.depth_noise_std": v} if v else {}, v == 0)
      for v in (0.0, 0.01, 0.05, 0.2)],
    *[Variant("pose noise", f"{v} deg", {"ingest.pose_noise_deg": float(v)} if v else {}, v == 0)
      for v in (0, 1, 5, 20)],
    # The planner's readings of what the paper leaves open (docs/panorama-and-trajectories.md), one change each.
    Variant("readings", "pastel's readings", {}, True),
    Variant("readings", "alpha = 2 pi / M", {"panorama.alpha_deg": None}),
    Variant("readings", "start at c_m", {"trajectory.source_schedule": "from-start"}),
    Variant("readings", "Omega_R by distance", {"panorama.omega": "distance"}),
    # The 4D scene's losses and the refinement's guard, each change alone, and all of them undone.
    Variant("4d", "pastel's defaults", {}, True),
    Variant("4d", "previous defaults", {"fit.depth_weight": 0.5, "refine.guard": False,
                                        "refine.cull_seen_seeds": False}),
    Variant("4d", "w/o covisible guard", {"refine.guard": False}),
    Variant("4d", "w/o seed culling", {"refine.cull_seen_seeds": False}),
    Variant("4d", "with rigidity 0.1", {"fit.rigidity_weight": 0.1}),
    # The fit's length (densification over its first three quarters, as the default's 450 of 600).
    *[Variant("steps", f"{n} steps", {} if n == 600 else {"fit.steps": n, "fit.densify_until": 3 * n // 4}, n == 600)
      for n in (300, 600, 1200, 2400)],
)

GROUPS: tuple[str, ...] = tuple(dict.fromkeys(v.group for v in VARIANTS))
#: Groups of pastel's own (no table of the paper to compare with).
OWN_GROUPS: tuple[str, ...] = ("readings", "4d", "steps")
#: Groups that tune the 4D scene (``pastel bench gaussians`` runs them); ``pastel ablate`` runs the others unless
#: asked.
TUNING_GROUPS: tuple[str, ...] = ("4d", "steps")
ABLATE_GROUPS: tuple[str, ...] = tuple(g for g in GROUPS if g not in TUNING_GROUPS)
#: Columns of the tables: (metric key, header).
COLUMNS: tuple[tuple[str, str], ...] = (
    ("psnr", "PSNR"), ("ssim", "SSIM"), ("lpips", "LPIPS"), ("mpsnr", "mPSNR"), ("mssim", "mSSIM"),
    ("beyond_psnr", "beyond PSNR"), ("beyond_psnr_unseen", "unseen PSNR"),
)


def select_variants(groups: tuple[str, ...]) -> list[Variant]:
    unknown = sorted(set(groups) - set(GROUPS))
    if unknown:
        raise ConfigError(f"unknown ablation group {', '.join(unknown)} (known: {', '.join(GROUPS)})")
    return [v for v in VARIANTS if v.group in groups]


def _better(a: float, b: float, key: str) -> bool:
    return a < b if key in LOWER_IS_BETTER else a > b


def orderings(rows: list[AblationRow], keys: tuple[str, ...] = ("psnr", "beyond_psnr")) -> list[str]:
    """Each of the paper's orderings (the default row beats every other row of its table, by PSNR) and
    whether this run reproduces it, on each of ``keys``."""
    out = []
    for group in dict.fromkeys(r.group for r in rows):
        members = [r for r in rows if r.group == group and r.status is SceneStatus.COMPLETED]
        default = next((r for r in members if r.overrides == {} and (group, r.variant) in ABLATION), None)
        if default is None:
            continue
        for row in members:
            if row is default:
                continue
            if (group, row.variant) in SUSPECT:
                out.append(f"[{group}] {default.variant} > {row.variant}: not checked: {SUSPECT[group, row.variant]}")
                continue
            paper_d, paper_r = default.paper.get("psnr"), row.paper.get("psnr")
            if paper_d is None or paper_r is None:
                continue
            claims = []
            for key in keys:
                ours_d, ours_r = default.metrics.get(key), row.metrics.get(key)
                if ours_d is None or ours_r is None:
                    claims.append(f"{key} n/a")
                    continue
                verdict = "reproduced" if _better(ours_d, ours_r, key) == (paper_d > paper_r) else "NOT reproduced"
                claims.append(f"{key} {ours_d:.2f} vs {ours_r:.2f}: {verdict}")
            out.append(f"[{group}] {default.variant} > {row.variant} (paper PSNR {paper_d:.2f} > {paper_r:.2f}): "
                       + "; ".join(claims))
    return out


def ablation_markdown(scene: str, rows: list[AblationRow]) -> str:
    lines = [f"# Ablations: {scene}", "",
             "Ours: the `pastel` method's val means (full-image PSNR/SSIM/LPIPS, covisibility-masked mPSNR/mSSIM) "
             "and its beyond-view means. Paper: DyCheck, Table 4 and the supplementary tables.", ""]
    for group in dict.fromkeys(r.group for r in rows):
        header = [group] + [h for _, h in COLUMNS] + ["paper PSNR", "paper SSIM", "paper LPIPS", "re-ran"]
        lines += [f"## {group}", "", "| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
        for r in (r for r in rows if r.group == group):
            if r.status is SceneStatus.FAILED:
                cells = [f"failed: {r.error}"] + [""] * (len(header) - 2)
            else:
                cells = [format_metric(r.metrics.get(k), k) for k, _ in COLUMNS]
                flag = " (?)" if (group, r.variant) in SUSPECT and r.paper else ""
                cells += [format_metric(r.paper.get(k), k) + flag for k in ("psnr", "ssim", "lpips")]
                cells += [", ".join(r.reran) or "nothing (all cached)"]
            lines.append("| " + " | ".join([r.variant] + cells) + " |")
        lines += ["", *[f"(?) {variant}: {SUSPECT[group, variant]}." for variant in
                        dict.fromkeys(r.variant for r in rows if r.group == group) if (group, variant) in SUSPECT]]
        if lines[-1]:
            lines.append("")
    return "\n".join(lines)


def paper_row(variant: Variant) -> Metrics:
    return dict(ABLATION.get((variant.group, variant.name), {}))
