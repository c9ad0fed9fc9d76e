"""The ``pastel`` CLI in a subprocess, started as a user starts it."""

import os
import subprocess
import sys
from pathlib import Path

from flows.environment import child_environment
from tests.helpers.source import ROOT


def child_env(**extra: str) -> dict[str, str]:
    """``child_environment(**extra)`` with the test session's Numba cache (``kernel_cache_dir``), unless
    ``extra`` names another: a process that compiled every kernel afresh would spend a minute on it."""
    return child_environment(**{"NUMBA_CACHE_DIR": os.environ["NUMBA_CACHE_DIR"], **extra})


def pastel(*args, env_extra: dict[str, str] | None = None, cwd: Path = ROOT, timeout: float = 600,
           own_kernel_cache: bool = False) -> subprocess.CompletedProcess:
    """``pastel ARGS`` with the user's environment, less this test process's Prefect settings. Its Numba cache
    is the session's, or with ``own_kernel_cache`` the one a user's run gets (under its work folder)."""
    env = (child_environment if own_kernel_cache else child_env)(**(env_extra or {}))
    return subprocess.run([sys.executable, "-m", "flows.cli", *map(str, args)], capture_output=True, text=True,
                          env=env, cwd=cwd, timeout=timeout)
