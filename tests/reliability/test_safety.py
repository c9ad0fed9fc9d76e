"""Safety: no pickle in artifacts, no network from pastel, paths confined to their roots, the CLI's Prefect
server on loopback only."""

import ast
import sys
from pathlib import Path

import pytest
from pydantic import ValidationError

from pastel_core.artifacts.models import ArtifactRef, MediaType
from pastel_core.errors import SceneError
from pastel_core.jobs.dataset import confined_scene, discover_scenes, select_scenes
from tests.helpers.source import imported_modules, python_files

CODE = python_files("pastel_core", "tasks", "flows")
NETWORK_MODULES = {"socket", "ssl", "urllib", "http", "requests", "httpx", "aiohttp", "ftplib", "smtplib",
                   "websockets", "urllib3"}
PICKLE_MODULES = {"pickle", "cPickle", "cloudpickle", "dill", "joblib", "shelve", "marshal"}


def _keyword(call: ast.Call, name: str):
    return next((k.value for k in call.keywords if k.arg == name), None)


def test_no_pickle_anywhere_in_the_code():
    assert len(CODE) > 50
    for path in CODE:
        tree = ast.parse(path.read_text(), str(path))
        assert not imported_modules(tree) & PICKLE_MODULES, path
        for node in ast.walk(tree):
            if not isinstance(node, ast.Call) or not isinstance(node.func, ast.Attribute):
                continue
            pickles = _keyword(node, "allow_pickle")
            assert not (isinstance(pickles, ast.Constant) and pickles.value is True), f"{path}:{node.lineno}"
            if node.func.attr == "load" and getattr(node.func.value, "id", None) == "torch":
                weights_only = _keyword(node, "weights_only")
                assert isinstance(weights_only, ast.Constant) and weights_only.value is True, f"{path}:{node.lineno}"


def test_pastel_core_imports_no_network_module():
    for path in (p for p in CODE if "pastel_core" in p.parts):
        assert not imported_modules(ast.parse(path.read_text(), str(path))) & NETWORK_MODULES, path


def test_refs_cannot_name_a_file_outside_the_store():
    sha = "ab" * 32
    good = ArtifactRef(path=f"objects/ab/{sha}.npy", sha256=sha, size_bytes=1, media_type=MediaType.NPY)
    assert good.path.startswith("objects/")
    for path in ("../../etc/passwd", f"/abs/{sha}.npy", f"objects/ab/../../{sha}.npy", f"objects/cd/{sha}.npy",
                 f"objects/ab/{sha}.png"):
        with pytest.raises(ValidationError):
            ArtifactRef(path=path, sha256=sha, size_bytes=1, media_type=MediaType.NPY)


def test_scene_names_and_links_stay_inside_the_dataset_root(tmp_path, tiny_scene):
    root = tmp_path / "root"
    (root / "a").mkdir(parents=True)
    (root / "out-link").symlink_to(tiny_scene, target_is_directory=True)
    scenes = discover_scenes(root)
    for name in ("..", "../a", "/etc", str(tiny_scene), "a/../../x"):
        with pytest.raises(SceneError, match="no scene named"):
            select_scenes(scenes, (name,), root)
    assert confined_scene(root / "a", root) == (root / "a").resolve()
    with pytest.raises(SceneError, match="symbolic link leaves the dataset root"):
        confined_scene(root / "out-link", root)


def test_a_whole_run_opens_no_connection_beyond_loopback(tiny_cli_run):
    """`pastel run` under a socket guard in every process (the CLI and the Prefect server it starts): the
    session's smoke run of the tiny scene runs under it (conftest.py)."""
    lines = tiny_cli_run["net_log"].read_text().splitlines()
    assert any(" connect " in line for line in lines)  # the guard saw the client talk to its server
    assert not [line for line in lines if line.endswith("REFUSED")]
    binds = [line for line in lines if " bind " in line and "AF_UNIX" not in line]
    assert binds and all("127.0.0.1" in line or "'::1'" in line for line in binds if "(" in line), binds
    assert len({line.split()[0] for line in lines}) >= 2  # the server ran in a process of its own


def test_the_guard_refuses_the_outside(tmp_path):
    import subprocess

    log = tmp_path / "net.log"
    code = "import socket; socket.create_connection(('198.51.100.7', 80), timeout=1)"
    env = {"PYTHONPATH": str(Path(__file__).parent / "guard"), "PASTEL_NET_LOG": str(log), "PATH": "/usr/bin:/bin"}
    result = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True)
    assert result.returncode != 0 and "refused by the test guard" in result.stderr
    assert log.read_text().rstrip().endswith("REFUSED")
