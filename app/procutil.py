"""Small process helpers: die with the parent, read resident memory."""

from __future__ import annotations

import ctypes
import os
import signal
import sys

PR_SET_PDEATHSIG = 1


def die_with_parent(sig: int = signal.SIGKILL) -> None:
    """Ask Linux to send ``sig`` to this process when its parent (thread) dies; no-op elsewhere."""
    if not sys.platform.startswith("linux"):
        return
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(PR_SET_PDEATHSIG, int(sig), 0, 0, 0)
    except (OSError, AttributeError):
        return


def die_with(expected_parent: int) -> None:
    """SIGKILL this process when its parent (thread) dies; exit at once if ``expected_parent``
    is already gone (it died before the request was made)."""
    die_with_parent(signal.SIGKILL)
    if os.getppid() != expected_parent:
        os._exit(1)


def child_preexec(expected_parent: int) -> None:
    """``preexec_fn`` for supervised children: own process group, killed with the parent."""
    os.setpgid(0, 0)
    die_with(expected_parent)


def rss_bytes(pid: int | None = None) -> int:
    """Resident set size of ``pid`` (default: this process) from /proc, in bytes."""
    path = f"/proc/{pid or os.getpid()}/status"
    with open(path) as fh:
        for line in fh:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) * 1024
    return 0
