"""A process a test started is never left behind: a failed assertion must not leave a daemon
running beside the next test (holding its ports, its cores, its log)."""

from __future__ import annotations

import os
import signal
import subprocess
from collections.abc import Iterator
from contextlib import contextmanager


@contextmanager
def reaped(p: subprocess.Popen, group: bool = False) -> Iterator[subprocess.Popen]:
    """p, SIGKILLed (its process group too, if group) and waited for if it is alive when the
    block ends, however it ends."""
    try:
        yield p
    finally:
        if p.poll() is None:
            if group:
                os.killpg(p.pid, signal.SIGKILL)
            else:
                p.kill()
            p.communicate()


def stop(p: subprocess.Popen, sig: int = signal.SIGTERM, timeout_s: float = 60.0) -> tuple:
    """Send sig and collect what p wrote until it ends (TimeoutExpired if it does not)."""
    p.send_signal(sig)
    return p.communicate(timeout=timeout_s)
