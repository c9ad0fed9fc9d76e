"""The embedded Prefect server dies with the ``pastel`` process that started it: killed by SIGKILL or
stopped by SIGTERM mid-run, the run leaves no server behind (``flows/server_watch.py``)."""

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from flows.server_watch import watch
from tests.helpers.cli import ROOT, child_env

pytestmark = pytest.mark.skipif(not Path("/proc").is_dir(), reason="reads the process table from /proc")


def _children(pid: int) -> dict[int, str]:
    """pid -> command line of the live processes whose parent is ``pid``."""
    out = {}
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            stat = (entry / "stat").read_text()
            cmdline = (entry / "cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace")
        except OSError:
            continue
        fields = stat.rsplit(")", 1)[1].split()
        if int(fields[1]) == pid and fields[0] != "Z":
            out[int(entry.name)] = cmdline
    return out


def _alive(pid: int) -> bool:
    try:
        return (Path("/proc") / str(pid) / "stat").read_text().rsplit(")", 1)[1].split()[0] != "Z"
    except OSError:
        return False


@pytest.mark.parametrize("how", [signal.SIGKILL, pytest.param(signal.SIGTERM, marks=pytest.mark.e2e)])
def test_a_killed_run_leaves_no_server(tiny_scene, tmp_path, how):
    run = subprocess.Popen([sys.executable, "-m", "flows.cli", "run", str(tiny_scene), "--out", str(tmp_path / "o"),
                            "--work", str(tmp_path / "w"), "--preset", "smoke", "--no-progress"],
                           env=child_env(), cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        deadline = time.monotonic() + 120
        server = watcher = None
        while time.monotonic() < deadline and server is None:
            kids = _children(run.pid)
            server = next((p for p, c in kids.items() if "uvicorn" in c), None)
            time.sleep(0.05)
        assert server is not None, "the run started no server"
        # at once, while the new server still migrates its database: the watchdog must already be there
        time.sleep(0.5)
        watcher = next((p for p, c in _children(run.pid).items() if "flows.server_watch" in c), None)
        run.send_signal(how)
        run.wait(timeout=30)
        deadline = time.monotonic() + 10
        while _alive(server) and time.monotonic() < deadline:
            time.sleep(0.2)
        assert not _alive(server), f"server {server} outlived its run ({how.name})"
        assert watcher is not None
        deadline = time.monotonic() + 5
        while _alive(watcher) and time.monotonic() < deadline:  # it exits right after its server
            time.sleep(0.1)
        assert not _alive(watcher)
    finally:
        if run.poll() is None:
            run.kill()


def test_the_watchdog_returns_when_the_server_stops_and_stops_it_when_the_owner_is_gone():
    server = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(0.5)"])
    start = time.monotonic()
    watch(os.getppid(), server.pid)  # the owner (this process's parent) lives: it waits for the server to end
    assert 0.3 < time.monotonic() - start < 5 and server.wait(timeout=5) == 0
    server = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"])
    watch(os.getpid(), server.pid)  # not this process's parent: the owner is gone, the server is stopped
    assert server.wait(timeout=10) == -signal.SIGTERM
