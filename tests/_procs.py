"""Helpers of the tests that start servers and daemons in their own process group."""

import os
import signal
import subprocess
import time


def _group_alive(pgid):
    try:
        os.killpg(pgid, 0)
    except ProcessLookupError:
        return False
    return True


def stop_process_group(proc, grace=20, kill_wait=10):
    """End ``proc`` (started with ``start_new_session=True``) and everything in its process group
    (a server's workers too, even where ``proc`` itself has already exited): SIGTERM, then SIGKILL
    to whatever of the group still runs after ``grace`` seconds."""
    deadline = time.monotonic() + grace
    if _group_alive(proc.pid):
        os.killpg(proc.pid, signal.SIGTERM)
    try:
        proc.wait(timeout=grace)
    except subprocess.TimeoutExpired:
        pass
    while _group_alive(proc.pid) and time.monotonic() < deadline:
        time.sleep(0.1)
    if _group_alive(proc.pid):
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait(timeout=kill_wait)
