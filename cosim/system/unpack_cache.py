"""Unpack an archive (SSP, FMU) once per user instead of once per process.

:func:`unpacked` keeps each archive's unpacked tree in a per-user cache directory, named by
:func:`fingerprint` (the archive file's identity and its zip directory, no member read: a rebuilt,
replaced or damaged copy gets a tree of its own), and reuses it while its files are the ones it
wrote:

* the archive is checked before anything is written (:class:`cosim.system.archives.Archive`) and
  unpacked by :meth:`~cosim.system.archives.Archive.extract`, whose failed write is one line naming
  the path (a full disk says "the disk is full");
* whatever reads or changes the cache does it under one exclusive ``flock`` of ``.lock`` in the
  cache directory, so no process sees half a tree: a tree is complete once its stamp (written
  last) exists, and a tree a killed process left without one is unpacked again;
* the stamp records every file's inode, size, modification and status-change times (ns); any
  write, ``chmod`` or ``utime`` of a file sets its status-change time to the current time, which no
  process can set back, so a tree whose files differ (a same-size edit of a bundled ``.py``, a
  rewired SSD, a deleted file) is stale and the archive is unpacked afresh;
* a process that uses a tree holds a shared ``flock`` on its stamp while it lives (its forked
  children inherit it); a tree is removed (stale, or, when a new tree is made, unused for
  :data:`MAX_AGE_DAYS` days or beyond the :data:`MAX_TREES` most recently used) only if an exclusive
  ``flock`` on its stamp is granted without waiting; a stale tree still in use elsewhere stays, and
  the fresh one goes beside it.

The cache directory is ``$HSVL1_UNPACK_CACHE`` if set, else ``hsvl1-cosim/unpacked`` in the user's
cache directory (``platformdirs.user_cache_dir``: ``$XDG_CACHE_HOME``, default ``~/.cache``, on
Linux). ``HSVL1_UNPACK_CACHE=off`` (or a directory that cannot be created or written) unpacks into a
temporary directory of the process (``fallback``), removed at exit.

What it buys, measured (``benchmarks/infra_ab.py``, ``unpack-cache``; docs/benchmarks.md): the
whole process ``cosim/run.py --scenarios I --controllers augmented --t-end 5 --no-plots`` against
``fmpy.extract`` of the SSP and of every FMU into a temporary directory of the process, the archive
checks still made first. Every process that opens the system saves it, a campaign's workers
included; the rules above are what a cache shared by processes must have, and without them the
simpler way is the temporary directory of ``HSVL1_UNPACK_CACHE=off``.
"""

from __future__ import annotations

import fcntl
import hashlib
import json
import os
import shutil
import time
from collections.abc import Callable
from pathlib import Path

import platformdirs

from cosim.system.archives import Archive, write_error

#: Environment variable naming the cache directory (``off``: no cache).
ENV = "HSVL1_UNPACK_CACHE"
#: Written into a complete tree, last: the signature of every file.
STAMP = ".hsvl1-unpacked.json"
#: Trees unused for longer are removed.
MAX_AGE_DAYS = 3
#: At most this many trees are kept (the most recently used).
MAX_TREES = 48
#: The shared locks this process holds on the trees it uses, by tree (kept open until exit).
_HELD: dict[Path, int] = {}


def cache_root() -> Path | None:
    """The cache directory, or ``None`` when caching is off."""
    value = os.environ.get(ENV)
    if value is not None:
        return None if value.strip().lower() in ("", "off", "0", "no", "false") else Path(value)
    return Path(platformdirs.user_cache_dir("hsvl1-cosim", appauthor=False)) / "unpacked"


def fingerprint(archive: Archive) -> str:
    """Hex digest of an open archive file: its identity and its central directory."""
    if archive.path is None:
        raise ValueError(f"{archive.where}: not an archive file of its own")
    st = archive.stat
    h = hashlib.sha256(repr((str(archive.path.resolve()), st.st_dev, st.st_ino, st.st_size,
                             st.st_mtime_ns)).encode())
    for m in archive.members:
        h.update(repr((m.name, m.crc, m.size, m.compressed, m.date_time)).encode())
    return h.hexdigest()


def _signatures(tree: Path, archive: Archive) -> list[list[object]]:
    """Name, inode, size, modification and status-change times (ns) of every file of ``tree``."""
    rows: list[list[object]] = []
    for m in archive.files:
        st = os.lstat(tree.joinpath(*m.parts))
        rows.append([m.name, st.st_ino, st.st_size, st.st_mtime_ns, st.st_ctime_ns])
    return rows


def verified(tree: Path, archive: Archive) -> bool:
    """Whether ``tree`` is complete and its files are the ones unpacked from ``archive``."""
    try:
        return bool(json.loads((tree / STAMP).read_text()) == _signatures(tree, archive))
    except (OSError, ValueError):
        return False


def _lock(root: Path) -> int | None:
    """Take the cache's exclusive lock (``.lock`` in ``root``, made with ``root``); its file
    descriptor, or ``None`` if the directory cannot be made or written."""
    try:
        root.mkdir(parents=True, exist_ok=True)
        fd = os.open(root / ".lock", os.O_RDWR | os.O_CREAT | os.O_CLOEXEC, 0o666)
    except OSError:
        return None
    fcntl.flock(fd, fcntl.LOCK_EX)
    return fd


def _unlock(fd: int) -> None:
    """Release the cache's lock (``LOCK_UN`` first: a child forked meanwhile shares the open
    file, and closing it alone would not release the lock)."""
    fcntl.flock(fd, fcntl.LOCK_UN)
    os.close(fd)


def _hold(tree: Path) -> None:
    """Take (once per process) a shared ``flock`` on ``tree``'s stamp: no other process removes
    the tree while this one and its children live. Never waits: removers lock exclusively only
    without waiting, under the cache's lock, which the caller holds."""
    if tree not in _HELD:
        fd = os.open(tree / STAMP, os.O_RDONLY | os.O_CLOEXEC)
        fcntl.flock(fd, fcntl.LOCK_SH)
        _HELD[tree] = fd


def _release(tree: Path) -> None:
    """Drop this process's shared lock on ``tree`` (:func:`_hold`)."""
    fd = _HELD.pop(tree, None)
    if fd is not None:
        os.close(fd)


def _remove(tree: Path) -> bool:
    """Remove ``tree`` unless a process holds it (:func:`_hold`); a tree without a stamp (left
    by a killed process) is nobody's. ``False`` if in use."""
    try:
        fd = os.open(tree / STAMP, os.O_RDONLY | os.O_CLOEXEC)
    except FileNotFoundError:
        fd = -1
    except OSError:
        return False
    try:
        if fd >= 0:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        return False
    finally:
        if fd >= 0:
            os.close(fd)
    shutil.rmtree(tree, ignore_errors=True)
    return True


def _prune(root: Path, keep: Path) -> None:
    """Remove the trees of ``root`` unused for :data:`MAX_AGE_DAYS` days and all but the
    :data:`MAX_TREES` most recently used (``keep`` and the trees this process holds stay)."""
    limit = time.time() - MAX_AGE_DAYS * 86400.0
    used = []
    for tree in root.iterdir():
        if tree == keep or tree in _HELD or tree.name.startswith("."):
            continue
        try:
            used.append(((tree / STAMP).stat().st_mtime, tree))
        except FileNotFoundError:
            used.append((0.0, tree))  # half made by a killed process
        except OSError:
            continue  # not a tree
    used.sort(reverse=True)
    for rank, (mtime, tree) in enumerate(used, start=2):  # ``keep`` is the first
        if mtime < limit or rank > MAX_TREES:
            _remove(tree)


def _unpack(arc: Archive, tree: Path) -> None:
    """Unpack ``arc`` into the new directory ``tree``, then write its stamp once the file
    system's clock is past every file's status-change time (so that an edit, even in the first
    instant, changes a time); nothing is left of ``tree`` if that fails."""
    try:
        tree.mkdir()
        arc.extract(tree)
        stamp, rows = tree / STAMP, _signatures(tree, arc)
        newest = max((int(str(r[-1])) for r in rows), default=0)
        try:  # until the clock has moved past the files: an edit gets a later time (a tick)
            while not stamp.exists() or stamp.stat().st_ctime_ns <= newest:
                stamp.write_text(json.dumps(rows))
        except OSError as exc:
            raise write_error(exc, arc.where, stamp) from None
    except BaseException:
        shutil.rmtree(tree, ignore_errors=True)
        raise


def _from_cache(root: Path, arc: Archive, prefix: str) -> Path:
    """The verified tree of ``arc`` in ``root``, unpacked first if needed (under the lock)."""
    tree = root / f"{prefix}{fingerprint(arc)[:32]}"
    if verified(tree, arc):
        _hold(tree)
        os.utime(tree / STAMP)  # its last use, for :func:`_prune`
        return tree
    _release(tree)
    if (tree.exists() or tree.is_symlink()) and not _remove(tree):
        tree = tree.with_name(f"{tree.name}-{os.getpid()}")  # stale, in use elsewhere
        _remove(tree)
    _unpack(arc, tree)
    _hold(tree)
    _prune(root, tree)
    return tree


def unpacked(archive: Path, prefix: str, fallback: Callable[[], Path],
             label: str | None = None, check: Callable[[Archive], None] | None = None) -> Path:
    """The directory holding ``archive`` unpacked, from the cache.

    Parameters
    ----------
    archive : Path
        The zip archive.
    prefix : str
        Start of the tree's name (the archive's stem and a dash).
    fallback : callable
        Returns a fresh temporary directory of this process; used when caching is off or the
        cache directory cannot be written.
    label : str, optional
        How messages name the archive (default: its path).
    check : callable, optional
        Further checks of the open archive before anything is written (e.g.
        :meth:`cosim.system.archives.Archive.check_nested`).

    Returns
    -------
    Path

    Raises
    ------
    cosim.system.archives.InputError
        Not a regular file, beyond a limit (nothing written), or unpacking failed to write
        (:class:`cosim.system.archives.UnpackWriteError`, a full disk named as such).
    FileNotFoundError, zipfile.BadZipFile, EOFError, zlib.error, OSError
        The archive is missing or damaged.
    """
    with Archive(archive, label) as arc:
        if check is not None:
            check(arc)
        root = cache_root()
        lock = None if root is None else _lock(root)
        if root is None or lock is None:
            target = fallback()
            arc.extract(target)
            return target
        try:
            return _from_cache(root, arc, prefix)
        finally:
            _unlock(lock)
