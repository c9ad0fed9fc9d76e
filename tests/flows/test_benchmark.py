"""``benchmark`` twice: the second night is compared with the first and with the
paper; a doctored better past makes the third night a flagged regression
(``pastel nightly`` exits 3)."""

import json

import pytest

from pastel_core.artifacts.jobs import BenchmarkRecord
from pastel_core.fileio.store import StoreSpec
from tests.helpers.cli import pastel

pytestmark = [pytest.mark.e2e, pytest.mark.timeout(1200)]


@pytest.fixture(scope="module")
def two_nights(tiny_scene, tmp_path_factory, prefect_harness):
    from flows.benchmark import benchmark

    work = tmp_path_factory.mktemp("bench-job")
    store = StoreSpec(root=work / "store")
    nights = [benchmark(root=tiny_scene, out=work / "out", store=store, dataset="dycheck", preset="smoke")
              for _ in range(2)]
    return nights, work, store


def test_first_night_has_nothing_to_compare(two_nights):
    (first, _), work, _ = two_nights
    assert first.previous is None
    assert all(c.previous is None and not c.regression for c in first.comparison)
    psnr = next(c for c in first.comparison if c.metric == "psnr")
    assert psnr.paper == 18.54 and psnr.current > 15


def test_second_night_compares_with_the_first(two_nights):
    (first, second), work, _ = two_nights
    history = sorted((work / "out" / "history" / "dycheck-smoke").glob("*.json"))
    assert len(history) == 2 and second.previous == str(history[0])
    assert BenchmarkRecord.model_validate_json(history[1].read_text()) == second
    for c in second.comparison:
        if c.current is not None:
            assert c.change == pytest.approx(0.0) and not c.regression  # same code, same results (cached)
    text = (work / "out" / "benchmark.md").read_text()
    assert "| psnr |" in text and "18.54" in text and "Previous:" in text
    page = (work / "out" / "report.html").read_text()
    assert "Benchmark dycheck (smoke)" in page and ">18.54<" in page and "Previous record" in page
    # A 32x24 synthetic scene beside DyCheck's published numbers: said to be not comparable, and why.
    assert any("evaluated at 32x24, the table at 360x480" in r for r in second.not_comparable)
    assert "**Not comparable with the paper's table:**" in text and 'id="not-comparable"' in page
    assert f'href="runs/{second.summary.scenes[0].scene}/report.html"' in page
    assert (work / "out" / "runs" / "report.html").is_file()  # the dataset job's own page


def test_regression_is_flagged_and_the_cli_exits_3(two_nights, tiny_scene, tmp_path):
    (_, second), work, store = two_nights
    history = sorted((work / "out" / "history" / "dycheck-smoke").glob("*.json"))
    doctored = json.loads(history[-1].read_text())
    doctored["summary"]["mean_metrics"]["psnr"] += 1.0  # last night was 1 dB better
    history[-1].write_text(json.dumps(doctored))
    result = pastel("nightly", tiny_scene, "--out", work / "out", "--store", store.root, "--work",
                     tmp_path / "work", "--dataset", "dycheck", "--preset", "smoke")
    assert result.returncode == 3, result.stderr[-3000:]
    assert "**REGRESSION**" in result.stdout and "| psnr |" in result.stdout


def test_a_regressed_night_is_completed_and_emits_an_event(two_nights, tiny_scene):
    """The flow itself (not the CLI): the night ends Completed, and its regression is a Prefect event."""
    from flows.benchmark import benchmark
    from flows.events import BENCHMARK_REGRESSION
    from tests.helpers.events import automation, events_of_run, received

    (_, second), work, store = two_nights
    history = sorted((work / "out" / "history" / "dycheck-smoke").glob("*.json"))
    doctored = json.loads(history[-1].read_text())
    doctored["summary"]["mean_metrics"]["psnr"] += 1.0
    history[-1].write_text(json.dumps(doctored))
    state = benchmark(root=tiny_scene, out=work / "out", store=store, dataset="dycheck", preset="smoke",
                      return_state=True)
    assert state.is_completed() and [c.metric for c in state.result().regressions] == ["psnr"]
    (event,) = events_of_run(BENCHMARK_REGRESSION, state.state_details.flow_run_id)
    assert event.payload["metric"] == "psnr" and event.payload["previous_record"] == str(history[-1])
    assert event.payload["current"] == pytest.approx(event.payload["previous"] - 1.0, abs=1e-6)
    assert automation("pastel-benchmark-regression").trigger.covers(received(event))
