"""What the terminal shows: progress bars, tables, one-line errors; the rest
goes to a log file.

Prefect's console handler would print a traceback for every failed task; the
CLI turns it down (INFO with ``-v``, everything with ``--debug``) and writes
every log record, tracebacks included, to ``WORK/logs/<command>-<time>.log``.
"""

import contextlib
import datetime as dt
import logging
from collections.abc import Iterator
from pathlib import Path

from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn, TimeRemainingColumn
from rich.table import Table

stderr = Console(stderr=True)
stdout = Console()


def log_file_path(work: Path, command: str) -> Path:
    stamp = dt.datetime.now(dt.UTC).strftime("%Y%m%dT%H%M%S")
    path = Path(work) / "logs" / f"{command}-{stamp}.log"
    path.parent.mkdir(parents=True, exist_ok=True)
    return path


def route_logs(log_path: Path, console_level: int) -> None:
    """Every record at INFO and up to ``log_path``; the terminal only ``console_level`` and up.

    Call after ``import prefect`` (it configures logging at import).
    """
    from prefect.logging.handlers import PrefectConsoleHandler

    handler = logging.FileHandler(log_path, encoding="utf-8")
    handler.setFormatter(logging.Formatter("%(asctime)s | %(levelname)-7s | %(threadName)s | %(name)s - %(message)s"))
    handler.setLevel(logging.INFO)
    root = logging.getLogger()
    root.addHandler(handler)
    root.setLevel(logging.INFO)
    for name in ("pastel", "prefect", "prefect.flow_runs", "prefect.task_runs"):
        logging.getLogger(name).setLevel(min(logging.INFO, console_level))
    for logger in [root] + [logging.getLogger(n) for n in ("prefect", "uvicorn", "fastapi")]:
        for h in logger.handlers:
            if isinstance(h, PrefectConsoleHandler):
                h.setLevel(console_level)


@contextlib.contextmanager
def progress_bars(enabled: bool = True) -> Iterator[None]:
    """A progress display on stderr that long stages add their rows to (steps, elapsed, ETA)."""
    from tasks.progress import set_display

    if not enabled:
        yield
        return
    progress = Progress(TextColumn("{task.description:<24}"), BarColumn(), MofNCompleteColumn(),
                        TimeElapsedColumn(), TextColumn("eta"), TimeRemainingColumn(),
                        TextColumn("{task.fields[detail]}"), console=stderr, transient=True)
    with progress:
        set_display(progress)
        try:
            yield
        finally:
            set_display(None)


def print_table(title: str, rows: list[dict[str, str]], console: Console = stdout) -> None:
    """A rich table on a terminal; a Markdown table when the output goes to a file or a pipe."""
    if not rows:
        return
    if not console.is_terminal:
        header = list(rows[0])
        lines = [title, "", "| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
        lines += ["| " + " | ".join(r[h] for h in header) + " |" for r in rows]
        console.file.write("\n".join(lines) + "\n")
        return
    table = Table(title=title, show_lines=False)
    for key in rows[0]:
        table.add_column(key, overflow="fold")
    for row in rows:
        table.add_row(*(row[k] for k in rows[0]))
    console.print(table)
