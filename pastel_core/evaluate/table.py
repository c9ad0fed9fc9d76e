"""The metric table in the layout of the paper's Table 1 (Markdown)."""

from pastel_core.artifacts.evaluate import SplitScore
from pastel_core.evaluate.holdout import CAVEAT, HOLDOUT
from pastel_core.evaluate.protocols import Protocol

#: Columns of each split's table: (label, metric key), as in the paper's Table 1.
SPLIT_COLUMNS = {
    "val": (("PSNR", "psnr"), ("SSIM", "ssim"), ("LPIPS", "lpips"), ("mPSNR", "mpsnr"), ("mSSIM", "mssim"),
            ("mLPIPS", "mlpips")),
    "beyond": (("PSNR", "psnr"), ("SSIM", "ssim"), ("LPIPS", "lpips"), ("PSNR unseen", "psnr_unseen"),
               ("SSIM unseen", "ssim_unseen"), ("LPIPS unseen", "lpips_unseen")),
    HOLDOUT: (("PSNR", "psnr"), ("SSIM", "ssim"), ("LPIPS", "lpips"), ("PSNR static", "psnr_static"),
              ("SSIM static", "ssim_static"), ("LPIPS static", "lpips_static")),
}


def metric_order(keys) -> list[str]:
    """Metric keys as the tables order them: the val columns, then the other splits' own, then each other
    split's (``<split>_<key>``), then anything else by name."""
    order = [k for _, k in SPLIT_COLUMNS["val"]]
    order += [k for split in SPLIT_COLUMNS for _, k in SPLIT_COLUMNS[split] if k not in order]
    order += [f"{split}_{k}" for split, columns in SPLIT_COLUMNS.items() if split != "val" for _, k in columns]
    rank = {k: i for i, k in enumerate(order)}
    return sorted(keys, key=lambda k: (rank.get(k, len(rank)), k))


def format_metric(value: float | None, key: str, signed: bool = False) -> str:
    """A metric as every table shows it: PSNR (dB) with 2 decimals, the others with 3; None is n/a."""
    if value is None:
        return "n/a"
    digits = 2 if "psnr" in key else 3
    return f"{value:+.{digits}f}" if signed else f"{value:.{digits}f}"


def split_tables(scores) -> list[tuple[str, list[SplitScore], list[tuple[str, str]]]]:
    """Per split, in first-seen order: (split, its scores in method order, the columns its means have)."""
    out = []
    for split in dict.fromkeys(s.split for s in scores):
        rows = [s for s in scores if s.split == split]
        out.append((split, rows, [c for c in SPLIT_COLUMNS.get(split, SPLIT_COLUMNS["val"]) if c[1] in rows[0].mean]))
    return out


def metric_table(scene: str, protocol: Protocol, scores: list[SplitScore], lpips_reason: str | None) -> str:
    """One table per split, one row per method, columns as in the paper's Table 1."""
    lines = [f"### {scene}: protocol `{protocol.name}` ({protocol.description})", ""]
    if not scores:
        return "\n".join(lines + ["No evaluation views: the scene has no val, beyond or holdout split with images."])
    for split, rows, columns in split_tables(scores):
        lines += [f"**{split}** ({len(rows[0].frames)} frames, {rows[0].width}x{rows[0].height})", "",
                  "| Method | " + " | ".join(c[0] for c in columns) + " |", "|---|" + "---|" * len(columns)]
        lines += [f"| {s.method} | " + " | ".join(format_metric(s.mean.get(k), k) for _, k in columns) + " |"
                  for s in rows]
        lines.append("")
    lines.append("PSNR in dB and SSIM: higher is better; LPIPS: lower is better.")
    if any(s.split == HOLDOUT for s in scores):
        lines.append(f"{HOLDOUT}: {CAVEAT}.")
    if lpips_reason:
        lines.append(f"LPIPS unavailable: {lpips_reason}")
    return "\n".join(lines)
