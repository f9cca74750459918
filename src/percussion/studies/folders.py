"""The output folder of a study command: created, held by one command, and left as it was
when the command refuses to run.

:func:`claimed_folder` creates ``OUT`` (a file in the way is refused by name), holds
``flock`` on its lock file for the whole command (:func:`folder_lock`: a second command
into the same folder is refused at once; the kernel drops the lock when the process
dies, however it dies, so a killed command leaves no stale lock), and, when the command
stops with an error before it wrote anything, removes what it created: the lock file and
the folders it made. Refused input leaves the file system as it was.
"""

from __future__ import annotations

import fcntl
import os
from contextlib import contextmanager
from pathlib import Path
from typing import Callable, Iterator

__all__ = ["folder_lock", "make_folder", "claimed_folder"]


@contextmanager
def folder_lock(out: Path, name: str, refused: Callable[[str], Exception]) -> Iterator[None]:
    """Hold ``flock`` on ``out/name`` (the file names its holder) while the block runs; when
    another process holds it, raise ``refused(holder)`` at once. The kernel drops the lock
    when the process dies, however it dies: a killed run leaves no stale lock. ``flock``
    needs a file system that supports it between the machines that write into one folder
    (local disks, NFSv4 do)."""
    f = open(out / name, "a+", encoding="utf-8")
    try:
        try:
            fcntl.flock(f, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            f.seek(0)
            raise refused(f.read().strip() or "another process") from None
        f.seek(0)
        f.truncate()
        f.write(f"pid {os.getpid()} on {os.uname().nodename}\n")
        f.flush()
        yield
    finally:
        f.close()  # releases the lock


def make_folder(out: Path, error: Callable[[str], Exception]) -> list[Path]:
    """Create the folder ``out`` and its missing parents; return those created, outermost
    first. A file in the way (at ``out`` or above it), or a folder that cannot be created
    or written, raises ``error(message)`` naming ``--out``."""
    out = Path(out)
    missing = [p for p in (out, *out.parents) if not p.exists()][::-1]
    for p in (out, *out.parents):
        if p.exists() and not p.is_dir():
            where = "it" if p == out else f"{p}"
            raise error(f"--out {out}: {where} exists and is not a folder")
        if p.exists():
            break
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise error(f"--out {out}: cannot create the folder ({exc.strerror or exc})") from None
    if not os.access(out, os.W_OK | os.X_OK):
        raise error(f"--out {out}: the folder is not writable")
    return missing


@contextmanager
def claimed_folder(out: Path, lock: str, refused: Callable[[str], Exception],
                   error: Callable[[str], Exception]) -> Iterator[Path]:
    """``out`` created (:func:`make_folder`, refusals as ``error``) and held
    (:func:`folder_lock` on ``out/lock``, ``refused(holder)`` when another command holds
    it) while the block runs; yields its resolved path. When the block raises having
    written nothing into the folder, the lock file (if this call created it) and the
    folders this call created are removed: the folder is left as it was."""
    out = Path(out)
    created = make_folder(out, error)
    before = {p.name for p in out.iterdir()}
    lock_path = out / lock
    try:
        with folder_lock(out, lock, refused):
            yield out.resolve()
    except BaseException:
        if lock not in before and {p.name for p in out.iterdir()} == before | {lock}:
            lock_path.unlink(missing_ok=True)  # the command wrote nothing: leave no trace of it
        for p in reversed(created):
            try:
                p.rmdir()  # only when empty
            except OSError:
                break
        raise
