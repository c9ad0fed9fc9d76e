"""``pastel bench readings``' summary on hand-made ablation tables (the whole
pipeline per reading is what the bench itself runs; here only the arithmetic)."""

import statistics

import pytest

from bench.readings import METRIC, markdown, summarise
from pastel_core.artifacts.jobs import AblationRow, AblationTable, SceneStatus
from pastel_core.jobs.ablation import select_variants

READINGS = [v.name for v in select_variants(("readings",))]


def _table(scene: str, values: dict[str, float | None]) -> AblationTable:
    rows = tuple(AblationRow(group="readings", variant=name, overrides={}, run_dir=name, reran=(),
                             status=SceneStatus.FAILED if value is None else SceneStatus.COMPLETED,
                             metrics={} if value is None else {METRIC: value}) for name, value in values.items())
    return AblationTable(scene=scene, rows=rows, orderings=(), markdown="")


def test_means_spreads_and_paired_differences_per_shape():
    default, alpha, start, omega = READINGS
    tables = {
        "a0": ("arc", _table("a0", {default: 20.0, alpha: 21.0, start: 19.0, omega: 20.0})),
        "a1": ("arc", _table("a1", {default: 18.0, alpha: 18.5, start: 18.0, omega: None})),
        "r0": ("room", _table("r0", {default: 15.0, alpha: 14.0, start: 16.0, omega: 15.5})),
    }
    out = summarise(tables)
    assert out["default"] == default and list(out["readings"]) == READINGS
    arc = out["readings"][alpha]["shapes"]["arc"]
    assert arc[METRIC]["mean"] == pytest.approx(19.75) and arc[METRIC]["std"] == pytest.approx(
        statistics.stdev([21.0, 18.5]))
    assert arc["minus_default"]["mean"] == pytest.approx(0.75) and arc["beats_default"] == 2
    every = out["readings"][alpha]["shapes"]["all"]
    assert every["minus_default"]["n"] == 3 and every["minus_default"]["min"] == pytest.approx(-1.0)
    assert every["beats_default"] == 2
    # A failed reading is left out of its scene, not counted as zero.
    assert out["readings"][omega]["shapes"]["arc"]["minus_default"]["n"] == 1
    assert out["readings"][omega]["shapes"]["room"]["minus_default"]["mean"] == pytest.approx(0.5)
    assert out["readings"][default]["shapes"]["all"]["minus_default"]["max"] == 0.0
    assert out["readings"][start]["shapes"]["room"][METRIC] == {"n": 1, "mean": 16.0, "std": 0.0, "min": 16.0,
                                                                "max": 16.0}

    table = markdown(out)
    assert f"| {alpha} | 19.75 +- {statistics.stdev([21.0, 18.5]):.2f} (2) | 14.00 +- 0.00 (1) |" in table
    assert f"| {alpha} | +0.75 [+0.50, +1.00], 2/2 better | -1.00 [-1.00, -1.00], 0/1 better |" in table
    assert table.count(f"| {default} |") == 1  # the default has no difference row
