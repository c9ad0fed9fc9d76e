"""Exclusive locks between runs that share a store: one computes a stage, the others wait, then reuse it.

``flock`` on a file under the store: the kernel releases it when its holder exits, however it exits
(SIGKILL included), so a crashed run never leaves a stale lock behind. Threads of one process take a
process-local lock first (they share the process's view of the file), then the file lock. The lock file
holds the holder's host and pid, for the message a waiting run logs. (Over NFS, Linux maps ``flock`` to
POSIX byte-range locks, which NFSv4 servers honour across machines.)
"""

import contextlib
import fcntl
import os
import threading
import time
from collections.abc import Callable, Iterator
from pathlib import Path

_LOCAL: dict[str, threading.Lock] = {}
_LOCAL_GUARD = threading.Lock()


def _local_lock(path: Path) -> threading.Lock:
    with _LOCAL_GUARD:
        return _LOCAL.setdefault(str(path), threading.Lock())


@contextlib.contextmanager
def exclusive(path: Path, on_wait: Callable[[str], None] | None = None, poll_s: float = 0.2) -> Iterator[float]:
    """Hold an exclusive lock on ``path`` (created if needed); yields the seconds spent waiting for it.

    ``on_wait(holder)`` is called once when the lock is held by someone else (``holder``: "host pid N").
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    start = time.monotonic()
    local = _local_lock(path)
    told = False
    if not local.acquire(blocking=False):
        if on_wait:
            on_wait("another thread of this process")
            told = True
        local.acquire()
    try:
        with open(path, "a+") as handle:
            while True:
                try:
                    fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
                    break
                except BlockingIOError:
                    if on_wait and not told:
                        handle.seek(0)
                        on_wait(handle.read().strip() or "another process")
                        told = True
                    time.sleep(poll_s)
            handle.seek(0)
            handle.truncate()
            handle.write(f"{os.uname().nodename} pid {os.getpid()}\n")
            handle.flush()
            try:
                yield time.monotonic() - start
            finally:
                fcntl.flock(handle, fcntl.LOCK_UN)
    finally:
        local.release()
