"""``ablate`` on the tiny scene: every table, variants sharing cached stages,
the paper's rows beside ours."""

import json
from pathlib import Path

import pytest

from pastel_core.artifacts.jobs import SceneStatus
from pastel_core.fileio.store import StoreSpec
from pastel_core.jobs.presets import preset_params
from pastel_core.params import with_overrides

pytestmark = [pytest.mark.e2e, pytest.mark.timeout(1200)]

#: Table 4 and the epsilon sweep (7 runs); the demo scene's full tables are in docs/jobs.md.
GROUPS_TESTED = ("components", "epsilon")
#: What is tested is the table, not its figures: the smoke preset with views of 13 steps instead of 49 and a
#: quarter of its refinement (the prior, the refinement and the render are most of a variant's cost).
SHORT = {"trajectory.num_steps": 13, "refine.steps": 10}


@pytest.fixture(scope="module")
def table(tiny_scene, tmp_path_factory, prefect_harness):
    from flows.ablate import ablate

    work = tmp_path_factory.mktemp("ablate")
    return ablate(scene=tiny_scene, out=work / "out", store=StoreSpec(root=work / "store"),
                  params=with_overrides(preset_params("smoke"), SHORT, origin="the ablation test"),
                  groups=GROUPS_TESTED), work


def test_every_variant_runs_and_has_its_paper_row(table):
    result, work = table
    assert [r.group for r in result.rows].count("components") == 6
    assert all(r.status is SceneStatus.COMPLETED for r in result.rows), [r.error for r in result.rows]
    assert all(r.paper.get("psnr") for r in result.rows)
    assert all(r.metrics["psnr"] is not None for r in result.rows)
    text = (work / "out" / "ablation.md").read_text()
    for group in GROUPS_TESTED:
        assert f"## {group}" in text
    assert "## Orderings" in text and "w/o strategic supervision" in text
    assert json.loads((work / "out" / "ablation.json").read_text())["scene"] == result.scene


def test_variants_share_cached_stages(table):
    result, _ = table
    rows = {(r.group, r.variant): r for r in result.rows}
    assert rows[("components", "Full model")].reran == ("ingest", "estimate", "panorama", "trajectory", "expand",
                                                        "prior", "fit", "refine", "render", "evaluate")
    for eps in ("0.1", "0.5"):
        assert rows[("epsilon", eps)].reran == ("refine", "render", "evaluate")
    assert rows[("components", "w/o strategic supervision")].reran == ("refine", "render", "evaluate")
    assert rows[("components", "w/o view expansion")].reran == ("expand", "prior", "refine", "render", "evaluate")
    for variant in ("w/o panorama (linear)", "Cartesian-TopK", "w/o trajectory alignment"):
        assert rows[("components", variant)].reran == ("trajectory", "expand", "prior", "refine", "render",
                                                       "evaluate")  # the fit never depends on the trajectories
    # the default row of every sweep is the full model's run, not a second one
    assert rows[("epsilon", "0.3")].run_dir == rows[("components", "Full model")].run_dir
    assert rows[("components", "w/o strategic supervision")].metrics != rows[("components", "Full model")].metrics


def test_each_variant_keeps_its_own_artifacts(table):
    """The variants run one scene: without their own keys each would replace the others' metrics table,
    figures and report link in the UI."""
    from prefect import get_client
    from prefect.client.schemas.filters import ArtifactFilter, ArtifactFilterKey

    result, _ = table
    completed = {Path(r.run_dir).name for r in result.rows if r.status is SceneStatus.COMPLETED}
    assert len(completed) >= 2
    keys = [f"metrics-{result.scene.lower()}-{name}" for name in sorted(completed)]
    with get_client(sync_client=True) as client:
        found = {a.key for a in client.read_artifacts(artifact_filter=ArtifactFilter(
            key=ArtifactFilterKey(any_=keys)))}
    assert found == set(keys)
