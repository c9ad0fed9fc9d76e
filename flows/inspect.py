"""``pastel inspect``: the validated manifest of a scene folder or a run folder."""

import json
from pathlib import Path

from pastel_core.artifacts.models import SceneArtifact
from pastel_core.artifacts.panorama import PanoramaArtifact
from pastel_core.artifacts.report import RunReport
from pastel_core.artifacts.trajectory import TrajectoryArtifact
from pastel_core.errors import SceneError
from pastel_core.fileio.dycheck import read_json
from pastel_core.scenes.summary import summarize_scene

#: Manifest model of each stage's ``stages/<name>.json``.
STAGE_MANIFESTS = {"ingest": SceneArtifact, "estimate": SceneArtifact, "panorama": PanoramaArtifact,
                   "trajectory": TrajectoryArtifact}


def inspect_run(run_dir: Path) -> dict:
    report = RunReport.model_validate(read_json(run_dir / "report.json"))
    stages = {}
    for record in report.stages:
        if record.manifest is None:
            continue
        path = run_dir / record.manifest
        model = STAGE_MANIFESTS.get(record.name)
        data = read_json(path)
        stages[record.name] = model.model_validate(data).model_dump(mode="json") if model else data
    return {"kind": "run", "report": report.model_dump(mode="json"), "manifests": stages}


def inspect_path(path: Path, factor: int = 2) -> dict:
    """A JSON-ready description of a run folder (report.json) or a scene folder."""
    path = Path(path)
    if (path / "report.json").is_file():
        return inspect_run(path)
    if not path.exists():
        raise SceneError(path, "does not exist")
    summary = summarize_scene(path, factor)
    return {"kind": "scene", **json.loads(summary.model_dump_json())}
