"""The layers point one way: pastel_core never imports Prefect, tasks never
import flows."""

import ast
import subprocess
import sys
from pathlib import Path

from tests.helpers.source import ROOT, imported_modules, python_files


def _imports(package: str) -> dict[Path, set[str]]:
    return {path: imported_modules(ast.parse(path.read_text(), str(path))) for path in python_files(package)}


def test_core_never_imports_prefect_or_upper_layers():
    bad = {str(p): n & {"prefect", "tasks", "flows", "deploy"} for p, n in _imports("pastel_core").items()}
    assert not {p: n for p, n in bad.items() if n}


def test_tasks_never_import_flows():
    bad = {str(p): n & {"flows", "deploy"} for p, n in _imports("tasks").items()}
    assert not {p: n for p, n in bad.items() if n}


def test_importing_core_loads_no_prefect():
    code = (
        "import sys, pkgutil, importlib, pastel_core\n"
        "for m in pkgutil.walk_packages(pastel_core.__path__, 'pastel_core.'):\n"
        "    importlib.import_module(m.name)\n"
        "assert 'prefect' not in sys.modules, 'prefect was imported'\n"
    )
    subprocess.run([sys.executable, "-c", code], check=True, cwd=ROOT)


def test_cli_module_imports_no_prefect_at_import_time():
    code = "import sys, flows.cli; assert 'prefect' not in sys.modules"
    subprocess.run([sys.executable, "-c", code], check=True, cwd=ROOT)
