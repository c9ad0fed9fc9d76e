"""The ``pastel`` CLI in a subprocess, started as a user starts it."""

import subprocess
import sys
from pathlib import Path

from flows.environment import child_environment
from tests.helpers.source import ROOT


def pastel(*args, env_extra: dict[str, str] | None = None, cwd: Path = ROOT,
           timeout: float = 600) -> subprocess.CompletedProcess:
    """``pastel ARGS`` with the user's environment (less this test process's Prefect and Numba settings)."""
    return subprocess.run([sys.executable, "-m", "flows.cli", *map(str, args)], capture_output=True, text=True,
                          env=child_environment(**(env_extra or {})), cwd=cwd, timeout=timeout)
