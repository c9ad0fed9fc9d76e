"""``reconstruct_dataset`` on three tiny scenes, one broken: the other two
finish, the summary says which failed and why, a second run reuses every
completed stage; ``pastel dataset`` exits non-zero with one line per failure."""

import json

import pytest

from pastel_core.artifacts.jobs import SceneStatus
from tests.helpers.cli import pastel

pytestmark = [pytest.mark.e2e, pytest.mark.timeout(1200)]


def test_failing_scene_is_reported_and_the_others_finish(tiny_dataset_job):
    summary, work, _ = tiny_dataset_job
    by_name = {o.scene: o for o in summary.scenes}
    assert list(by_name) == ["a-tiny0", "b-tiny1", "c-broken"]
    assert by_name["a-tiny0"].status is SceneStatus.COMPLETED and by_name["b-tiny1"].status is SceneStatus.COMPLETED
    bad = by_name["c-broken"]
    assert bad.status is SceneStatus.FAILED and bad.failed_stage == "ingest"
    assert "training depth is missing" in bad.error and "c-broken" in bad.error
    for name in ("a-tiny0", "b-tiny1"):
        assert by_name[name].metrics["psnr"] > 15
        assert (work / "out" / name / "metrics.md").exists()
    assert summary.mean_metrics["psnr"] == pytest.approx(
        (by_name["a-tiny0"].metrics["psnr"] + by_name["b-tiny1"].metrics["psnr"]) / 2)
    text = (work / "out" / "summary.md").read_text()
    assert "2 of 3 scenes completed" in text and "| c-broken | failed |" in text and "ingest: SceneError" in text
    assert json.loads((work / "out" / "summary.json").read_text())["scenes"][2]["failed_stage"] == "ingest"
    page = (work / "out" / "report.html").read_text()
    assert 'href="a-tiny0/report.html"' in page and 'src="b-tiny1/report_files/thumbnail.png"' in page
    assert "c-broken/report.html" in page and "training depth is missing" in page  # its page says why
    for name in ("a-tiny0", "b-tiny1", "c-broken"):
        assert (work / "out" / name / "report.html").is_file()
    assert (work / "out" / "b-tiny1" / "report_files" / "thumbnail.png").is_file()


def test_heavy_stages_never_overlap(tiny_dataset_job):
    """heavy_at_once=1: the prior, fit, refine and render bodies of the two scenes ran one at a time."""
    summary, work, _ = tiny_dataset_job
    from pastel_core.artifacts.report import RunReport

    reports = [RunReport.model_validate_json((work / "out" / n / "report.json").read_text())
               for n in ("a-tiny0", "b-tiny1")]
    heavy = sum(s.compute_seconds for r in reports for s in r.stages if s.name in ("prior", "fit", "refine", "render"))
    assert heavy > 0
    assert summary.seconds >= heavy * 0.95  # serialised: the job lasts at least as long as all heavy bodies


def test_summary_is_a_table_artifact(tiny_dataset_job):
    from prefect.client.orchestration import get_client
    from prefect.client.schemas.filters import ArtifactFilter, ArtifactFilterKey

    with get_client(sync_client=True) as client:
        arts = client.read_artifacts(artifact_filter=ArtifactFilter(key=ArtifactFilterKey(any_=[
            f"dataset-{tiny_dataset_job[0].root.split('/')[-1].lower()}-summary"])))
    assert arts and arts[0].type == "table"


def test_second_run_reuses_completed_stages_and_cli_exits_non_zero(tiny_dataset_job, tiny_dataset, tmp_path):
    _, work, store = tiny_dataset_job
    result = pastel("dataset", tiny_dataset, "--out", tmp_path / "out", "--store", store.root, "--work",
                     tmp_path / "work", "--preset", "smoke", "--scenes-at-once", "3")
    assert result.returncode == 1, result.stderr[-3000:]
    summary = json.loads((tmp_path / "out" / "summary.json").read_text())
    cached = {s["scene"]: s["cached_stages"] for s in summary["scenes"]}
    assert cached == {"a-tiny0": 10, "b-tiny1": 10, "c-broken": 0}
    errors = [line for line in result.stderr.splitlines() if line.startswith("pastel:")]
    assert len(errors) == 1 and "c-broken failed: ingest: SceneError" in errors[0] and "log: " in errors[0]
    assert "Traceback" not in result.stderr
    assert "c-broken" in result.stdout and "failed" in result.stdout
    log = errors[0].rsplit("log: ", 1)[1].rstrip(")")
    assert "training depth is missing" in open(log).read()


def test_worker_processes_share_one_server(tiny_dataset, tiny_dataset_job, tmp_path):
    """--workers 2: scenes run in a process pool whose workers use the CLI's one local server. The workers
    find a-tiny0's stages in the session dataset job's store (cache hits: it is the same scene with the same
    parameters, and nothing is written there); c-broken's ingest runs and fails in its worker."""
    result = pastel("dataset", tiny_dataset, "--out", tmp_path / "out", "--work", tmp_path / "work", "--preset",
                    "smoke", "--workers", "2", "--only", "a-tiny0", "c-broken", "--store",
                    tiny_dataset_job[2].root, "--json",
                    env_extra={"PREFECT_LOGGING_LEVEL": "INFO"})  # a worker's own server would say so on stderr
    assert result.returncode == 1, result.stderr[-3000:]
    summary = json.loads((tmp_path / "out" / "summary.json").read_text())
    assert json.loads(result.stdout) == summary  # --json: the summary alone on stdout, the logs on stderr
    assert [(s["scene"], s["status"]) for s in summary["scenes"]] == [("a-tiny0", "completed"),
                                                                       ("c-broken", "failed")]
    assert summary["scenes"][0]["metrics"]["psnr"] > 15 and summary["scenes"][0]["cached_stages"] == 10
    assert "Starting temporary server" not in result.stderr  # no worker started its own
    assert "Error logging to API" not in result.stderr  # the run logs went to the server before it stopped
    (log,) = (tmp_path / "work" / "logs").glob("dataset-*.log")
    assert log.read_text().count("Starting temporary server") == 1  # the CLI's shared one


@pytest.mark.parametrize("runner", ["dask", "ray"])
def test_cluster_workers_share_one_server(runner, tiny_dataset, tiny_dataset_job, tmp_path):
    """A two-worker local Dask or Ray cluster runs the scenes; its workers use the CLI's one local server, and a
    failing scene still leaves the other to finish. (a-tiny0 from the session dataset job's store, as above.)"""
    result = pastel("dataset", tiny_dataset, "--out", tmp_path / "out", "--work", tmp_path / "work", "--preset",
                    "smoke", "--runner", runner, "--workers", "2", "--only", "a-tiny0", "c-broken", "--store",
                    tiny_dataset_job[2].root, env_extra={"PREFECT_LOGGING_LEVEL": "INFO"})
    assert result.returncode == 1, result.stderr[-3000:]
    summary = json.loads((tmp_path / "out" / "summary.json").read_text())
    assert [(s["scene"], s["status"]) for s in summary["scenes"]] == [("a-tiny0", "completed"),
                                                                       ("c-broken", "failed")]
    assert summary["scenes"][0]["metrics"]["psnr"] > 15 and summary["scenes"][0]["cached_stages"] == 10
    assert "Starting temporary server" not in result.stderr and "Error logging to API" not in result.stderr
    (log,) = (tmp_path / "work" / "logs").glob("dataset-*.log")
    text = log.read_text()
    assert text.count("Starting temporary server") == 1 and f"on the {runner} runner" in text


def test_a_dataset_of_mixed_layouts(tiny_scene, tmp_path):
    """Kubric-4D and NSFF in one dataset root, each through its loader and the estimate stage (videos: the
    cockatoo test of test_cli.py)."""
    from pastel_core.synth import export

    root = tmp_path / "mixed"
    export.export_kubric(tiny_scene, root / "scn00001")
    export.export_nsff(tiny_scene, root / "nsff")
    result = pastel("dataset", root, "--out", tmp_path / "out", "--work", tmp_path / "work", "--preset", "smoke",
                     "--set", "ingest.factor=1", "--no-progress")
    summary = json.loads((tmp_path / "out" / "summary.json").read_text())
    status = {s["scene"]: (s["status"], s.get("error")) for s in summary["scenes"]}
    assert status["scn00001"][0] == "completed" and status["nsff"][0] == "completed", (status, result.stderr[-2000:])
    assert summary["scenes"][[s["scene"] for s in summary["scenes"]].index("scn00001")]["metrics"]["psnr"] > 10
    assert result.returncode == 0
