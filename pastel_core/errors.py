"""Error hierarchy of pastel: every failure a user can cause has a typed error.

Messages show what was found against what was expected and name the file
involved, so a dataset job can report one clear line per failed scene.
"""

import contextlib
from collections.abc import Iterator
from pathlib import Path


class PastelError(Exception):
    """Base class of every error pastel raises on purpose.

    Subclasses whose constructor takes other arguments than the message keep
    them in ``_init_args`` so the error survives pickling: a scene that fails
    in a process-pool worker reaches the parent as the same typed error.
    """

    _init_args: tuple | None = None

    def __reduce__(self):
        if self._init_args is None:
            return super().__reduce__()
        return (self.__class__, self._init_args, self.__dict__)


class ShapeError(PastelError, ValueError):
    """An array has the wrong shape."""

    def __init__(self, what: str, actual_shape: tuple, expected_shape: str) -> None:
        self._init_args = (what, tuple(actual_shape), expected_shape)
        self.actual_shape = tuple(actual_shape)
        self.expected_shape = expected_shape
        super().__init__(f"{what}: shape {self.actual_shape} but expected {expected_shape}")


class ConventionError(PastelError, ValueError):
    """Input violates a convention (not a rotation, non-unit quaternion, ...)."""


class ArtifactError(PastelError):
    """A stored artifact is missing, altered or malformed."""

    def __init__(self, path: Path | str, problem: str) -> None:
        self._init_args = (path, problem)
        self.path = Path(path)
        self.problem = problem
        super().__init__(f"{self.path}: {problem}")


class SceneError(PastelError):
    """A scene folder on disk is incomplete or malformed."""

    def __init__(self, path: Path | str, problem: str) -> None:
        self._init_args = (path, problem)
        self.path = Path(path)
        self.problem = problem
        super().__init__(f"{self.path}: {problem}")


class StageError(PastelError):
    """A pipeline stage could not produce its output."""


@contextlib.contextmanager
def naming_scene(name: str) -> Iterator[None]:
    """A ``StageError`` raised inside (by code that does not know the scene) says which scene:
    ``scene <name>: <cause>``."""
    try:
        yield
    except StageError as err:
        if str(err).startswith(f"scene {name}:"):
            raise
        raise StageError(f"scene {name}: {err}") from err


class BackendError(PastelError, RuntimeError):
    """A compute backend that was asked for cannot run here (no CUDA, package missing)."""


class ConfigError(PastelError, ValueError):
    """A configuration value or file is invalid (names the key or file and what was expected)."""
