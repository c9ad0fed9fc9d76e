"""Shared fixtures. Prefect's environment is set before anything imports it:
its home, results and cache records go to a temporary folder, so caches never
leak between test runs (Prefect reads its settings once, at import). Compiled
Numba kernels are the exception: one cache, keyed on the library's source, for
every process of every session (``kernel_cache_dir``)."""

import os
import shutil
import tempfile
from pathlib import Path

import pytest

if "PYTEST_XDIST_WORKER" in os.environ:  # one of several test processes sharing the cores (make test)
    # torch single-threaded, and idle OpenMP threads sleeping at once instead of spinning: two processes each
    # spinning two threads on 2 cores made a float64 gradcheck of small torch ops take 91 s, not under 6
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")

_SESSION_WORK = Path(tempfile.mkdtemp(prefix="pastel-tests-"))
os.environ.setdefault("PASTEL_HOME", str(_SESSION_WORK))
from tests.helpers.source import kernel_cache_dir  # noqa: E402

os.environ.setdefault("NUMBA_CACHE_DIR", str(kernel_cache_dir()))  # before numba is imported
from flows.environment import configure_prefect  # noqa: E402

configure_prefect(_SESSION_WORK)

DATA = Path(__file__).parent / "data"
WINDMILL_META = DATA / "dycheck" / "paper-windmill-meta"


def pytest_addoption(parser):
    parser.addoption("--compile-kernels-first", action="store_true",
                     help="with a cold Numba cache, compile pastel's kernels in two processes at once before the "
                          "tests (tests/helpers/kernels.py)")


def _compile_kernels_first(config) -> None:
    if config.getoption("--compile-kernels-first") and not hasattr(config, "workerinput"):
        from tests.helpers.kernels import compile_kernels_first

        seconds = compile_kernels_first(Path(os.environ["NUMBA_CACHE_DIR"]))
        if seconds is not None:
            print(f"\ncompiled the Numba kernels first, in two processes: {seconds:.0f} s")


@pytest.hookimpl(trylast=True)  # after the terminal's clock starts: the tier's time includes the compilation
def pytest_sessionstart(session):
    if not session.config.pluginmanager.has_plugin("dsession"):  # with workers: before they start, below
        _compile_kernels_first(session.config)


@pytest.hookimpl(optionalhook=True)
def pytest_xdist_setupnodes(config, specs):
    _compile_kernels_first(config)


#: Session fixtures that cost a whole run: with workers (``-n``), every module that uses one runs on the worker
#: that computes it, once. Other modules run whole on one worker, their module fixtures computed once.
SHARED_RUNS = ("tiny_cli_run", "tiny_dataset_job")


def pytest_collection_modifyitems(config, items):
    if not config.pluginmanager.has_plugin("xdist"):
        return
    by_module: dict[str, str] = {}
    for item in items:
        module = item.module.__name__
        by_module.setdefault(module, module)
        shared = next((f for f in SHARED_RUNS if f in item.fixturenames), None)
        if shared:
            by_module[module] = shared
    for item in items:
        if not item.get_closest_marker("xdist_group"):
            item.add_marker(pytest.mark.xdist_group(by_module[item.module.__name__]))


def pytest_sessionfinish(session, exitstatus):
    shutil.rmtree(_SESSION_WORK, ignore_errors=True)


@pytest.fixture(scope="session")
def windmill_meta() -> Path:
    return WINDMILL_META


@pytest.fixture(scope="session")
def tiny_scene(tmp_path_factory) -> Path:
    """A generated ``tiny`` scene (DyCheck layout), shared read-only by tests."""
    from pastel_core.synth.generate import generate_scene

    out = tmp_path_factory.mktemp("synth") / "tiny-seed0"
    generate_scene(out, "tiny", seed=0)
    return out


@pytest.fixture(scope="session")
def tiny_ingested(tiny_scene, tmp_path_factory):
    """(SceneArtifact, ArtifactStore) of the tiny scene ingested at factor 2, shared read-only."""
    from pastel_core.fileio.store import ArtifactStore, StoreSpec
    from pastel_core.scenes.source import describe_scene
    from pastel_core.scenes.stage import IngestConfig, ingest_stage

    store = ArtifactStore(StoreSpec(root=tmp_path_factory.mktemp("tiny-store")))
    return ingest_stage(describe_scene(tiny_scene), IngestConfig(), store), store


@pytest.fixture(scope="session")
def tiny_expanded(tiny_ingested):
    """The tiny scene through the expand stage (panorama at 512 x 512, no baselines), in its store:
    ``.scene``, ``.panorama``, ``.plan``, ``.expanded``, ``.store``; shared read-only."""
    from types import SimpleNamespace

    from pastel_core.expand.stage import ExpandConfig, expand_stage
    from pastel_core.panorama.stage import PanoramaConfig, panorama_stage
    from pastel_core.trajectory.stage import TrajectoryConfig, trajectory_stage

    scene, store = tiny_ingested
    panorama = panorama_stage(scene, PanoramaConfig(width_px=512, height_px=512), store)
    plan = trajectory_stage(scene, panorama, TrajectoryConfig(compare_baselines=False), store)
    return SimpleNamespace(scene=scene, panorama=panorama, plan=plan, store=store,
                           expanded=expand_stage(scene, plan, ExpandConfig(), store))


@pytest.fixture
def tiny_scene_copy(tiny_scene, tmp_path) -> Path:
    """A private, writable copy of the tiny scene (for breaking it)."""
    dst = tmp_path / "scene"
    shutil.copytree(tiny_scene, dst)
    return dst


@pytest.fixture(scope="session")
def prefect_harness():
    """One temporary Prefect server for the tests that run flows."""
    from prefect.testing.utilities import prefect_test_harness

    with prefect_test_harness(server_startup_timeout=120):
        yield


@pytest.fixture(scope="session")
def tiny_cli_run(tiny_scene, tmp_path_factory) -> dict:
    """The fast tier's one run through every stage: ``pastel run`` of the tiny scene at the smoke preset, as
    a user runs it (embedded server, $HOME empty; only its Numba cache is the session's, a user's is
    tests/flows/test_environment.py's), under the socket guard (tests/reliability/guard: every connect and
    bind of every process logged, anything not loopback refused). Once per session.

    Returns {"root", "out", "work", "home", "env", "stdout", "net_log"}; ``out`` is shared: copy it before
    changing it. A second run with ``env`` and ``--preset smoke`` finds every stage cached."""
    from tests.helpers.cli import ROOT, pastel

    root = tmp_path_factory.mktemp("tiny-cli-run")
    (root / "home").mkdir()
    env = {"HOME": str(root / "home"), "PASTEL_HOME": str(root / "work")}
    guard = {"PYTHONPATH": f"{Path(__file__).parent / 'reliability' / 'guard'}:{ROOT}",
             "PASTEL_NET_LOG": str(root / "net.log")}
    result = pastel("run", tiny_scene, "--out", root / "a", "--preset", "smoke", env_extra={**env, **guard},
                    cwd=root)
    assert result.returncode == 0, result.stderr[-3000:]
    return {"root": root, "out": root / "a", "work": root / "work", "home": root / "home", "env": env,
            "stdout": result.stdout, "net_log": root / "net.log"}


@pytest.fixture(scope="session")
def tiny_dataset(tiny_scene, tmp_path_factory) -> Path:
    """A dataset root of three tiny scenes: a copy of ``tiny_scene``, seed 1, and a copy without depth."""
    from pastel_core.synth.generate import generate_scene

    root = tmp_path_factory.mktemp("dataset")
    shutil.copytree(tiny_scene, root / "a-tiny0")
    generate_scene(root / "b-tiny1", "tiny", seed=1)
    shutil.copytree(tiny_scene, root / "c-broken")
    shutil.rmtree(root / "c-broken" / "depth")
    return root


@pytest.fixture(scope="session")
def tiny_dataset_job(tiny_dataset, tmp_path_factory, prefect_harness):
    """``reconstruct_dataset`` of ``tiny_dataset`` at the smoke preset on the thread runner, once per session:
    (summary, work folder, store). Later jobs over the same scenes read its store and find them cached."""
    from flows.dataset import reconstruct_dataset
    from pastel_core.fileio.store import StoreSpec
    from pastel_core.jobs.dataset import DatasetJobConfig
    from pastel_core.jobs.presets import preset_params

    work = tmp_path_factory.mktemp("dataset-job")
    store = StoreSpec(root=work / "store")
    summary = reconstruct_dataset(root=tiny_dataset, out=work / "out", store=store, params=preset_params("smoke"),
                                  job=DatasetJobConfig(scenes_at_once=3, heavy_at_once=1))
    return summary, work, store
