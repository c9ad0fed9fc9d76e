"""Resume after a crash: ``pastel run`` killed with SIGKILL in the middle of a
stage, run again, gives the same files and metrics as an uninterrupted run,
and recomputes only the stages that had not finished."""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

from tests.flows.test_cli import ROOT


def _cmd(scene: Path, out: Path, work: Path) -> list[str]:
    return [sys.executable, "-m", "flows.cli", "run", str(scene), "--out", str(out), "--work", str(work),
            "--preset", "smoke"]


def _env() -> dict:
    return {k: v for k, v in os.environ.items() if not k.startswith(("PREFECT_", "NUMBA_CACHE_DIR"))}


def _outputs(run: Path) -> dict:
    """Every file a run produced (the sha256 of each artifact its manifests reference) and its metrics."""
    shas: dict[str, list[str]] = {}

    def collect(node, stage):
        if isinstance(node, dict):
            if "sha256" in node and "path" in node:
                shas.setdefault(stage, []).append(node["sha256"])
            for value in node.values():
                collect(value, stage)
        elif isinstance(node, list):
            for value in node:
                collect(value, stage)

    for manifest in sorted((run / "stages").glob("*.json")):
        collect(json.loads(manifest.read_text()), manifest.stem)
    return {"files": shas, "metrics": (run / "metrics.md").read_text(),
            "mean": json.loads((run / "mean_metrics_dict.json").read_text())}


def test_sigkill_mid_stage_then_resume_equals_uninterrupted(tiny_scene, tmp_path):
    work = tmp_path / "work"
    proc = subprocess.Popen(_cmd(tiny_scene, tmp_path / "crashed", work), cwd=ROOT, env=_env(),
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
    marker = tmp_path / "crashed" / "stages" / "prior.json"  # written when prior is done: fit runs next
    deadline = time.monotonic() + 300
    while not marker.exists() and proc.poll() is None and time.monotonic() < deadline:
        time.sleep(0.02)
    assert marker.exists(), "the run never reached the fit stage"
    time.sleep(0.5)  # inside fit
    os.killpg(proc.pid, signal.SIGKILL)  # the whole job, embedded server included, as an OOM kill would
    proc.wait(timeout=30)
    assert proc.returncode == -signal.SIGKILL
    assert not (tmp_path / "crashed" / "stages" / "fit.json").exists(), "fit had finished before the kill"

    resumed = subprocess.run(_cmd(tiny_scene, tmp_path / "crashed", work), cwd=ROOT, env=_env(),
                             capture_output=True, text=True, timeout=600)
    assert resumed.returncode == 0, resumed.stderr[-3000:]
    report = json.loads((tmp_path / "crashed" / "report.json").read_text())
    hits = {s["name"]: s["cache_hit"] for s in report["stages"]}
    assert all(hits[s] for s in ("ingest", "estimate", "panorama", "trajectory", "expand", "prior")), hits
    assert not any(hits[s] for s in ("fit", "refine", "render", "evaluate")), hits

    clean = subprocess.run(_cmd(tiny_scene, tmp_path / "clean", tmp_path / "work2"), cwd=ROOT, env=_env(),
                           capture_output=True, text=True, timeout=600)
    assert clean.returncode == 0, clean.stderr[-3000:]
    assert _outputs(tmp_path / "crashed") == _outputs(tmp_path / "clean")
