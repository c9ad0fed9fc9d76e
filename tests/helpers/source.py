"""The project's Python source, read as syntax trees."""

import ast
import hashlib
import importlib.metadata
import shutil
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def python_files(*packages: str) -> list[Path]:
    return [p for package in packages for p in sorted((ROOT / package).rglob("*.py"))]


def imported_modules(tree: ast.AST) -> set[str]:
    """Top-level names of the absolute imports in ``tree`` (``import a.b`` and ``from a.b import c`` give a)."""
    names = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names |= {a.name.split(".")[0] for a in node.names}
        elif isinstance(node, ast.ImportFrom) and node.module and not node.level:
            names.add(node.module.split(".")[0])
    return names


def kernel_cache_dir() -> Path:
    """A Numba cache for the tests, kept between test sessions while ``pastel_core``'s source is unchanged.

    Every process of a test session (pytest's and each ``pastel`` it starts) and both tiers of a CI run
    share it: a fresh cache costs a ``pastel run`` about a minute of compilation. Numba invalidates a cached
    kernel when its own file changes but not when a kernel it calls from another file does, so the folder is
    keyed on the whole package's source (and Python's and Numba's versions); older folders are removed.
    """
    digest = hashlib.sha256(f"{sys.version}|{importlib.metadata.version('numba')}".encode())
    for path in python_files("pastel_core"):
        digest.update(str(path.relative_to(ROOT)).encode() + b"\0" + path.read_bytes() + b"\0")
    parent = ROOT / ".pytest_cache" / "numba"
    folder = parent / digest.hexdigest()[:16]
    for old in parent.glob("*"):
        if old != folder:
            shutil.rmtree(old, ignore_errors=True)
    folder.mkdir(parents=True, exist_ok=True)
    return folder
