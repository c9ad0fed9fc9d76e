"""The project's Python source, read as syntax trees."""

import ast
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
