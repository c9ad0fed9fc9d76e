"""Progress of long stages: a bar on the terminal (stderr) and a Prefect
progress artifact, updated a few dozen times per run, not every step."""

import sys
import time

from prefect.artifacts import create_progress_artifact, update_progress_artifact
from prefect.context import TaskRunContext

from tasks.publish import artifact_key


class StageProgress:
    def __init__(self, stage: str, scene: str, updates: int = 40) -> None:
        self.label, self.updates = f"{stage} {scene}", updates
        self.start = time.perf_counter()
        self.artifact = None
        if TaskRunContext.get() is not None:
            self.artifact = create_progress_artifact(0.0, key=artifact_key(stage, scene, "progress"),
                                                     description=f"{stage} of {scene}")

    def __call__(self, done: int, total: int, terms: dict) -> None:
        every = max(1, total // self.updates)
        if done % every and done != total:
            return
        fraction = done / max(total, 1)
        bar = "#" * round(30 * fraction)
        loss = terms.get("rgb")
        loss_text = f" rgb {loss:.4f}" if loss is not None else ""
        sys.stderr.write(f"\r{self.label} [{bar:<30}] {done}/{total} {time.perf_counter() - self.start:6.1f} s"
                         f"{loss_text}" + ("\n" if done == total else ""))
        sys.stderr.flush()
        if self.artifact is not None:
            update_progress_artifact(self.artifact, 100.0 * fraction)
