"""Atomic file writes: a killed run never leaves a half-written file (STYLE 'Run directory').

Every writer puts its bytes in a temporary file in the target's own directory, flushes and fsyncs
it, then `os.replace`s it over the target, which POSIX makes atomic: a reader sees the old file or
the new one, never a mix. No jax import here.
"""

from __future__ import annotations

import os
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import IO

TMP_PREFIX = ".tmp-"


def write_with(path: str | Path, write_fn: Callable[[IO[bytes]], None]) -> Path:
    """Calls write_fn(binary file) on a temp file beside `path`, then renames it to `path`."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=TMP_PREFIX + path.name + ".", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as fh:
            write_fn(fh)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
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
