"""A deployment of ``reconstruct_dataset`` run the way a user runs it: a local Prefect server (loopback only),
``prefect deploy`` of deploy/prefect.yaml, ``prefect deployment run``, and a process worker that executes the
flow run, on two ``tiny`` scenes. Started and stopped by the test."""

import json
import socket
import subprocess
import sys
import time
import urllib.request
from pathlib import Path

import pytest

from pastel_core.jobs.presets import preset_params
from tests.helpers.cli import child_env

pytestmark = [pytest.mark.e2e, pytest.mark.timeout(1200)]

ROOT = Path(__file__).resolve().parents[2]
PREFECT = [sys.executable, "-m", "prefect"]


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _wait_healthy(url: str, server: subprocess.Popen, timeout: float = 180) -> None:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if server.poll() is not None:
            raise RuntimeError(f"prefect server exited with {server.returncode}")
        try:
            with urllib.request.urlopen(f"{url}/health", timeout=2) as response:
                if response.status == 200:
                    return
        except OSError:
            time.sleep(0.5)
    raise TimeoutError(f"no answer from {url}/health in {timeout} s")


@pytest.fixture
def server(tmp_path):
    """``prefect server start`` on 127.0.0.1 with its own home and database; yields the environment to use."""
    port = _free_port()
    env = child_env(
        PREFECT_HOME=str(tmp_path / "prefect"), PREFECT_SERVER_ANALYTICS_ENABLED="false", DO_NOT_TRACK="1",
        PREFECT_SERVER_DATABASE_CONNECTION_URL=f"sqlite+aiosqlite:///{tmp_path / 'prefect.db'}",
        PREFECT_API_URL=f"http://127.0.0.1:{port}/api", PREFECT_SERVER_API_HOST="127.0.0.1",
        PREFECT_LOGGING_LEVEL="INFO")
    log = open(tmp_path / "server.log", "w")
    proc = subprocess.Popen([*PREFECT, "server", "start", "--host", "127.0.0.1", "--port", str(port)], env=env,
                            stdout=log, stderr=subprocess.STDOUT, cwd=tmp_path)
    try:
        _wait_healthy(env["PREFECT_API_URL"], proc)
        yield env
    finally:
        proc.terminate()
        try:
            proc.wait(timeout=30)
        except subprocess.TimeoutExpired:
            proc.kill()
        log.close()


def _prefect(env, *args, timeout=300):
    result = subprocess.run([*PREFECT, *map(str, args)], env={**env, "COLUMNS": "300"}, cwd=ROOT,
                            capture_output=True, text=True, timeout=timeout)  # wide: tables are not cut
    assert result.returncode == 0, f"prefect {' '.join(map(str, args))}:\n{result.stdout[-3000:]}\n" \
                                   f"{result.stderr[-3000:]}"
    return result.stdout


def _listening_addresses(port: int) -> set[str]:
    """Local addresses with a socket listening on ``port`` (from /proc/net/tcp{,6})."""
    found = set()
    for table in ("/proc/net/tcp", "/proc/net/tcp6"):
        try:
            lines = Path(table).read_text().splitlines()[1:]
        except OSError:
            continue
        for line in lines:
            local, state = line.split()[1], line.split()[3]
            address, hex_port = local.rsplit(":", 1)
            if state == "0A" and int(hex_port, 16) == port:  # 0A = LISTEN
                found.add(address)
    return found


def test_a_process_worker_runs_the_dataset_deployment(server, tiny_dataset, tiny_dataset_job, tmp_path):
    """The flow run is the dataset job's over its two good scenes, whose stages the worker finds in the store
    of the session's dataset job (the same scenes and parameters: cache hits; the computation itself is
    tested there)."""
    env = server
    port = int(env["PREFECT_API_URL"].rsplit(":", 1)[1].split("/")[0])
    assert _listening_addresses(port) <= {"0100007F", "00000000000000000000000001000000"}  # 127.0.0.1, ::1

    data, store = tiny_dataset, tiny_dataset_job[2].root
    deploy_env = {**env, "PASTEL_IMAGE": "pastel:cuda", "PASTEL_DATA": str(data), "PASTEL_RESULTS": str(tmp_path)}
    _prefect(env, "work-pool", "create", "pastel-process", "--type", "process")
    _prefect(env, "work-pool", "create", "pastel-docker", "--type", "docker")
    _prefect(env, "work-pool", "create", "pastel-kubernetes", "--type", "kubernetes", "--base-job-template",
             ROOT / "deploy" / "kubernetes" / "base-job-template.json")  # the server checks the template
    _prefect(deploy_env, "--no-prompt", "deploy", "--prefect-file", "deploy/prefect.yaml", "--all")
    listed = _prefect(env, "deployment", "ls")
    for name in ("dataset-process", "dataset-docker", "dataset-kubernetes", "nightly-process", "nightly-docker",
                 "nightly-kubernetes"):
        assert name in listed

    parameters = {"root": str(data), "out": str(tmp_path / "runs"), "store": {"root": str(store)},
                  "params": preset_params("smoke").model_dump(mode="json"),
                  "job": {"scenes_at_once": 2, "only": ["a-tiny0", "b-tiny1"]}}
    bad = subprocess.run([*PREFECT, "deployment", "run", "reconstruct-dataset/dataset-process", "--params",
                          json.dumps({**parameters, "job": {"scenes_at_once": 0}})], env=env, cwd=ROOT,
                         capture_output=True, text=True, timeout=120)
    assert bad.returncode != 0 and "scenes_at_once" in bad.stdout + bad.stderr  # rejected before any worker
    _prefect(env, "deployment", "run", "reconstruct-dataset/dataset-process", "--params", json.dumps(parameters))

    worker_env = {**env, "PASTEL_ROOT": str(ROOT)}
    worker = subprocess.run([*PREFECT, "worker", "start", "--pool", "pastel-process", "--run-once"],
                            env=worker_env, cwd=tmp_path, capture_output=True, text=True, timeout=900)
    assert worker.returncode == 0, worker.stdout[-3000:] + worker.stderr[-3000:]
    summary = json.loads((tmp_path / "runs" / "summary.json").read_text())
    assert [(s["scene"], s["status"]) for s in summary["scenes"]] == [("a-tiny0", "completed"),
                                                                       ("b-tiny1", "completed")]
    assert all(s["metrics"]["psnr"] > 15 and s["cached_stages"] == 10 for s in summary["scenes"])
    states = _prefect(env, "flow-run", "ls", "--flow-name", "reconstruct-dataset")
    assert "COMPLETED" in states and "FAILED" not in states
