"""Runs that share a store at the same time: a `pastel run` of a scene and a `pastel dataset` job over the
folder that holds it. Each stage is computed once (the other run waits for it, says so, and reuses it), both
finish with the same outputs, and every object in the store is intact. (The waiting itself, its message and
a crashed holder: tests/fileio/test_locks.py.)"""

import json
import subprocess
import sys

import pytest

from bench.reliability import ORDER, run_outputs
from pastel_core.fileio.store import sha256_file
from tests.helpers.cli import ROOT, child_env, pastel

pytestmark = [pytest.mark.e2e, pytest.mark.timeout(1200)]


def test_a_run_and_a_dataset_job_on_one_store_compute_each_stage_once(tiny_scene, tmp_path):
    store = tmp_path / "store"
    run = subprocess.Popen([sys.executable, "-m", "flows.cli", "run", str(tiny_scene), "--out", str(tmp_path / "run"),
                            "--work", str(tmp_path / "work-run"), "--store", str(store), "--preset", "smoke",
                            "--no-progress"], cwd=ROOT, env=child_env(), stdout=subprocess.DEVNULL,
                           stderr=subprocess.PIPE, text=True)
    job = pastel("dataset", tiny_scene.parent, "--out", tmp_path / "job", "--work", tmp_path / "work-job",
                  "--store", store, "--preset", "smoke", "--no-progress", "--only", tiny_scene.name)
    _, run_err = run.communicate(timeout=900)
    assert run.returncode == 0, run_err[-3000:]
    assert job.returncode == 0, job.stderr[-3000:]

    reports = [json.loads((tmp_path / "run" / "report.json").read_text()),
               json.loads((tmp_path / "job" / tiny_scene.name / "report.json").read_text())]
    computed = {s: sum(not st["cache_hit"] for r in reports for st in r["stages"] if st["name"] == s) for s in ORDER}
    # no stage computed twice, none skipped (tests/flows/test_runner.py: the job's records are committed eagerly)
    assert computed == dict.fromkeys(ORDER, 1), (computed, run_err[-1500:], job.stderr[-1500:])
    assert run_outputs(tmp_path / "run") == run_outputs(tmp_path / "job" / tiny_scene.name)
    for obj in (store / "objects").rglob("*.*"):
        assert sha256_file(obj) == obj.name.split(".")[0], obj
    assert sum(st["cache_hit"] for r in reports for st in r["stages"]) == len(ORDER)
