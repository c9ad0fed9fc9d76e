"""What a ``pastel`` command sets up before Prefect and Numba are imported, in a fresh interpreter with the
user's environment (the suite's own settings removed)."""

import json
import subprocess
import sys

from flows.environment import child_environment
from tests.helpers.source import ROOT

_SETUP = """
import argparse, json, os, sys
from flows.commands import _setup
work, store = _setup(argparse.Namespace(work=sys.argv[1], verbose=False, debug=False, store=None,
                                        results_url=None), "run")
import numba, prefect.settings
print(json.dumps({"numba_cache": numba.config.CACHE_DIR, "prefect_home": str(prefect.settings.PREFECT_HOME.value()),
                  "store": str(store.root), "analytics": os.environ["PREFECT_SERVER_ANALYTICS_ENABLED"]}))
"""


def _setup_in_fresh_process(work, **env) -> dict:
    result = subprocess.run([sys.executable, "-c", _SETUP, str(work)], capture_output=True, text=True, cwd=ROOT,
                            env=child_environment(**env), timeout=300)
    assert result.returncode == 0, result.stderr[-3000:]
    return json.loads(result.stdout.strip().splitlines()[-1])


def test_a_command_keeps_its_state_and_compiled_kernels_under_its_work_folder(tmp_path):
    work = tmp_path / "work"
    got = _setup_in_fresh_process(work, HOME=str(tmp_path / "home"))
    assert got == {"numba_cache": str(work / "cache" / "numba"), "prefect_home": str(work / "prefect"),
                   "store": str(work / "store"), "analytics": "false"}


def test_what_the_user_set_wins(tmp_path):
    got = _setup_in_fresh_process(tmp_path / "work", NUMBA_CACHE_DIR=str(tmp_path / "kernels"),
                                  PREFECT_HOME=str(tmp_path / "prefect-home"))
    assert got["numba_cache"] == str(tmp_path / "kernels")
    assert got["prefect_home"] == str(tmp_path / "prefect-home")
