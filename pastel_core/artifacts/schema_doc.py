"""Render ``docs/artifacts.md`` from the manifest schemas.

Regenerate with ``python -m pastel_core.artifacts.schema_doc > docs/artifacts.md``;
``tests/artifacts/test_schema_doc.py`` fails when the page is out of date.
"""

import sys

from pydantic import BaseModel

from pastel_core.artifacts import expand, jobs, models, panorama, prior, report, trajectory

#: Documented models, in reading order.
DOCUMENTED: tuple[type[BaseModel], ...] = (
    models.ArtifactRef, models.Sim3, models.SceneSource, models.SplitArtifact, models.IngestStats,
    models.SceneArtifact, panorama.PanoramaStats, panorama.PanoramaArtifact, trajectory.CoverageReport,
    trajectory.TrajectoryRecord, trajectory.TrajectoryArtifact, expand.StaticCloudArtifact, expand.WarpedTrajectory,
    expand.WarpedSplit, expand.ExpandStats, expand.ExpandArtifact, prior.FilledTrajectory, prior.PriorArtifact,
    report.StageRecord, report.RunReport, jobs.SceneOutcome, jobs.DatasetSummary, jobs.MetricComparison,
    jobs.BenchmarkRecord, jobs.AblationRow, jobs.AblationTable,
)


def _type_name(annotation) -> str:
    text = getattr(annotation, "__name__", None) if not getattr(annotation, "__args__", None) else None
    text = text or str(annotation).replace("typing.", "")
    for mod in ("pastel_core.artifacts.models.", "pastel_core.artifacts.report.", "pastel_core.artifacts.panorama.",
                "pastel_core.artifacts.trajectory.", "pastel_core.artifacts.expand.",
                "pastel_core.artifacts.prior.", "pastel_core.artifacts.jobs.", "pathlib."):
        text = text.replace(mod, "")
    return text.replace("|", "\\|")


def render() -> str:
    lines = [
        "# Artifacts",
        "",
        "Generated from the pydantic schemas by `python -m pastel_core.artifacts.schema_doc`; do not edit.",
        "Every manifest is frozen (`extra=\"forbid\"`); arrays live in the content-addressed store and are",
        "referenced by `ArtifactRef` (path, SHA-256, shape, dtype, meaning).",
        "",
    ]
    for model in DOCUMENTED:
        lines += [f"## {model.__name__}", "", (model.__doc__ or "").strip().splitlines()[0], "",
                  "| field | type | description |", "|---|---|---|"]
        for name, field in model.model_fields.items():
            lines.append(f"| `{name}` | `{_type_name(field.annotation)}` | {field.description or ''} |")
        lines.append("")
    return "\n".join(lines + _scene4d_section())


def _scene4d_section() -> list[str]:
    """``OUT/exports/scene4d.npz`` (``pastel_core.exports.scene4d``): its arrays, and how to move it."""
    from pastel_core.exports.scene4d import POSITIONS_SNIPPET, SCHEMA

    lines = ["## scene4d.npz (OUT/exports/)", "",
             "The whole dynamic scene, written after the evaluate stage and by `pastel export`: an uncompressed NPZ "
             "(`np.load`, no pickle). Ns static Gaussians, Nd dynamic ones, K motion bases, T frames (the "
             "training frames).",
             "", "| array | dtype, shape | meaning |", "|---|---|---|"]
    lines += [f"| `{name}` | {shape} | {meaning} |" for name, (shape, meaning) in SCHEMA.items()]
    lines += ["", "A dynamic Gaussian at frame t blends the bases' 6D rotations and translations with its weights, "
              "turns the blended 6D vector into a rotation (Gram-Schmidt on its two rows), and moves its canonical "
              "centre (and orientation) by it; static Gaussians do not move. With NumPy alone:", "",
              "```python", POSITIONS_SNIPPET.rstrip(), "```", ""]
    return lines


if __name__ == "__main__":
    sys.stdout.write(render())
