"""The metric table in the layout of the paper's Table 1 (Markdown)."""

from pastel_core.artifacts.evaluate import SplitScore
from pastel_core.evaluate.protocols import Protocol

_COLUMNS = {"val": (("PSNR", "psnr"), ("SSIM", "ssim"), ("LPIPS", "lpips"), ("mPSNR", "mpsnr"), ("mSSIM", "mssim"),
                    ("mLPIPS", "mlpips")),
            "beyond": (("PSNR", "psnr"), ("SSIM", "ssim"), ("LPIPS", "lpips"), ("PSNR unseen", "psnr_unseen"),
                       ("SSIM unseen", "ssim_unseen"), ("LPIPS unseen", "lpips_unseen"))}


def _cell(value: float | None, key: str) -> str:
    if value is None:
        return "n/a"
    return f"{value:.2f}" if "psnr" in key else f"{value:.3f}"


def metric_table(scene: str, protocol: Protocol, scores: list[SplitScore], lpips_reason: str | None) -> str:
    """One table per split, one row per method, columns as in the paper's Table 1."""
    lines = [f"### {scene}: protocol `{protocol.name}` ({protocol.description})", ""]
    if not scores:
        return "\n".join(lines + ["No evaluation views: the scene has no val or beyond split with images."])
    for split in dict.fromkeys(s.split for s in scores):
        rows = [s for s in scores if s.split == split]
        columns = [c for c in _COLUMNS.get(split, _COLUMNS["val"]) if c[1] in rows[0].mean]
        lines += [f"**{split}** ({len(rows[0].frames)} frames, {rows[0].width}x{rows[0].height})", "",
                  "| Method | " + " | ".join(c[0] for c in columns) + " |", "|---|" + "---|" * len(columns)]
        lines += [f"| {s.method} | " + " | ".join(_cell(s.mean.get(k), k) for _, k in columns) + " |" for s in rows]
        lines.append("")
    lines.append("PSNR in dB and SSIM: higher is better; LPIPS: lower is better.")
    if lpips_reason:
        lines.append(f"LPIPS unavailable: {lpips_reason}")
    return "\n".join(lines)
