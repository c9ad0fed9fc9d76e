"""Prefect's environment for pastel: offline, quiet, embedded by default.

Must run before ``import prefect`` (Prefect captures settings at import).
Only sets what the user has not set, so ``PREFECT_API_URL`` pointing at a
real server, or any other override, wins.
"""

import contextlib
import os
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

DEFAULT_WORK_DIR = Path(".pastel")

#: Loggers whose records Prefect sends to its API with the flow or task run they came from (the UI's logs):
#: ``pastel`` (stage progress, the CLI) and ``pastel_core`` (the library). deploy/prefect.yaml sets the same.
FORWARDED_LOGGERS = "pastel,pastel_core"

#: The API URL of the local server ``shared_server`` started (set while it runs): a ``PREFECT_API_URL``
#: equal to it is pastel's own embedded server, not one that other flows share (``flows/limits.py``).
LOCAL_SERVER_ENV = "PASTEL_LOCAL_API_URL"


def work_dir_from_env(explicit: Path | None = None) -> Path:
    """The work folder pastel owns: ``--work``, else ``$PASTEL_HOME``, else ``./.pastel``."""
    if explicit is not None:
        return Path(explicit).resolve()
    return Path(os.environ.get("PASTEL_HOME", DEFAULT_WORK_DIR)).resolve()


#: What ``configure_prefect`` sets for this process and a child ``pastel`` must choose for itself.
PROCESS_SETTINGS = ("PREFECT_", "NUMBA_CACHE_DIR")


def child_environment(**extra: str) -> dict[str, str]:
    """The environment for a new ``pastel`` (or ``prefect``) process started by this one: the user's, less
    the Prefect and Numba settings this process chose under its own work folder, plus ``extra``."""
    env = {k: v for k, v in os.environ.items() if not k.startswith(PROCESS_SETTINGS)}
    env.update(extra)
    return env


def configure_prefect(work_dir: Path, verbose: bool = False) -> dict[str, str]:
    """Set Prefect's defaults under ``work_dir``; returns what it set."""
    work_dir = Path(work_dir)
    defaults = {
        "PREFECT_HOME": str(work_dir / "prefect"),
        # No telemetry, no analytics: zero non-loopback connections.
        "PREFECT_SERVER_ANALYTICS_ENABLED": "false",
        "DO_NOT_TRACK": "1",
        "PREFECT_SERVER_EPHEMERAL_STARTUP_TIMEOUT_SECONDS": "120",
        "PREFECT_LOGGING_LEVEL": "INFO" if verbose else "WARNING",
        "PREFECT_LOGGING_EXTRA_LOGGERS": FORWARDED_LOGGERS,
        # pastel logs outside any run too (the CLI, scene generation): those stay local, without a warning.
        "PREFECT_LOGGING_TO_API_WHEN_MISSING_FLOW": "ignore",
        "PREFECT_RESULTS_LOCAL_STORAGE_PATH": str(work_dir / "store" / "prefect" / "results"),
        # Fewer SQLite lock stalls of the embedded server (its event services hold write locks).
        "PREFECT_SERVER_SERVICES_TASK_RUN_RECORDER_BATCH_SIZE": "200",
        "PREFECT_SERVER_SERVICES_TASK_RUN_RECORDER_READ_BATCH_SIZE": "50",
        "PREFECT_SERVER_SERVICES_EVENT_PERSISTER_BATCH_SIZE": "200",
        "PREFECT_SERVER_SERVICES_EVENT_PERSISTER_READ_BATCH_SIZE": "50",
        "PREFECT_TASKS_RUNNER_THREAD_POOL_MAX_WORKERS": "4",
        # Heavy stages of a dataset job wait on a global concurrency limit; the embedded server tells a waiter
        # to retry after min(average slot occupancy, this): 30 s by default, minutes lost per scene on CPU.
        "PREFECT_SERVER_CONCURRENCY_MAXIMUM_CONCURRENCY_SLOT_WAIT_SECONDS": "2",
        # Compiled Numba kernels (pastel_core.panorama.kernels) are cached here, not next to an
        # installed package (often read-only) nor in $HOME; numba reads it at import.
        "NUMBA_CACHE_DIR": str(work_dir / "cache" / "numba"),
        # FFmpeg inside OpenCV prints its own lines ("moov atom not found") on stderr for a broken video;
        # pastel reports the error itself, in one line.
        "OPENCV_FFMPEG_LOGLEVEL": "-8",
    }
    applied = {}
    for key, value in defaults.items():
        if key not in os.environ:
            os.environ[key] = value
            applied[key] = value
    Path(os.environ["PREFECT_HOME"]).mkdir(parents=True, exist_ok=True)
    return applied


@contextlib.contextmanager
def shared_server() -> Iterator[str | None]:
    """One local Prefect server for this process and every worker it starts, which dies with this process.

    Without it, each worker process of the embedded mode starts its own
    temporary server on the same database (7-10 s each, lock contention).
    A watchdog process (``flows/server_watch.py``) stops the server when
    this process is gone, also after a SIGKILL or a SIGTERM, which skip the
    ``atexit`` hook Prefect stops its own temporary server with. A
    ``PREFECT_API_URL`` already set (a real server) is used as is. Yields
    the API URL.
    """
    if os.environ.get("PREFECT_API_URL"):
        yield os.environ["PREFECT_API_URL"]
        return
    from prefect.server.api.server import SubprocessASGIServer
    from prefect.settings import PREFECT_API_URL, temporary_settings

    class WatchedServer(SubprocessASGIServer):
        """Prefect's temporary server, with a watchdog from the moment its process starts (the first start
        migrates the database: tens of seconds before it answers)."""

        watchdogs: list[subprocess.Popen] = []

        def _run_uvicorn_command(self) -> subprocess.Popen:
            process = super()._run_uvicorn_command()
            self.watchdogs.append(subprocess.Popen(
                [sys.executable, "-m", "flows.server_watch", str(os.getpid()), str(process.pid)],
                stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL))
            return process

    server = WatchedServer()
    server.start()
    os.environ["PREFECT_API_URL"] = os.environ[LOCAL_SERVER_ENV] = server.api_url
    try:
        with temporary_settings({PREFECT_API_URL: server.api_url}):
            yield server.api_url
    finally:
        # The run logs still queued for the API go before the server: sent after it, each batch waits out the
        # client's retries (a minute at the end of a ``--verbose`` dataset job).
        from prefect.logging.handlers import APILogWorker

        APILogWorker.drain_all(timeout=30)
        os.environ.pop("PREFECT_API_URL", None)
        os.environ.pop(LOCAL_SERVER_ENV, None)
        server.stop()
        for watchdog in WatchedServer.watchdogs:
            try:
                watchdog.wait(timeout=5)  # it returns once its server is gone
            except subprocess.TimeoutExpired:
                watchdog.kill()
                watchdog.wait()
        WatchedServer.watchdogs.clear()
