"""The pipeline's stages, in pipeline order: the one list every other place
derives the order from (the flow, the reliability benchmark, the tests), and
the code each stage depends on.

Every stage has one shape: its entry point ``<name>_stage`` in ``module``
(``pastel_core/<package>/stage.py``) beside its ``<Name>Config``, taking its
input artifacts, then its config, then the ``ArtifactStore``, then
(optionally) a ``Progress`` callback; its task ``tasks/<name>.py`` is a thin
wrapper of it (``tests/test_stages.py`` checks all of this).

A stage's *code version* is a digest of its explicit ``version`` number and
the code of every ``pastel_core`` package it uses: each module's syntax tree
without its docstrings (comments and layout are not in the tree). Cache keys
include it, so editing the code behind a stage invalidates that stage's
cached results (Prefect's ``TASK_SOURCE`` only hashes the thin task wrapper),
while unrelated edits, and edits of documentation alone, keep them.

A config field marked ``NOT_IN_CACHE_KEY`` does not enter its stage's cache
key (its default does): a setting that changes how a stage computes but not
what, or a path whose files enter the key by content instead.
"""

import ast
import functools
import hashlib
import threading
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

_CORE_ROOT = Path(__file__).resolve().parent

#: ``Field(..., json_schema_extra=NOT_IN_CACHE_KEY)``: the field's value does not enter its stage's cache key.
NOT_IN_CACHE_KEY = {"cache_key": False}

#: A stage's progress callback: (steps done, steps in all, the latest loss terms or other figures).
Progress = Callable[[int, int, dict], None]


@dataclass(frozen=True)
class StageInfo:
    name: str
    package: str  # the pastel_core package whose stage.py holds the entry point
    packages: tuple[str, ...]  # pastel_core sub-packages / modules the stage runs
    version: int  # bump when outputs change for a reason the source digest cannot see

    @property
    def module(self) -> str:
        return f"pastel_core.{self.package}.stage"

    @property
    def entry_point(self) -> str:
        return f"{self.name}_stage"

    @property
    def config(self) -> str:
        return f"{self.name.capitalize()}Config"


# What every stage that loads or renders the 4D Gaussian scene runs.
_GAUSSIANS = ("gaussians/__init__.py", "gaussians/model.py", "gaussians/motion.py", "gaussians/checkpoint.py",
              "gaussians/rasterize", "parallel.py", "fileio", "geometry", "artifacts", "stages.py", "errors.py")
_BASE = ("fileio", "geometry", "artifacts", "stages.py", "errors.py")

STAGES: dict[str, StageInfo] = {info.name: info for info in (
    StageInfo("ingest", "scenes", ("scenes",) + _BASE, 1),
    StageInfo("estimate", "estimate", ("estimate", "evaluate/__init__.py", "evaluate/holdout.py") + _BASE, 1),
    StageInfo("panorama", "panorama", ("panorama", "parallel.py") + _BASE, 1),
    StageInfo("trajectory", "trajectory", ("trajectory", "panorama", "parallel.py", "viz") + _BASE, 1),
    StageInfo("expand", "expand", ("expand",) + _BASE, 1),
    StageInfo("prior", "prior", ("prior", "expand") + _BASE, 1),
    StageInfo("fit", "fit", _GAUSSIANS + ("fit", "gaussians/init.py", "gaussians/densify.py", "expand",
                                          "evaluate/__init__.py", "evaluate/metrics.py", "viz"), 1),
    StageInfo("refine", "refine", _GAUSSIANS + ("refine", "fit", "gaussians/init.py", "gaussians/densify.py",
                                                "expand", "evaluate/__init__.py", "evaluate/metrics.py", "viz"), 1),
    StageInfo("render", "render", _GAUSSIANS + ("render", "gaussians/background.py"), 1),
    StageInfo("evaluate", "evaluate", ("evaluate",) + _BASE, 2),
)}


def _sources(entry: str) -> list[Path]:
    path = _CORE_ROOT / entry
    if path.is_file():
        return [path]
    if not path.is_dir():
        raise KeyError(f"stage code entry {entry!r} is not in pastel_core ({path})")
    return sorted(path.rglob("*.py"))


def require_stage(name: str | None) -> str | None:
    """``name`` when it is a stage (or None); else a ValueError listing the stages."""
    if name is not None and name not in STAGES:
        raise ValueError(f"{name!r} is not a stage; the stages are {', '.join(STAGES)}")
    return name


@functools.cache
def stage_code_version(stage: str) -> str:
    """Digest of a stage's version number and the source it depends on."""
    info = STAGES[stage]
    digest = hashlib.sha256(f"{info.name}:{info.version}".encode())
    for entry in info.packages:
        for path in _sources(entry):
            digest.update(str(path.relative_to(_CORE_ROOT)).encode() + b"\0")
            digest.update(_code_of_file(path))
    return digest.hexdigest()


_PARSED: dict[bytes, bytes] = {}  # sha256 of a source -> sha256 of its code: one parse per distinct source


def _code_of_file(path: Path) -> bytes:
    source = path.read_bytes()
    raw = hashlib.sha256(source).digest()
    if raw not in _PARSED:
        _PARSED[raw] = hashlib.sha256(code_of(source)).digest()
    return _PARSED[raw]


_DOCUMENTED = (ast.Module, ast.ClassDef, ast.FunctionDef, ast.AsyncFunctionDef)
# CPython 3.11's AST constructor counts its recursion depth per interpreter, not per thread: when a finaliser run
# by the garbage collector mid-parse lets another thread parse too, one of them raises a spurious "SystemError:
# AST constructor recursion depth mismatch" (python/cpython#106905). A dataset job on the thread runner
# computes several scenes' cache keys at once, so the parses take turns.
_PARSE_LOCK = threading.Lock()


def code_of(source: bytes) -> bytes:
    """A module's code as its cache key sees it: the syntax tree without docstrings (``ast.dump``: no
    comments, no layout, no line numbers)."""
    with _PARSE_LOCK:
        tree = ast.parse(source)
    for node in ast.walk(tree):
        if (isinstance(node, _DOCUMENTED) and node.body and isinstance(node.body[0], ast.Expr)
                and isinstance(node.body[0].value, ast.Constant) and isinstance(node.body[0].value.value, str)):
            node.body = node.body[1:] or [ast.Pass()]
    return ast.dump(tree).encode()
