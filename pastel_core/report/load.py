"""A run folder as the report reads it: ``report.json``, each stage's validated manifest, the store."""

from dataclasses import dataclass
from pathlib import Path
from typing import TypeVar

import numpy as np
from pydantic import BaseModel

from pastel_core.artifacts.manifests import STAGE_MANIFESTS
from pastel_core.artifacts.models import ArtifactRef, SceneArtifact
from pastel_core.artifacts.report import RunReport
from pastel_core.fileio.dycheck import read_model
from pastel_core.fileio.store import ArtifactStore, StoreSpec

M = TypeVar("M", bound=BaseModel)


@dataclass(frozen=True)
class RunFolder:
    """What one ``pastel run`` left: its report, the manifests of the stages that completed, its store."""

    root: Path
    report: RunReport
    manifests: dict[str, BaseModel]
    store: ArtifactStore | None  # None: the run's store is not on this machine (the folder was copied)

    def manifest(self, stage: str, model: type[M]) -> M | None:
        found = self.manifests.get(stage)
        return found if isinstance(found, model) else None

    @property
    def scene(self) -> SceneArtifact | None:
        """The scene as the estimate stage completed it, else as ingested (None: ingest failed)."""
        return self.manifest("estimate", SceneArtifact) or self.manifest("ingest", SceneArtifact)

    def array(self, ref: ArtifactRef) -> np.ndarray | None:
        """A store array, or None when the store or the file is gone (the page then says so)."""
        if self.store is None or not self.store.is_intact(ref):
            return None
        return self.store.get_array(ref, mmap=True)

    def file(self, ref: ArtifactRef) -> Path | None:
        """A store file's verified path, or None when the store or the file is gone."""
        if self.store is None or not self.store.is_intact(ref):
            return None
        return self.store.path_of(ref)

    def relative(self, path: Path) -> str | None:
        """``path`` (relative to the run folder) as a POSIX link when the file exists, else None."""
        return path.as_posix() if (self.root / path).is_file() else None


def load_run(run_dir: Path) -> RunFolder:
    """Read a run folder; a stage whose manifest is missing is left out (it failed or never ran)."""
    root = Path(run_dir).resolve()
    report = read_model(root / "report.json", RunReport)
    manifests = {}
    for record in report.stages:
        if record.manifest is not None and (root / record.manifest).is_file():
            manifests[record.name] = read_model(root / record.manifest, STAGE_MANIFESTS[record.name])
    store_root = Path(report.store_root)
    store = ArtifactStore(StoreSpec(root=store_root)) if (store_root / "objects").is_dir() else None
    return RunFolder(root, report, manifests, store)
