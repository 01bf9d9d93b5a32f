"""Unpack an archive (SSP, FMU) once per user instead of once per process (issue 14).

Every ``cosim/run.py`` process used to unpack the SSP and its FMUs (about 460 files) into
temporary directories and remove them at exit: about 0.1 s of a 2-s run, for files that do not
change between runs. :func:`unpacked` keeps each archive's unpacked tree in a per-user cache
directory, named by a fingerprint of the archive's contents, and reuses it:

* the fingerprint is the SHA-256 of the archive file's identity (resolved path, device, inode,
  size, modification time in ns) and of every member's name, CRC-32, sizes and date (the zip's
  central directory; no member is read), so a rebuilt or replaced archive gets a new tree, and a
  damaged copy is unpacked (and reported damaged) instead of being served from a good one;
* a tree is unpacked into a temporary sibling and renamed into place when complete, so a
  concurrent or interrupted process never sees half a tree (two processes unpacking the same
  archive at once both succeed; one of the two trees is kept);
* before a tree is reused, every member is checked to exist with its size (a tree damaged by hand
  is unpacked again);
* when a new tree is made, trees not used for :data:`MAX_AGE_DAYS` days, and all but the
  :data:`MAX_TREES` most recently used, are removed (a rebuild leaves its predecessors behind),
  and so are unpacking directories (``.unpacking-<pid>-*``) whose process is gone or that are
  older than a day.

The cache directory is ``$HSVL1_UNPACK_CACHE`` if set, else ``$XDG_CACHE_HOME/hsvl1-cosim/unpacked``
(default ``~/.cache/hsvl1-cosim/unpacked``). ``HSVL1_UNPACK_CACHE=off`` (or a directory that cannot
be created or written) gives the old behaviour: a temporary directory removed at exit.
"""

from __future__ import annotations

import hashlib
import json
import os
import re
import shutil
import tempfile
import time
import zipfile
from pathlib import Path
from typing import Callable

from cosim.scratch import pid_alive

#: Environment variable naming the cache directory (``off``: no cache).
ENV = "HSVL1_UNPACK_CACHE"
#: Start of the name of a tree being unpacked (then the pid and a dash), beside the trees.
WORK_PREFIX = ".unpacking-"
_WORK_NAME = re.compile(re.escape(WORK_PREFIX) + r"(\d+)-")
#: Marker written into a complete tree: the members and their sizes.
STAMP = ".hsvl1-unpacked.json"
#: Trees unused for longer are removed.
MAX_AGE_DAYS = 3
#: At most this many trees are kept (the most recently used).
MAX_TREES = 48


def cache_root() -> Path | None:
    """The cache directory, or ``None`` when caching is off."""
    value = os.environ.get(ENV)
    if value is not None:
        return None if value.strip().lower() in ("", "off", "0", "no", "false") else Path(value)
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "hsvl1-cosim" / "unpacked"


def fingerprint(archive: Path) -> tuple[str, list[tuple[str, int]]]:
    """``(hex digest, [(member, size), ...])`` of a zip archive: its file's identity and its
    central directory.

    Raises
    ------
    zipfile.BadZipFile, OSError
        If the archive cannot be read.
    """
    st = archive.stat()
    h = hashlib.sha256(repr((str(archive.resolve()), st.st_dev, st.st_ino, st.st_size,
                             st.st_mtime_ns)).encode())
    members = []
    with zipfile.ZipFile(archive) as z:
        for info in z.infolist():
            h.update(repr((info.filename, info.CRC, info.file_size, info.compress_size,
                           info.date_time)).encode())
            if not info.is_dir():
                members.append((info.filename, info.file_size))
    return h.hexdigest(), members


def _complete(tree: Path) -> bool:
    """Whether ``tree`` is a complete unpacked tree (stamp present, every member there with its
    size)."""
    try:
        members = json.loads((tree / STAMP).read_text())
        return all(os.stat(tree / name).st_size == size for name, size in members)
    except (OSError, ValueError, TypeError):
        return False


def _work_prefix() -> str:
    """Name prefix of this process's unpacking directories: ``.unpacking-<pid>-``."""
    return f"{WORK_PREFIX}{os.getpid()}-"


def _remove_abandoned_work(entries: list[Path]) -> None:
    """Remove unpacking directories whose process is gone (killed while unpacking, or stopped
    by a signal before it held the directory) or that are older than a day."""
    stale = time.time() - 86400.0
    for p in entries:
        m = _WORK_NAME.match(p.name)
        if not m:
            continue
        try:
            if pid_alive(int(m.group(1))) and p.stat().st_mtime > stale:
                continue
        except OSError:
            continue
        shutil.rmtree(p, ignore_errors=True)


def _prune(root: Path, keep: Path) -> None:
    """Remove the trees of ``root`` unused for :data:`MAX_AGE_DAYS` days and all but the
    :data:`MAX_TREES` most recently used (``keep`` always stays), and abandoned unpacking
    directories."""
    limit = time.time() - MAX_AGE_DAYS * 86400.0
    try:
        listed = list(root.iterdir())
    except OSError:
        return
    _remove_abandoned_work(listed)
    entries = [p for p in listed if p != keep and not p.name.startswith(".")]
    used = []
    for tree in entries:
        try:
            used.append(((tree / STAMP).stat().st_mtime, tree))
        except OSError:
            continue  # being made by another process, or not ours
    used.sort(reverse=True)
    for rank, (mtime, tree) in enumerate(used, start=1):
        if mtime < limit or rank >= MAX_TREES:
            shutil.rmtree(tree, ignore_errors=True)


def unpacked(archive: Path, prefix: str, unpack: Callable[[Path], None],
             fallback: Callable[[], Path]) -> Path:
    """The directory holding ``archive`` unpacked by ``unpack(directory)``, from the cache.

    Parameters
    ----------
    archive : Path
        The zip archive.
    prefix : str
        Start of the tree's name (the archive's stem and a dash).
    unpack : callable
        Unpacks the archive into the (empty, existing) directory it is given; its exceptions
        propagate (the caller turns them into messages).
    fallback : callable
        Returns a fresh temporary directory of this process; used when caching is off, the
        cache directory cannot be written or the archive's directory cannot be read.

    Returns
    -------
    Path
    """
    root = cache_root()
    if root is None:
        return _unpack_into(fallback(), unpack)
    try:
        digest, members = fingerprint(archive)
        root.mkdir(parents=True, exist_ok=True)
        tree = root / f"{prefix}{digest[:32]}"
        if _complete(tree):
            os.utime(tree / STAMP)
            return tree
        work = Path(tempfile.mkdtemp(prefix=_work_prefix(), dir=root))
    except (OSError, zipfile.BadZipFile, ValueError, EOFError):
        return _unpack_into(fallback(), unpack)
    try:
        unpack(work)
        (work / STAMP).write_text(json.dumps(members))
        if tree.exists():  # a damaged tree, or one another process just finished
            if _complete(tree):
                shutil.rmtree(work, ignore_errors=True)
                return tree
            shutil.rmtree(tree, ignore_errors=True)
        try:
            os.rename(work, tree)
        except OSError:
            if not _complete(tree):
                raise
            shutil.rmtree(work, ignore_errors=True)
    except BaseException:
        shutil.rmtree(work, ignore_errors=True)
        raise
    _prune(root, tree)
    return tree


def _unpack_into(directory: Path, unpack: Callable[[Path], None]) -> Path:
    unpack(directory)
    return directory
