"""``until``: a run that stops after a stage (``pastel run --until``), with the report of the stages it ran
and, from the estimate stage on, the cameras in ``OUT/exports/`` (their content: tests/scenes/
test_camera_export.py). In this process, on the session's Prefect server."""

import json

import pytest

from flows.cli import parse_args
from flows.commands import _job
from pastel_core.artifacts.report import RunReport
from pastel_core.fileio.store import StoreSpec
from pastel_core.jobs.dataset import DatasetJobConfig
from pastel_core.jobs.presets import preset_params


def test_a_run_until_estimate_has_its_cameras_and_a_report_of_two_stages(tiny_scene, tmp_path, prefect_harness):
    from flows.reconstruct import reconstruct_scene

    out = tmp_path / "run"
    report = reconstruct_scene(scene=tiny_scene, out=out, store=StoreSpec(root=tmp_path / "store"),
                               params=preset_params("smoke"), until="estimate")
    assert [s.name for s in report.stages] == ["ingest", "estimate"] and report.status == "completed"
    assert report.until == "estimate" and report.metrics == {}
    assert RunReport.model_validate_json((out / "report.json").read_text()) == report
    assert sorted(p.name for p in (out / "stages").iterdir()) == ["estimate.json", "ingest.json"]
    assert report.exports == {"transforms": "exports/transforms.json", "colmap": "exports/colmap/sparse/0",
                              "images": "exports/images"}
    frames = json.loads((out / report.exports["transforms"]).read_text())["frames"]
    assert all((out / "exports" / f["file_path"]).is_file() for f in frames)
    assert (out / report.exports["colmap"] / "images.bin").is_file()
    assert (out / "report.html").is_file()  # the page of a partial run
    assert not (out / "metrics.md").exists()


def test_until_ingest_stops_before_any_camera_exists(tiny_scene, tmp_path, prefect_harness):
    from flows.reconstruct import reconstruct_scene

    report = reconstruct_scene(scene=tiny_scene, out=tmp_path / "run", store=StoreSpec(root=tmp_path / "store"),
                               params=preset_params("smoke"), until="ingest")
    assert [s.name for s in report.stages] == ["ingest"] and report.exports == {}
    assert not (tmp_path / "run" / "exports").exists()


def test_an_unknown_stage_is_refused_before_any_work(capsys):
    with pytest.raises(SystemExit) as stop:
        parse_args(["run", "scene", "--out", "x", "--until", "estimat"])
    assert stop.value.code == 2 and "invalid choice: 'estimat'" in capsys.readouterr().err
    assert _job(parse_args(["dataset", "root", "--out", "x", "--until", "fit"])).until == "fit"
    assert _job(parse_args(["nightly", "root", "--out", "x"])).until is None  # a benchmark runs every stage
    with pytest.raises(ValueError, match="'fitt' is not a stage; the stages are ingest, estimate"):
        DatasetJobConfig(until="fitt")


def test_a_dataset_job_until_estimate_exports_every_scenes_cameras(tiny_dataset, tmp_path, prefect_harness):
    from flows.dataset import reconstruct_dataset

    summary = reconstruct_dataset(root=tiny_dataset, out=tmp_path / "out", store=StoreSpec(root=tmp_path / "store"),
                                  params=preset_params("smoke"),
                                  job=DatasetJobConfig(only=("a-tiny0", "c-broken"), until="estimate"))
    status = {o.scene: o.status.value for o in summary.scenes}
    assert status == {"a-tiny0": "completed", "c-broken": "failed"}  # the broken one still fails at ingest
    assert (tmp_path / "out" / "a-tiny0" / "exports" / "transforms.json").is_file()
    report = RunReport.model_validate_json((tmp_path / "out" / "a-tiny0" / "report.json").read_text())
    assert [s.name for s in report.stages] == ["ingest", "estimate"] and report.until == "estimate"
    assert (tmp_path / "out" / "summary.md").is_file()


def test_a_run_on_its_own_exports_estimates_depth_with_the_exported_cameras(tiny_scene, tmp_path,
                                                                            prefect_harness):
    """The exports folder is a scene (the ``transforms`` layout): its cameras are kept, its depth estimated."""
    from flows.reconstruct import reconstruct_scene
    from pastel_core.artifacts.models import SceneArtifact, SceneKind

    store = StoreSpec(root=tmp_path / "store")
    reconstruct_scene(scene=tiny_scene, out=tmp_path / "a", store=store, params=preset_params("smoke"),
                      until="estimate")
    params = preset_params("smoke").model_copy(update={"ingest": preset_params("smoke").ingest.model_copy(
        update={"factor": 1})})
    report = reconstruct_scene(scene=tmp_path / "a" / "exports", out=tmp_path / "b", store=store, params=params,
                               until="estimate")
    scene = SceneArtifact.model_validate_json((tmp_path / "b" / "stages" / "estimate.json").read_text())
    assert scene.source.kind is SceneKind.TRANSFORMS and report.status == "completed"
    assert "depth" in scene.estimated and "poses" not in scene.estimated, scene.estimated
