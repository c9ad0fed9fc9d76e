"""Shared fixtures. Prefect's environment is set before anything imports it:
its home, results and cache records go to a temporary folder, so caches never
leak between test runs (shared/notes/prefect.md, gotcha 6)."""

import os
import shutil
import tempfile
from pathlib import Path

import pytest

_SESSION_WORK = Path(tempfile.mkdtemp(prefix="pastel-tests-"))
os.environ.setdefault("PASTEL_HOME", str(_SESSION_WORK))
from flows.environment import configure_prefect  # noqa: E402

configure_prefect(_SESSION_WORK)

DATA = Path(__file__).parent / "data"
WINDMILL_META = DATA / "dycheck" / "paper-windmill-meta"


def pytest_addoption(parser):
    parser.addoption("--runslow", action="store_true", default=False, help="run tests marked slow")


def pytest_collection_modifyitems(config, items):
    if config.getoption("--runslow"):
        return
    skip = pytest.mark.skip(reason="slow: run with --runslow")
    for item in items:
        if "slow" in item.keywords:
            item.add_marker(skip)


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
    from pastel_core.scenes.ingest import IngestConfig, ingest_scene
    from pastel_core.scenes.source import describe_scene

    store = ArtifactStore(StoreSpec(root=tmp_path_factory.mktemp("tiny-store")))
    return ingest_scene(describe_scene(tiny_scene), IngestConfig(), store), store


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
    """``pastel run`` of the tiny scene as a user runs it (embedded server, $HOME empty), once per session.

    Returns {"root", "out", "work", "home", "stdout"}; ``out`` is shared: copy it before changing it."""
    from tests.flows.test_cli import _pastel

    root = tmp_path_factory.mktemp("tiny-cli-run")
    (root / "home").mkdir()
    env = {"HOME": str(root / "home"), "PASTEL_HOME": str(root / "work")}
    result = _pastel("run", tiny_scene, "--out", root / "a", env_extra=env, cwd=root)
    assert result.returncode == 0, result.stderr[-3000:]
    return {"root": root, "out": root / "a", "work": root / "work", "home": root / "home", "env": env,
            "stdout": result.stdout}
