"""End-to-end: reconstruct_scene on the tiny synthetic scene, twice, under a
temporary Prefect server; the second run must be all cache hits."""

import json
import os

import numpy as np
import pytest

from pastel_core.artifacts.evaluate import EvaluationArtifact
from pastel_core.artifacts.expand import ExpandArtifact
from pastel_core.artifacts.models import SceneArtifact
from pastel_core.fileio.store import ArtifactStore, StoreSpec

pytestmark = [pytest.mark.e2e, pytest.mark.timeout(1200)]


@pytest.fixture
def run_flow(prefect_harness, tmp_path):
    from flows.reconstruct import reconstruct_scene

    store = StoreSpec(root=tmp_path / "store")

    def run(scene, out_name):
        return reconstruct_scene(scene=scene, out=tmp_path / out_name, store=store), tmp_path / out_name

    return run, store


def test_second_run_is_all_cache_hits_and_damage_forces_rerun(run_flow, tiny_scene_copy):
    run, store_spec = run_flow
    first, out1 = run(tiny_scene_copy, "run1")
    assert first.status == "completed"
    assert [(s.name, s.status.value) for s in first.stages] == [
        ("ingest", "completed"), ("estimate", "completed"), ("panorama", "completed"), ("trajectory", "completed"),
        ("expand", "completed"),
        ("prior", "completed"), ("fit", "completed"), ("refine", "completed"), ("render", "completed"),
        ("evaluate", "completed")]
    for name in ("panorama", "coverage", "top_view"):
        assert (out1 / "figures" / f"trajectory-{name}.png").stat().st_size > 1000
    assert (out1 / "figures" / "fit-loss_curve.png").stat().st_size > 1000
    report = json.loads((out1 / "report.json").read_text())
    assert report["stages"][0]["manifest"] == "stages/ingest.json"
    manifest = SceneArtifact.model_validate_json((out1 / "stages" / "ingest.json").read_text())
    store = ArtifactStore(store_spec)
    rgb = store.get_array(manifest.splits["train"].rgb)
    assert rgb.dtype == np.uint8 and rgb.shape[0] == manifest.stats.num_train
    expanded = ExpandArtifact.model_validate_json((out1 / "stages" / "expand.json").read_text())
    assert len(expanded.trajectories) == 8 and all(store.is_intact(r) for r in expanded.refs())
    scores = EvaluationArtifact.model_validate_json((out1 / "stages" / "evaluate.json").read_text())
    assert [(s.method, s.split) for s in scores.splits][:2] == [("pastel", "val"), ("pastel", "beyond")]
    assert {s.method for s in scores.splits} == {"pastel", "pastel + panorama background", "4DGS fit only (no prior)",
                                                 "warp + panorama prior"}
    assert all(store.is_intact(r) for r in scores.refs())
    assert set(json.loads((out1 / "mean_metrics_dict.json").read_text())) == {"psnr", "ssim", "lpips", "mpsnr",
                                                                             "mssim", "mlpips"}
    assert "| pastel |" in (out1 / "metrics.md").read_text()
    assert len(list((out1 / "error_maps" / "pastel" / "beyond").glob("*.png"))) == len(scores.splits[1].frames)

    second, _ = run(tiny_scene_copy, "run2")
    assert all(s.cache_hit for s in second.stages)
    assert [s.status.value for s in second.stages] == ["cached"] * 10

    # A damaged store object is detected and the stage recomputed.
    damaged = store.path_of(manifest.splits["train"].depth_m)
    os.chmod(damaged, 0o644)
    damaged.unlink()
    third, _ = run(tiny_scene_copy, "run3")
    assert [s.status.value for s in third.stages] == ["completed"] + ["cached"] * 9
    assert store.is_intact(manifest.splits["train"].depth_m)

    # Editing the scene changes its fingerprint: no stale cache hit.
    (tiny_scene_copy / "extra.json").write_text(
        (tiny_scene_copy / "extra.json").read_text().replace('"fps": 30.0', '"fps": 24.0'))
    fourth, out4 = run(tiny_scene_copy, "run4")
    assert [s.status.value for s in fourth.stages] == ["completed"] * 10
    assert SceneArtifact.model_validate_json((out4 / "stages" / "ingest.json").read_text()).fps == 24.0


def test_failed_stage_writes_a_report(run_flow, tiny_scene_copy):
    run, _ = run_flow
    (tiny_scene_copy / "camera" / "0_00001.json").unlink()
    from pastel_core.errors import SceneError

    with pytest.raises(SceneError, match="0_00001.json"):
        run(tiny_scene_copy, "bad")
    report = json.loads((tiny_scene_copy.parent / "bad" / "report.json").read_text())
    assert report["status"] == "failed"
    assert report["stages"][0]["status"] == "failed"
    assert "0_00001.json" in report["stages"][0]["error"]
    page = (tiny_scene_copy.parent / "bad" / "report.html").read_text()
    assert "Not available: the ingest stage failed: SceneError" in page and "0_00001.json" in page
