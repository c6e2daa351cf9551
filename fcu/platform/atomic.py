"""Files that are either the old version or the complete new one: write a temporary file in
the same folder, fsync it, rename it over the target, fsync the folder. Used for the firmware's
parameter store and every output the ground station writes."""

from __future__ import annotations

import os
import shutil
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import BinaryIO


def _atomic(path: Path, fill: Callable[[BinaryIO], object],
            before_rename: Callable[[], object] | None = None) -> None:
    path = Path(path)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as f:
            fill(f)
            f.flush()
            os.fsync(f.fileno())
        if before_rename is not None:  # a fault-injection point for the crash tests
            before_rename()
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except FileNotFoundError:
            pass
        raise
    try:  # make the rename itself durable
        dfd = os.open(path.parent, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(dfd)
    except OSError:
        pass
    finally:
        os.close(dfd)


def atomic_write_bytes(path: Path, data: bytes,
                       before_rename: Callable[[], object] | None = None) -> None:
    """Write ``data`` to ``path``: afterwards the file is either the old one or the complete
    new one, whatever happens meanwhile (a kill, a full disk). ``before_rename`` runs between
    the fsync of the temporary file and the rename (fault injection)."""
    _atomic(path, lambda f: f.write(data), before_rename)


def atomic_copy(src: BinaryIO, path: Path) -> None:
    """Copy the open binary file ``src`` (from its start) to ``path`` the same way."""
    src.seek(0)
    _atomic(path, lambda f: shutil.copyfileobj(src, f))
