"""One writer per output folder or file (an advisory ``flock``) and atomic file writes (temporary file, fsync, rename).

A reader never sees a half-written file: every file is written under a temporary name in the same folder, flushed
to disk and moved into place with ``os.replace``. The lock is released by the kernel when its holder exits, so a
killed run never leaves a stale lock behind.
"""

from __future__ import annotations

import contextlib
import fcntl
import io
import json
import os
import zipfile
from pathlib import Path
from typing import Iterator

import numpy as np

LOCK_NAME = ".lock"


class FolderBusy(RuntimeError):
    """Another process holds the writer lock of an output folder (:func:`exclusive_folder`) or file
    (:func:`exclusive_file`)."""


def temporary_path(path: Path) -> Path:
    """A hidden temporary name next to ``path``, unique to this process."""
    return path.with_name(f".{path.name}.{os.getpid()}.tmp")


def write_bytes(path: str | os.PathLike, content: bytes) -> None:
    """Write ``content`` to ``path`` atomically (temporary file, fsync, rename)."""
    path = Path(path)
    temporary = temporary_path(path)
    try:
        with open(temporary, "wb") as handle:
            handle.write(content)
            handle.flush()
            os.fsync(handle.fileno())
        os.replace(temporary, path)
    finally:
        temporary.unlink(missing_ok=True)


def write_json(path: str | os.PathLike, value) -> None:
    """Write ``value`` as indented JSON to ``path`` atomically."""
    write_bytes(path, json.dumps(value, indent=1).encode())


def write_npy(path: str | os.PathLike, array: np.ndarray) -> None:
    """Write one array as ``.npy`` to ``path`` atomically."""
    buffer = io.BytesIO()
    np.save(buffer, array)
    write_bytes(path, buffer.getvalue())


def write_npz(path: str | os.PathLike, arrays: dict[str, np.ndarray]) -> None:
    """Write named arrays as ``.npz`` to ``path`` atomically."""
    buffer = io.BytesIO()
    np.savez(buffer, **arrays)
    write_bytes(path, buffer.getvalue())


def reproducible_npz(arrays: dict[str, np.ndarray]) -> bytes:
    """Compressed ``.npz`` bytes that depend only on the arrays (fixed member times): equal arrays, equal sha256."""
    buffer = io.BytesIO()
    with zipfile.ZipFile(buffer, "w", zipfile.ZIP_DEFLATED) as archive:
        for name, array in arrays.items():
            member = io.BytesIO()
            np.lib.format.write_array(member, np.ascontiguousarray(array), allow_pickle=False)
            info = zipfile.ZipInfo(f"{name}.npy", date_time=(1980, 1, 1, 0, 0, 0))
            info.compress_type = zipfile.ZIP_DEFLATED
            archive.writestr(info, member.getvalue())
    return buffer.getvalue()


@contextlib.contextmanager
def exclusive_folder(directory: str | os.PathLike, purpose: str = "written") -> Iterator[Path]:
    """Hold ``directory``'s writer lock (created if needed) for the block; :class:`FolderBusy` if another holds it."""
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    with _writer_lock(directory / LOCK_NAME, f"{directory} is being {purpose}", "another output folder"):
        yield directory


@contextlib.contextmanager
def exclusive_file(path: str | os.PathLike, purpose: str = "written") -> Iterator[Path]:
    """Hold the writer lock of output ``path`` (the hidden ``.<name>.lock`` beside it, its folder created if needed)
    for the block; :class:`FolderBusy` if another process holds it."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with _writer_lock(path.with_name(f".{path.name}.lock"), f"{path} is being {purpose}", "another output path"):
        yield path


@contextlib.contextmanager
def _writer_lock(lock: Path, busy: str, elsewhere: str) -> Iterator[None]:
    """flock ``lock`` (non-blocking) with this process's pid in it; FolderBusy "<busy> by another process ..."."""
    handle = open(lock, "a+")
    try:
        try:
            fcntl.flock(handle.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            handle.seek(0)
            holder = handle.read().strip() or "unknown"
            raise FolderBusy(f"{busy} by another process (pid {holder}); wait for it to finish or use "
                             f"{elsewhere}") from None
        handle.seek(0)
        handle.truncate()
        handle.write(str(os.getpid()))
        handle.flush()
        yield
    finally:
        handle.close()
