"""Progress of long stages: a row of the terminal's progress display (when the
CLI has set one up), a Prefect progress artifact, and a log line every tenth;
updated a few dozen times per run, not every step."""

import logging
import threading
import time

from prefect.artifacts import create_progress_artifact, update_progress_artifact
from prefect.context import TaskRunContext

from tasks.publish import artifact_key

_log = logging.getLogger("pastel.progress")
_display_lock = threading.Lock()
_display = None  # a rich.progress.Progress the CLI owns (thread-safe); None: no terminal display


def set_display(progress) -> None:
    """Register the terminal's ``rich.progress.Progress`` (None to remove it)."""
    global _display
    with _display_lock:
        _display = progress


class StageProgress:
    def __init__(self, stage: str, scene: str, updates: int = 40) -> None:
        self.label, self.updates = f"{stage} {scene}", updates
        self.start = time.perf_counter()
        self.artifact = None
        self.row = None
        self.logged_tenth = -1
        if TaskRunContext.get() is not None:
            self.artifact = create_progress_artifact(0.0, key=artifact_key(stage, scene, "progress"),
                                                     description=f"{stage} of {scene}")

    def __call__(self, done: int, total: int, terms: dict) -> None:
        every = max(1, total // self.updates)
        if done % every and done != total:
            return
        fraction = done / max(total, 1)
        loss = terms.get("rgb")
        detail = f"rgb {loss:.4f}" if loss is not None else ""
        display = _display
        if display is not None:
            if self.row is None:
                self.row = display.add_task(self.label, total=total, detail=detail)
            display.update(self.row, completed=done, detail=detail)
            if done == total:
                display.remove_task(self.row)
        tenth = int(10 * fraction)
        if tenth != self.logged_tenth:
            self.logged_tenth = tenth
            _log.info("%s: %d/%d steps, %.1f s %s", self.label, done, total, time.perf_counter() - self.start, detail)
        if self.artifact is not None:
            update_progress_artifact(self.artifact, 100.0 * fraction)
