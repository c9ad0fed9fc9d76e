"""The embedded Prefect server's watchdog: a tiny process that stops the server when the ``pastel``
process that started it is gone, however it went (SIGKILL, an OOM kill, a scheduler's SIGTERM, a
crash), so that no server outlives its run.

Prefect's ``SubprocessASGIServer`` stops its uvicorn child from an ``atexit`` hook, which runs on a
normal exit or an exception but not on a signal: before this watchdog, a ``pastel run`` killed by SIGKILL
or SIGTERM left its server re-parented to init, still listening, about 260 MB each. The server's own
command line belongs to Prefect, so rather than change how it starts, this process watches it:

    python -m flows.server_watch OWNER_PID SERVER_PID

Every ``POLL_SECONDS`` it checks that the owner is still its parent; when it is not (the owner died and
this process was re-parented), it sends the server SIGTERM, then SIGKILL after ``GRACE_SECONDS``, and
exits. It also exits when the server is gone (stopped normally by its owner). It imports only the
standard library, so it starts in a few tens of milliseconds.
"""

import os
import signal
import sys
import time

POLL_SECONDS = 0.5
GRACE_SECONDS = 5.0


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    # a zombie (exited, not yet reaped by its parent) still answers signal 0
    try:
        with open(f"/proc/{pid}/stat") as handle:
            return handle.read().rsplit(")", 1)[1].split()[0] != "Z"
    except OSError:
        return True


def watch(owner: int, server: int) -> None:
    """Return once the server is gone: stopped by its owner, or by this watchdog after the owner died."""
    while _alive(server):
        if os.getppid() != owner:
            os.kill(server, signal.SIGTERM)
            deadline = time.monotonic() + GRACE_SECONDS
            while _alive(server) and time.monotonic() < deadline:
                time.sleep(0.1)
            if _alive(server):
                os.kill(server, signal.SIGKILL)
            return
        time.sleep(POLL_SECONDS)


if __name__ == "__main__":
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # a Ctrl-C reaches the whole group: the owner stops the server
    watch(int(sys.argv[1]), int(sys.argv[2]))
