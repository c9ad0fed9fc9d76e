"""Stage code versions: the part of every cache key that tracks pastel_core edits."""

import dataclasses

import pytest

from pastel_core import stages


def test_code_version_covers_the_stage_packages():
    files = {p.name for entry in stages.STAGES["ingest"].packages for p in stages._sources(entry)}
    assert {"ingest.py", "dycheck.py", "store.py", "se3.py", "models.py", "errors.py"} <= files


def test_code_version_changes_with_the_version_and_the_source(monkeypatch, tmp_path):
    before = stages.stage_code_version("ingest")
    assert before == stages.stage_code_version("ingest")  # stable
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
    monkeypatch.setitem(stages.STAGES, "bogus", stages.StageInfo("bogus", ("no_such_package",), 1))
    with pytest.raises(KeyError, match="no_such_package"):
        stages.stage_code_version("bogus")
