"""Store locks: exclusive across processes and threads, a waiter is told who holds the lock, and a holder
killed with SIGKILL leaves no stale lock."""

import os
import signal
import subprocess
import sys
import threading
import time

from pastel_core.fileio.locks import exclusive

HOLD = """
import sys, time
from pastel_core.fileio.locks import exclusive
with exclusive(sys.argv[1]):
    print("held", flush=True)
    time.sleep(float(sys.argv[2]))
"""


def _holder(lock, seconds):
    proc = subprocess.Popen([sys.executable, "-c", HOLD, str(lock), str(seconds)], stdout=subprocess.PIPE,
                            text=True)
    assert proc.stdout.readline().strip() == "held"
    return proc


def test_a_waiter_is_told_who_holds_it_and_gets_it_after(tmp_path):
    lock = tmp_path / "locks" / "x.lock"
    proc = _holder(lock, 1.0)
    told = []
    with exclusive(lock, on_wait=told.append, poll_s=0.05) as waited:
        pass
    proc.wait(timeout=30)
    assert waited > 0.3 and len(told) == 1 and f"pid {proc.pid}" in told[0]  # it waited for the holder


def test_a_killed_holder_leaves_no_stale_lock(tmp_path):
    lock = tmp_path / "x.lock"
    proc = _holder(lock, 60)
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    start = time.monotonic()
    with exclusive(lock, poll_s=0.05):
        assert time.monotonic() - start < 5


def test_threads_of_one_process_exclude_each_other(tmp_path):
    lock, inside, overlaps = tmp_path / "x.lock", [], []

    def work():
        with exclusive(lock, poll_s=0.01):
            inside.append(1)
            overlaps.append(len(inside))
            time.sleep(0.05)
            inside.pop()

    threads = [threading.Thread(target=work) for _ in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert overlaps == [1, 1, 1, 1]
