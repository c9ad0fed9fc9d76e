"""The layers point one way: pastel_core never imports Prefect, tasks never
import flows, and bench (measurements, handed what they measure by ``pastel
bench``) imports none of flows, tasks or deploy."""

import ast
import subprocess
import sys

from tests.helpers.source import ROOT, imported_modules, python_files


def _forbidden_imports(package: str, forbidden: set[str]) -> dict[str, set[str]]:
    """Each file of ``package`` that imports one of ``forbidden`` (anywhere, in functions too), with those names."""
    found = {str(path): imported_modules(ast.parse(path.read_text(), str(path))) & forbidden
             for path in python_files(package)}
    return {path: names for path, names in found.items() if names}


def test_core_never_imports_prefect_or_upper_layers():
    assert not _forbidden_imports("pastel_core", {"prefect", "tasks", "flows", "deploy"})


def test_tasks_never_import_flows():
    assert not _forbidden_imports("tasks", {"flows", "deploy"})


def test_bench_never_imports_flows_tasks_or_deploy():
    assert not _forbidden_imports("bench", {"flows", "tasks", "deploy"})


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
