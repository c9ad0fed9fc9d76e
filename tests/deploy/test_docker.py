"""The Dockerfile installs through the project's pins (there is no Docker engine on CI to build it: the steps
are checked against the pins instead), runs as a non-root user, and its entrypoint is the pastel CLI."""

import os
import re
import subprocess
import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def _stages() -> dict[str, list[str]]:
    """Dockerfile instructions per stage (continuation lines joined, comments dropped)."""
    text = re.sub(r"\\\n", " ", (ROOT / "Dockerfile").read_text())
    stages: dict[str, list[str]] = {}
    current = None
    for line in text.splitlines():
        line = line.strip()
        if not line or line.startswith("#"):
            continue
        if m := re.match(r"FROM\s+\S+\s+AS\s+(\S+)", line, re.IGNORECASE):
            current = m.group(1)
            stages[current] = []
        elif current:
            stages[current].append(line)
    return stages


def _pyproject():
    return tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]


def test_torch_comes_from_the_one_pinned_file():
    pins = [line for line in (ROOT / "requirements" / "torch.txt").read_text().splitlines()
            if line and not line.startswith("#")]
    assert pins == [next(d for d in _pyproject()["dependencies"] if d.startswith("torch"))] == ["torch==2.13.0"]
    assert "-r requirements/torch.txt" in (ROOT / "Makefile").read_text()
    for name, lines in _stages().items():
        for line in lines:
            if "pip install" in line and "torch" in line:
                assert "-r requirements/torch.txt" in line and "torch==" not in line, (name, line)


def test_each_image_installs_the_project_with_existing_extras_and_pins():
    stages, extras = _stages(), _pyproject()["optional-dependencies"]
    assert "gsplat==1.5.3" in extras["gpu"]
    installs = {name: re.findall(r"pip install [^&]*?'\.\[([\w,]+)\]'", " ".join(lines)) for name, lines in
                stages.items()}
    assert installs["cpu"] == ["dask,s3"] and installs["cuda-build"] == ["gpu,dask,s3"]
    for found in installs.values():
        for group in found:
            assert set(group.split(",")) <= set(extras)
    for name in ("cpu", "cuda"):
        joined = " ".join(stages[name])
        assert "libusb-1.0-0" in joined  # import open3d needs it (scripts/system-deps.sh installs it for make)
    for name, lines in stages.items():
        for line in lines:
            if line.startswith("COPY") and "--from" not in line:
                for source in line.split()[1:-1]:
                    assert (ROOT / source).exists(), (name, source)


def test_final_images_run_as_a_user_with_the_pastel_entrypoint():
    for name in ("cpu", "cuda"):
        lines = _stages()[name]
        users = [line.split()[1] for line in lines if line.startswith("USER")]
        assert users and users[-1] not in ("root", "0"), name
        assert any(f"--uid 1000 {users[-1]}" in line for line in lines), name
        assert [line for line in lines if line.startswith("ENTRYPOINT")][-1] == 'ENTRYPOINT ["pastel-entrypoint"]'
        assert any("PASTEL_ROOT=/opt/pastel" in line for line in lines)  # prefect.yaml's pull step


def test_the_entrypoint_runs_pastel_or_a_program_on_path(tmp_path):
    (tmp_path / "pastel").write_text('#!/bin/sh\necho "pastel $*"\n')
    (tmp_path / "prefect").write_text('#!/bin/sh\necho "prefect $*"\n')
    for tool in ("pastel", "prefect"):
        (tmp_path / tool).chmod(0o755)
    env = {**os.environ, "PATH": f"{tmp_path}:/usr/bin:/bin"}

    def run(*args):
        return subprocess.run(["sh", str(ROOT / "deploy" / "docker-entrypoint.sh"), *args], env=env,
                              capture_output=True, text=True, check=True).stdout.strip()

    assert run("demo", "--preset", "smoke") == "pastel demo --preset smoke"
    assert run("--help") == "pastel --help"
    assert run("pastel", "run", "/data/x") == "pastel run /data/x"
    assert run("eval", "a") == "pastel eval a"  # a shell builtin is not a program: pastel's subcommand
    assert run("prefect", "flow-run", "execute") == "prefect flow-run execute"  # a worker's command
