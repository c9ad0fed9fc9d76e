"""Stage code versions: the part of every cache key that tracks pastel_core edits."""

import dataclasses
import json
from pathlib import Path

import pytest

from pastel_core import stages


def test_code_version_covers_the_stage_packages():
    files = {p.name for entry in stages.STAGES["ingest"].packages for p in stages._sources(entry)}
    assert {"stage.py", "dycheck.py", "store.py", "se3.py", "models.py", "errors.py"} <= files


def test_code_version_is_the_same_in_every_process():
    """Computed afresh (not the cached value) here and in a new interpreter: the same digest, so a resumed
    run, a worker process or another machine with the same code finds the cache records."""
    import subprocess
    import sys

    stages.stage_code_version.cache_clear()
    here = {name: stages.stage_code_version(name) for name in stages.STAGES}
    code = ("import json; from pastel_core import stages; "
            "print(json.dumps({n: stages.stage_code_version(n) for n in stages.STAGES}))")
    other = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True,
                           cwd=stages._CORE_ROOT.parent)
    assert json.loads(other.stdout) == here
    assert len(set(here.values())) == len(here)  # one digest per stage


def test_code_version_changes_with_the_version_and_the_source(monkeypatch, tmp_path):
    before = stages.stage_code_version("ingest")
    bumped = dataclasses.replace(stages.STAGES["ingest"], version=stages.STAGES["ingest"].version + 1)
    monkeypatch.setitem(stages.STAGES, "ingest", bumped)
    stages.stage_code_version.cache_clear()
    assert stages.stage_code_version("ingest") != before

    # An edit to a file the stage runs changes the digest too.
    fake_core = tmp_path / "core"
    (fake_core / "scenes").mkdir(parents=True)
    (fake_core / "scenes" / "ingest.py").write_text("x = 1\n")
    monkeypatch.setattr(stages, "_CORE_ROOT", fake_core)
    monkeypatch.setitem(stages.STAGES, "ingest", dataclasses.replace(bumped, packages=("scenes",)))
    stages.stage_code_version.cache_clear()
    first = stages.stage_code_version("ingest")
    (fake_core / "scenes" / "ingest.py").write_text("x = 2\n")
    stages.stage_code_version.cache_clear()
    assert stages.stage_code_version("ingest") != first
    stages.stage_code_version.cache_clear()


def test_unknown_entry_is_an_error(monkeypatch):
    monkeypatch.setitem(stages.STAGES, "bogus", stages.StageInfo("bogus", "bogus", ("no_such_package",), 1))
    with pytest.raises(KeyError, match="no_such_package"):
        stages.stage_code_version("bogus")


STAGE_MODULES = {name: info.module for name, info in stages.STAGES.items()}


def test_every_file_a_stage_imports_is_in_its_code_version():
    """Editing any pastel_core file a stage runs must invalidate its cache (and only those)."""
    import subprocess
    import sys

    # One fresh interpreter (no pastel_core module loaded by the suite); before each stage's module every
    # pastel_core module is dropped, so each import loads exactly what that stage needs (third-party
    # modules stay loaded: they are not part of any code version).
    code = ("import json, sys, importlib\n"
            "found = {}\n"
            "for module in sys.argv[1:]:\n"
            "    for name in [n for n in sys.modules if n.startswith('pastel_core')]:\n"
            "        del sys.modules[name]\n"
            "    importlib.import_module(module)\n"
            "    found[module] = sorted(m.__file__ for n, m in sys.modules.items()\n"
            "                           if n.startswith('pastel_core') and getattr(m, '__file__', None))\n"
            "print(json.dumps(found))\n")
    out = subprocess.run([sys.executable, "-c", code, *STAGE_MODULES.values()], capture_output=True, text=True,
                         check=True)
    imported = json.loads(out.stdout)
    root = stages._CORE_ROOT
    for stage, module in STAGE_MODULES.items():
        used = {Path(f).resolve() for f in imported[module]} - {root / "__init__.py"}
        covered = {p.resolve() for entry in stages.STAGES[stage].packages for p in stages._sources(entry)}
        missing = sorted(str(p.relative_to(root)) for p in used - covered)
        assert not missing, f"stage {stage} imports files outside its code version: {missing}"


def test_each_stage_manifest_model_is_what_its_task_returns():
    """``stages/<stage>.json`` is read back (inspect, report.html) with the model its task returns."""
    import importlib
    import typing

    from pastel_core.artifacts.manifests import STAGE_MANIFESTS

    assert set(STAGE_MANIFESTS) == set(stages.STAGES)
    for name, model in STAGE_MANIFESTS.items():
        task = getattr(importlib.import_module(f"tasks.{name}"), name)
        assert typing.get_type_hints(task.fn)["return"] is model, name


def test_every_stage_has_the_one_shape():
    """``<name>_stage`` in ``pastel_core/<package>/stage.py`` beside ``<Name>Config``; arguments: the input
    artifacts, the stage's config (other stages' configs after it), the store, then an optional progress."""
    import importlib
    import inspect
    import typing

    from pydantic import BaseModel

    from pastel_core.fileio.store import ArtifactStore

    for name, info in stages.STAGES.items():
        module = importlib.import_module(info.module)
        entry, config = getattr(module, info.entry_point), getattr(module, info.config)
        hints = typing.get_type_hints(entry)
        params = list(inspect.signature(entry).parameters)
        assert hints[params[-1]] in (ArtifactStore, stages.Progress | None), name
        if hints[params[-1]] != ArtifactStore:
            assert params[-1] == "progress" and hints[params[-2]] is ArtifactStore, name
            params = params[:-1]
        params = params[:-1]
        kinds = ["config" if isinstance(hints[p], type) and p.endswith("cfg") else "input" for p in params]
        first_config = kinds.index("config")
        assert params[first_config] == "cfg" and hints["cfg"] is config, name
        assert set(kinds[first_config:]) == {"config"}, f"{name}: inputs after the config: {params}"
        assert all(issubclass(hints[p], BaseModel) for p in params[first_config:]), name
        task = getattr(importlib.import_module(f"tasks.{name}"), name)
        assert list(inspect.signature(task.fn).parameters)[:len(params)] == params, name


def test_the_flow_runs_the_stages_in_their_one_order():
    """``reconstruct_scene`` calls ``runner.run(<stage>, ...)`` once per stage, in ``STAGES`` order."""
    import ast

    tree = ast.parse((stages._CORE_ROOT.parent / "flows" / "reconstruct.py").read_text())
    called = [node.args[0].value for node in ast.walk(tree)
              if isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute) and node.func.attr == "run"
              and node.args and isinstance(node.args[0], ast.Constant)]
    assert called == list(stages.STAGES)
