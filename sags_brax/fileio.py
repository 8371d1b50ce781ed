"""Writing files so that a crash never leaves one half-written."""

from __future__ import annotations

import json
import os


def atomic_write(path: str, data: bytes) -> None:
    """Write ``data`` to ``path`` through a temporary file, fsynced and renamed into place
    (``os.replace`` is atomic on POSIX): a reader sees the old file or the new one."""
    if os.path.dirname(path):
        os.makedirs(os.path.dirname(path), exist_ok=True)
    tmp = f"{path}.tmp{os.getpid()}"
    try:
        with open(tmp, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.remove(tmp)
        raise


def write_json(path: str, obj) -> None:
    """``obj`` as indented JSON at ``path``, atomically."""
    atomic_write(path, json.dumps(obj, indent=2).encode())
