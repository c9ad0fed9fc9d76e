"""``pastel bench reliability``: the crash matrix. ``pastel run`` on a scene is killed with SIGKILL (the whole
process group, embedded Prefect server included, as an OOM kill would) at a random point of each stage,
several trials per stage; after each kill:

* no reader can see a partial file: every object in the store has the SHA-256 its name says (writes go to
  ``tmp/`` and are renamed into place), every JSON file of the run folder and of Prefect's records parses,
  every PNG decodes;
* the same command, run again, finishes, reuses every stage that had finished (cache hits) and recomputes
  the rest, and its outputs (every artifact's SHA-256, the metrics) equal those of an uninterrupted run.

A stage's window is measured on an uninterrupted run (when each stage's manifest appears), after a first
one that compiles the Numba kernels and must give the same outputs; a trial waits for the previous stage's
manifest, then sleeps a random fraction of the window, and a kill that finds its stage already finished is
tried again at half the fraction, so that every kill lands in the stage it aims at. The caller builds the
runs' environment (``pastel bench reliability`` passes ``flows.environment.child_environment``: the user's,
less this process's Prefect settings). Prints JSON; the test suite runs a sample of it
(tests/reliability/test_crash_matrix.py).
"""

import json
import os
import random
import signal
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

import cv2

from pastel_core.fileio.store import sha256_file
from pastel_core.stages import STAGES

ORDER = tuple(STAGES)
REPO = Path(__file__).resolve().parents[1]


def _command(scene: Path, out: Path, work: Path) -> list[str]:
    return [sys.executable, "-m", "flows.cli", "run", str(scene), "--out", str(out), "--work", str(work),
            "--preset", "smoke", "--no-progress"]


def _env(root: Path, child_environment: Callable[..., dict[str, str]]) -> dict[str, str]:
    """The runs' environment: ``child_environment``'s, with one Numba cache for every run of the matrix (the
    kernels compile once, and a kill during a compile must not break the next run): the one it names, else
    one under ``root``."""
    env = child_environment()
    env.setdefault("NUMBA_CACHE_DIR", str(root / "numba-cache"))
    return env


def run_outputs(run: Path) -> dict:
    """What a run produced: the SHA-256 of every artifact its stage manifests reference, and its metrics."""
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


def partial_files(work: Path, out: Path) -> list[str]:
    """Files a reader could see that are incomplete (empty list: none)."""
    problems = []
    for obj in (work / "store" / "objects").rglob("*") if (work / "store" / "objects").exists() else ():
        if obj.is_file() and sha256_file(obj) != obj.name.split(".")[0]:
            problems.append(f"{obj}: content does not match its address")
    for folder in (out, work / "store" / "prefect"):
        for path in folder.rglob("*.json") if folder.exists() else ():
            try:
                json.loads(path.read_text())
            except (ValueError, UnicodeDecodeError) as exc:
                problems.append(f"{path}: {exc}")
    for path in out.rglob("*.png") if out.exists() else ():
        if cv2.imread(str(path), cv2.IMREAD_UNCHANGED) is None:
            problems.append(f"{path}: not a decodable PNG")
    for folder in (work / "store" / "prefect").rglob("*") if (work / "store" / "prefect").exists() else ():
        if folder.is_file() and folder.suffix != ".json" and folder.stat().st_size == 0:
            problems.append(f"{folder}: empty record")
    return problems


def _manifest_times(proc: subprocess.Popen, out: Path, timeout: float) -> dict[str, float]:
    """Seconds from launch at which each stage's manifest appeared, until the process ends."""
    start, seen = time.monotonic(), {}
    while time.monotonic() - start < timeout:
        for stage in ORDER:
            if stage not in seen and (out / "stages" / f"{stage}.json").exists():
                seen[stage] = time.monotonic() - start
        if proc.poll() is not None:
            break
        time.sleep(0.02)
    return seen


def reference_run(scene: Path, root: Path, env: dict[str, str], name: str = "reference", timeout: float = 900) -> dict:
    """An uninterrupted run: its outputs and each stage's window (start, end) in seconds from launch."""
    out, work = root / name / "out", root / name / "work"
    proc = subprocess.Popen(_command(scene, out, work), cwd=REPO, env=env, stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE, text=True)
    times = _manifest_times(proc, out, timeout)
    _, stderr = proc.communicate(timeout=60)
    if proc.returncode != 0:
        raise RuntimeError(f"the uninterrupted run failed: {stderr[-2000:]}")
    windows, previous = {}, 0.0
    for stage in ORDER:
        windows[stage] = (previous, times[stage])
        previous = times[stage]
    return {"outputs": run_outputs(out), "windows": windows}


def _killed_run(scene: Path, root: Path, env: dict[str, str], stage: str, fraction: float, reference: dict,
                timeout: float) -> dict:
    """Start a run, kill its process group ``fraction`` of the way into ``stage``'s window; what it left."""
    name = f"{stage}-{fraction:.3f}"
    out, work = root / name / "out", root / name / "work"
    index = ORDER.index(stage)
    start, end = reference["windows"][stage]
    proc = subprocess.Popen(_command(scene, out, work), cwd=REPO, env=env, stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL, start_new_session=True)
    launched = time.monotonic()
    marker = out / "stages" / f"{ORDER[index - 1]}.json" if index else None
    while marker is not None and not marker.exists() and proc.poll() is None:
        if time.monotonic() - launched > timeout:
            break
        time.sleep(0.01)
    time.sleep(fraction * (end - start))
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait(timeout=60)
    finished = [s for s in ORDER if (out / "stages" / f"{s}.json").exists()]
    return {"out": out, "work": work, "killed_by_signal": proc.returncode == -signal.SIGKILL, "finished": finished,
            "killed_in": ORDER[len(finished)] if len(finished) < len(ORDER) else "after the last stage"}


def crash_trial(scene: Path, root: Path, env: dict[str, str], stage: str, fraction: float, reference: dict,
                timeout: float = 900, attempts: int = 4) -> dict:
    """Kill a run ``fraction`` of the way into ``stage``'s window, check, resume, compare.

    A kill must land in the stage it aims at: when the stage ran faster than in the reference run and had
    finished (the machine is shared, timings move), the kill is tried again on a fresh run at half the
    fraction, up to ``attempts`` times; ``attempts`` in the result says how many it took."""
    for attempt in range(attempts):
        killed = _killed_run(scene, root, env, stage, fraction / 2 ** attempt, reference, timeout)
        if killed["killed_in"] == stage:
            break
    out, work, finished = killed["out"], killed["work"], killed["finished"]
    partial = partial_files(work, out)

    resumed = subprocess.run(_command(scene, out, work), cwd=REPO, env=env, capture_output=True, text=True,
                             timeout=timeout)
    result = {"stage": stage, "fraction": round(fraction / 2 ** attempt, 3), "attempts": attempt + 1,
              "killed_in": killed["killed_in"], "landed": killed["killed_in"] == stage,
              "killed_by_signal": killed["killed_by_signal"], "finished_before_kill": finished,
              "partial_files": partial, "resumed": resumed.returncode == 0}
    if resumed.returncode != 0:
        result["error"] = resumed.stderr.strip().splitlines()[-1:] or ["(no output)"]
        return result
    report = json.loads((out / "report.json").read_text())
    hits = {s["name"]: s["cache_hit"] for s in report["stages"]}
    result["reused"] = [s for s in ORDER if hits.get(s)]
    result["reused_exactly_the_finished"] = result["reused"] == finished
    result["identical"] = run_outputs(out) == reference["outputs"]
    return result


def crash_matrix(scene: Path, root: Path, stages: tuple[str, ...] = ORDER, trials: int = 3, seed: int = 0, *,
                 child_environment: Callable[..., dict[str, str]], warm_up: bool = True) -> dict:
    """Every stage in ``stages`` killed ``trials`` times at random points; a JSON-ready summary.

    ``child_environment(**extra)``: the environment of a ``pastel`` process started by this one. ``warm_up``:
    a first uninterrupted run compiles the Numba kernels, so that the reference run's stage windows are
    those of a warm run, and its outputs must equal the reference's (``uninterrupted_runs_identical``, None
    without it); leave it out when that environment's Numba cache is already warm."""
    unknown = set(stages) - set(STAGES)
    if unknown:
        raise ValueError(f"unknown stages {sorted(unknown)}; known: {', '.join(ORDER)}")
    rng = random.Random(seed)
    env = _env(root, child_environment)
    started = time.perf_counter()
    warmup = reference_run(scene, root, env, "warmup") if warm_up else None
    reference = reference_run(scene, root, env)
    results = [crash_trial(scene, root, env, stage, rng.uniform(0.05, 0.9), reference)
               for stage in stages for _ in range(trials)]
    survived = [r for r in results if r["resumed"] and r.get("identical") and not r["partial_files"]
                and r.get("reused_exactly_the_finished")]
    return {"scene": str(scene), "trials": len(results), "survived": len(survived),
            "landed": sum(r["landed"] for r in results),
            "uninterrupted_runs_identical": warmup["outputs"] == reference["outputs"] if warmup else None,
            "stage_windows_s": {s: round(b - a, 2) for s, (a, b) in reference["windows"].items()},
            "killed_in": {s: sum(r["killed_in"] == s for r in results) for s in ORDER},
            "seconds": round(time.perf_counter() - started, 1), "results": results}


def bench_reliability(scene: Path | None = None, work: Path | None = None, trials: int = 3, *,
                      child_environment: Callable[..., dict[str, str]]) -> dict:
    with tempfile.TemporaryDirectory(prefix="pastel-bench-reliability-") as tmp:
        root = Path(work) if work else Path(tmp)
        if scene is None:
            from pastel_core.synth.generate import generate_scene

            scene = root / "tiny-seed0"
            generate_scene(scene, "tiny", seed=0)
        return crash_matrix(Path(scene).resolve(), root, trials=trials, child_environment=child_environment)
