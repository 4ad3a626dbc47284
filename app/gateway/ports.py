"""Serial-port policy of the gateway operations: which ports may be opened, and one operation at
a time per device.

- Allowlist (``DLCC_SERIAL_ALLOWLIST``): exact paths or globs; a glob's ``*``, ``?`` and ``[...]``
  match within one path component (as :func:`glob.glob` does), and only absolute, normalised
  paths (no ``.``/``..`` components, no doubled slashes, no control characters) match a glob.
- Allowed ports must be character devices (a symlink to one is fine).
- :func:`port_lock`: an advisory ``flock`` on a file under ``<data_dir>/gateway-locks/``, keyed
  by the port's real path, serialises threads and processes on this host; a port held longer
  than the wait raises :class:`PortBusy`.

Nothing here opens a serial port.
"""

from __future__ import annotations

import fcntl
import fnmatch
import glob
import hashlib
import os
import stat
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Protocol

LOCK_DIR = "gateway-locks"
LOCK_WAIT_S = 2.0  # how long an operation waits for a port held by another one (s)
MAX_LISTED_PORTS = 64

CONTROL_CHARS = frozenset({chr(c) for c in range(0x20)} | {"\x7f"})


class HasDataDir(Protocol):
    """Anything with a ``data_dir`` (the service's :class:`app.settings.Settings`)."""

    @property
    def data_dir(self) -> Path: ...


class PortBusy(Exception):
    """Another gateway operation holds the device's lock."""


def has_control_chars(text: str) -> bool:
    return any(ch in CONTROL_CHARS for ch in text)


def _has_magic(pattern: str) -> bool:
    return any(ch in pattern for ch in "*?[")


def _segments_match(port: str, pattern: str) -> bool:
    """``fnmatch`` per path component (``*`` never crosses ``/``; hidden names need a dot)."""
    parts, pparts = port.split("/"), pattern.split("/")
    if len(parts) != len(pparts):
        return False
    for seg, pseg in zip(parts, pparts, strict=True):
        if seg.startswith(".") and not pseg.startswith("."):
            return False
        if not fnmatch.fnmatchcase(seg, pseg):
            return False
    return True


def _well_formed(port: str) -> bool:
    return (
        port.startswith("/")
        and not port.startswith("//")
        and os.path.normpath(port) == port
        and not has_control_chars(port)
    )


def matching_patterns(port: str, allowlist: list[str]) -> list[str]:
    """The allowlist entries ``port`` matches: an exact entry, or a glob matched by an absolute,
    normalised path (no ``.``/``..`` components, no doubled slashes) component by component."""
    out = []
    for pattern in allowlist:
        if port == pattern and not has_control_chars(port):
            out.append(pattern)
        elif _has_magic(pattern) and _well_formed(port) and _segments_match(port, pattern):
            out.append(pattern)
    return out


def port_allowed(port: str, allowlist: list[str]) -> bool:
    return bool(matching_patterns(port, allowlist))


def is_char_device(path: str) -> bool:
    """Whether ``path`` is (or links to) a character device; False if it cannot be stat'ed."""
    try:
        return stat.S_ISCHR(os.stat(path).st_mode)
    except (OSError, ValueError):
        return False


def expand_allowlist(allowlist: list[str], limit: int = MAX_LISTED_PORTS) -> list[str]:
    """Existing character devices named by the allowlist (globs expanded), sorted, at most ``limit``."""
    found: set[str] = set()
    for pattern in allowlist:
        names = glob.glob(pattern) if _has_magic(pattern) else [pattern]
        for name in names:
            if port_allowed(name, allowlist) and is_char_device(name):
                found.add(name)
    return sorted(found)[:limit]


@contextmanager
def port_lock(settings: HasDataDir, port: str, wait_s: float = LOCK_WAIT_S) -> Iterator[None]:
    """Exclusive advisory lock for one device across threads and processes on this host.

    Raises :class:`PortBusy` if the lock is not free within ``wait_s`` seconds."""
    directory = settings.data_dir / LOCK_DIR
    directory.mkdir(parents=True, exist_ok=True)
    key = hashlib.sha256(os.path.realpath(port).encode("utf-8", "replace")).hexdigest()[:32]
    fd = os.open(directory / f"{key}.lock", os.O_RDWR | os.O_CREAT | os.O_CLOEXEC, 0o600)
    try:
        deadline = time.monotonic() + wait_s
        while True:
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
                break
            except BlockingIOError as exc:
                if time.monotonic() >= deadline:
                    raise PortBusy(port) from exc
                time.sleep(0.02)
        yield
    finally:
        os.close(fd)  # releases the lock
