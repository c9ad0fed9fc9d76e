"""The body of a stage task: its own compute time, and for the heavy stages a
concurrency slot.

A heavy task body (prior, fit, refine, render) takes one slot of the dataset
job's Prefect global concurrency limit while it computes, so at most
``limit`` of them run at once (one 4DGS fit per GPU) while the light stages
of other scenes go on. The slot is taken inside the task body, so a cache hit
never waits for one; outside a dataset job there is no limit. The time spent
in the body is what ``report.json`` calls ``compute_seconds``: the stage's
wall time minus it is orchestration (cache look-up, result storage, API calls).
Its peak resident memory is ``report.json``'s ``peak_rss_gib``: on Linux the
process's peak (``VmHWM``) is reset when the body starts and read when it
ends, so it is the most memory the process held while the stage computed
(with scenes computing side by side in one process, theirs too); elsewhere
it is not recorded.
"""

import contextlib
import time
from collections.abc import Iterator
from contextvars import ContextVar
from dataclasses import dataclass, field
from pathlib import Path

from prefect.concurrency.sync import concurrency


@dataclass
class StageTimes:
    limit: str | None
    waits: list[float] = field(default_factory=list)
    compute: list[float] = field(default_factory=list)
    peak_rss: list[int] = field(default_factory=list)  # bytes, one per body that could read it

    def peak_rss_gib(self) -> float | None:
        return max(self.peak_rss) / 2**30 if self.peak_rss else None


_STATUS, _CLEAR_REFS = Path("/proc/self/status"), Path("/proc/self/clear_refs")


def reset_peak_rss() -> bool:
    """Resets the process's peak resident memory to its current one (Linux); False where it cannot."""
    try:
        _CLEAR_REFS.write_text("5")
    except OSError:
        return False
    return True


def peak_rss_bytes() -> int | None:
    """The process's peak resident memory since start or since ``reset_peak_rss`` (Linux), else None."""
    try:
        line = next(x for x in _STATUS.read_text().splitlines() if x.startswith("VmHWM:"))
    except (OSError, StopIteration):
        return None
    return int(line.split()[1]) * 1024


_CURRENT: ContextVar[StageTimes | None] = ContextVar("pastel_stage_times", default=None)


@contextlib.contextmanager
def stage_times(limit: str | None) -> Iterator[StageTimes]:
    """Inside, stage bodies record their times here and heavy ones take slots of ``limit`` (None: no limit)."""
    times = StageTimes(limit)
    token = _CURRENT.set(times)
    try:
        yield times
    finally:
        _CURRENT.reset(token)


@contextlib.contextmanager
def stage_body(heavy: bool = False) -> Iterator[None]:
    """Wraps a task's call of its ``pastel_core`` stage function."""
    times = _CURRENT.get()
    if times is None:
        yield
        return
    slot = contextlib.nullcontext()
    start = time.perf_counter()
    if heavy and times.limit:
        slot = concurrency(times.limit, occupy=1, strict=True)  # strict: a missing limit is an error
    with slot:
        times.waits.append(time.perf_counter() - start)
        start = time.perf_counter()
        measured = reset_peak_rss()
        try:
            yield
        finally:
            times.compute.append(time.perf_counter() - start)
            peak = peak_rss_bytes() if measured else None
            if peak is not None:
                times.peak_rss.append(peak)
