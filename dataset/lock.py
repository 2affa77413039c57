"""One writer per dataset folder: an exclusive advisory lock (`fcntl.flock`) on
`<out>/.lock`, which holds the writer's pid. A second run on the same folder is refused,
naming that pid; the kernel drops the lock when its holder dies however it dies (kill -9, the
OOM killer), so a dead run never leaves the folder stuck.
"""

from __future__ import annotations

import fcntl
import os
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

LOCK = ".lock"


class FolderBusy(RuntimeError):
    """Another live process holds the folder's lock."""


@contextmanager
def writer_lock(out: Path) -> Iterator[Path]:
    """Hold `out`'s writer lock for the block (creating `out`); FolderBusy when another
    process holds it."""
    out.mkdir(parents=True, exist_ok=True)
    path = out / LOCK
    fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            holder = os.pread(fd, 32, 0).decode(errors="replace").strip() or "unknown"
            raise FolderBusy(f"{out} is being written by another run (pid {holder}, lock "
                             f"{path}); wait for it to end or use another --out") from None
        os.ftruncate(fd, 0)
        os.pwrite(fd, f"{os.getpid()}\n".encode(), 0)
        yield path
    finally:
        os.close(fd)  # releases the lock


__all__ = ["LOCK", "FolderBusy", "writer_lock"]
