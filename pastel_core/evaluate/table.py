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


def metric_table(scene: str, method: str, protocol: Protocol, scores: list[SplitScore], lpips_reason: str | None,
                 ) -> str:
    lines = [f"### {scene}: protocol `{protocol.name}` ({protocol.description})", ""]
    if not scores:
        return "\n".join(lines + ["No evaluation views: the scene has no val or beyond split with images."])
    for score in scores:
        columns = [c for c in _COLUMNS.get(score.split, _COLUMNS["val"]) if c[1] in score.mean]
        lines += [f"**{score.split}** ({len(score.frames)} frames, {score.width}x{score.height})", "",
                  "| Method | " + " | ".join(c[0] for c in columns) + " |",
                  "|---|" + "---|" * len(columns),
                  f"| {method} | " + " | ".join(_cell(score.mean.get(k), k) for _, k in columns) + " |", ""]
    lines.append("PSNR in dB and SSIM: higher is better; LPIPS: lower is better.")
    if lpips_reason:
        lines.append(f"LPIPS unavailable: {lpips_reason}")
    return "\n".join(lines)
