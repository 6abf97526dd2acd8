"""Atomic file writes: a killed run never leaves a half-written file (docs/design.md,
'Code layout and conventions').

Every writer puts its bytes in a temporary file in the target's own directory, flushes and fsyncs
it, then `os.replace`s it over the target, which POSIX makes atomic: a reader sees the old file or
the new one, never a mix. The file gets the mode an ordinary `open` would give it (0666 less the
umask; a temporary file alone would stay 0600, unreadable to the others on a shared machine). A
write that fails (full disk, read-only folder) leaves the target as it was. No jax import here.
"""

from __future__ import annotations

import os
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import IO

TMP_PREFIX = ".tmp-"


def _file_mode() -> int:
    """0666 less the process's umask (read without changing it where /proc allows)."""
    try:
        for line in Path("/proc/self/status").read_text().splitlines():
            if line.startswith("Umask:"):
                return 0o666 & ~int(line.split()[1], 8)
    except (OSError, ValueError, IndexError):
        pass
    mask = os.umask(0o022)
    os.umask(mask)
    return 0o666 & ~mask


def write_with(path: str | Path, write_fn: Callable[[IO[bytes]], None]) -> Path:
    """Calls write_fn(binary file) on a temp file beside `path`, then renames it to `path`."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=TMP_PREFIX + path.name + ".", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as fh:
            os.fchmod(fh.fileno(), _file_mode())
            write_fn(fh)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except OSError as e:
        Path(tmp).unlink(missing_ok=True)
        if e.filename is None:  # a failed write (a full disk) names no file: name the target
            raise OSError(e.errno, e.strerror or str(e), str(path)) from e
        raise
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path


def write_bytes(path: str | Path, data: bytes) -> Path:
    """Atomically writes `data` to `path`."""
    return write_with(path, lambda fh: fh.write(data))


def write_text(path: str | Path, text: str) -> Path:
    """Atomically writes UTF-8 `text` to `path`."""
    return write_bytes(path, text.encode("utf-8"))


def remove_stale_temps(directory: str | Path) -> None:
    """Deletes temp files a killed writer left in `directory` (never a finished file)."""
    directory = Path(directory)
    if directory.is_dir():
        for tmp in directory.glob(TMP_PREFIX + "*"):
            tmp.unlink(missing_ok=True)


def check_writable(directory: str | Path) -> Path:
    """Makes `directory` if missing and checks a file can be written in it; raises OSError
    naming the folder (read-only, no permission, full) before any work is done."""
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    try:
        fd, tmp = tempfile.mkstemp(prefix=TMP_PREFIX + "probe.", dir=directory)
    except OSError as e:
        raise OSError(e.errno, e.strerror, str(directory)) from None
    os.close(fd)
    os.unlink(tmp)
    return directory
