"""The CLI's contract with scripts: distinct exit codes, choices refused before any work, ``--version``,
and ``OUT/params.yaml`` (``tests/flows/test_cli.py`` repeats a run from it and checks ``--json``)."""

from typing import get_args

import pytest

from flows import cli
from flows.commands import COMMANDS, SceneFailed
from pastel_core.errors import ArtifactError, ConfigError, SceneError
from tests.helpers.cli import pastel


@pytest.mark.parametrize(("raised", "code", "shown"), [
    (SceneFailed("frame 3: truncated PNG"), 1, "pastel: error: frame 3: truncated PNG"),
    (ConfigError("--set: unknown key 'x'"), 2, "pastel: error: --set: unknown key 'x'"),
    (ArtifactError("/runs/a/report.json", "missing"), 2, "pastel: error: /runs/a/report.json: missing"),
    (RuntimeError("index out of range"), 4, "pastel: error: internal error: RuntimeError: index out of range"),
])
def test_each_kind_of_failure_has_its_exit_code(monkeypatch, capsys, raised, code, shown):
    def command(_args):
        raise raised

    monkeypatch.setitem(COMMANDS, "inspect", command)
    assert cli.main(["inspect", "somewhere"]) == code
    assert capsys.readouterr().err.startswith(shown)


def test_a_scene_failure_shows_its_cause(monkeypatch, capsys):
    def command(_args):
        try:
            raise SceneError("/data/s/rgb/1x/0_00003.png", "truncated PNG")
        except SceneError as exc:
            raise SceneFailed(str(exc)) from exc

    monkeypatch.setitem(COMMANDS, "inspect", command)
    assert cli.main(["inspect", "x"]) == 1
    assert "/data/s/rgb/1x/0_00003.png: truncated PNG" in capsys.readouterr().err


def test_help_documents_the_codes_and_version_prints(capsys):
    """In this process (argparse exits): the subprocess tests below and in test_cli.py run the real command."""
    with pytest.raises(SystemExit) as done:
        cli.main(["--help"])
    out = capsys.readouterr().out
    assert done.value.code == 0
    for line in ("0    success", "1    a scene failed", "2    a usage", "3    pastel nightly", "4    an internal"):
        assert line in out, line
    with pytest.raises(SystemExit) as done:
        cli.main(["--version"])
    assert done.value.code == 0 and capsys.readouterr().out.strip() == "pastel 0.1.0"


@pytest.mark.parametrize(("assignment", "choices"), [
    ("prior.backend=nope", "'inpaint', 'panorama' or 'trajectorycrafter'"),
    ("fit.backend=cuda", "'auto', 'fused', 'torch' or 'gsplat'"),
    ("render.device=gpu", "auto|cpu|cuda"),
])
def test_a_bad_choice_is_refused_before_any_stage(tiny_scene, tmp_path, assignment, choices):
    result = pastel("run", tiny_scene, "--out", tmp_path / "out", "--work", tmp_path / "w", "--set", assignment)
    assert result.returncode == 2, result.stderr[-2000:]
    assert choices in result.stderr and result.stderr.strip().count("\n") == 0
    assert not (tmp_path / "out").exists()  # nothing ran


def test_a_missing_scene_is_a_usage_error(tmp_path):
    result = pastel("run", tmp_path / "nope", "--out", tmp_path / "out", "--work", tmp_path / "w")
    assert result.returncode == 2 and "nope: no such scene folder or video file" in result.stderr
    assert pastel("run", "--no-such-option").returncode == 2


def test_prior_backend_choices_are_the_registered_backends():
    from pastel_core.prior.base import BACKENDS
    from pastel_core.prior.stage import PriorConfig

    assert set(get_args(PriorConfig.model_fields["backend"].annotation)) == set(BACKENDS)


def test_params_yaml_reads_back_to_the_run_parameters(tiny_cli_run):
    """``OUT/params.yaml`` holds every parameter: read with no preset, it is the run's (the smoke preset).
    ``tests/flows/test_cli.py`` repeats the run from it, every stage cached, and checks ``--json``."""
    from pastel_core.jobs.presets import preset_params
    from pastel_core.params import load_params

    assert load_params(tiny_cli_run["out"] / "params.yaml") == preset_params("smoke")
    assert load_params(tiny_cli_run["out"] / "params.yaml") != preset_params("default")
