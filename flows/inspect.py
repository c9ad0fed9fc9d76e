"""``pastel inspect``: the validated manifest of a scene folder or a run folder."""

import json
from pathlib import Path

from pastel_core.artifacts.manifests import STAGE_MANIFESTS
from pastel_core.artifacts.report import RunReport
from pastel_core.errors import SceneError
from pastel_core.fileio.dycheck import read_json
from pastel_core.scenes.summary import summarize_scene


def inspect_run(run_dir: Path) -> dict:
    report = RunReport.model_validate(read_json(run_dir / "report.json"))
    stages = {}
    for record in report.stages:
        if record.manifest is None:
            continue
        path = run_dir / record.manifest
        stages[record.name] = STAGE_MANIFESTS[record.name].model_validate(read_json(path)).model_dump(mode="json")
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
