"""Unpack an archive (SSP, FMU) once per user instead of once per process.

Every ``cosim/run.py`` process used to unpack the SSP and its FMUs (about 460 files) into
temporary directories and remove them at exit. :func:`unpacked` keeps each archive's unpacked tree
in a per-user cache directory, named by a fingerprint of the archive's contents, and reuses it
only while its content still matches the archive:

* the archive is checked before anything is written (a regular file, within the limits of
  :mod:`cosim.system.archives`) and unpacked by :meth:`cosim.system.archives.Archive.extract`,
  which writes no member beyond its declared size; a refused archive leaves nothing in the
  cache;
* the fingerprint is the SHA-256 of the archive file's identity (resolved path, device, inode,
  size, modification time in ns) and of every member's name, CRC-32, sizes and date (the zip's
  central directory; no member is read), so a rebuilt or replaced archive gets a new tree, and a
  damaged copy is unpacked (and reported damaged) instead of being served from a good one;
* a tree is unpacked into a temporary sibling and renamed into place when complete, so a
  concurrent or interrupted process never sees half a tree (two processes unpacking the same
  archive at once both succeed; one of the two trees is kept);
* before a tree is reused, every member is checked against the archive (:func:`verified`): the
  stamp written at unpack records each member's CRC-32 (from the zip directory, which the
  extraction checked) and the file's inode, size, modification and status-change times (ns); a
  file whose times are unchanged and older than the stamp is the file that was written (any write,
  ``chmod`` or ``utime`` sets its status-change time to the current time, which no process can
  set back), any other file is read and its CRC-32 compared. A same-size edit of a cached file
  (a constant in a bundled ``.py``, a rewired SSD) therefore makes the tree stale and the archive
  is unpacked afresh;
* writing the tree fails with a one-line report naming the path (a full disk says "the disk is
  full"), not as a damaged archive;
* when a new tree is made, trees not used for :data:`MAX_AGE_DAYS` days, and all but the
  :data:`MAX_TREES` most recently used, are removed (a rebuild leaves its predecessors behind),
  and so are unpacking directories (``.unpacking-<pid>-*``) whose process is gone or that are
  older than a day;
* a tree in use is never removed: a process that uses a tree holds a shared ``flock`` on its
  stamp for as long as it lives (its forked children inherit it), and a tree is removed (pruned,
  or replaced when stale) only under an exclusive ``flock`` taken without waiting, by renaming it
  aside first; a process that finds the stamp renamed away after its lock was granted unpacks
  afresh. (Without this, a batch that made many new trees, e.g. a test suite building SSP
  variants, removed the tree another process was reading: ``contains no SystemStructure.ssd``.)

The cache directory is ``$HSVL1_UNPACK_CACHE`` if set, else ``hsvl1-cosim/unpacked`` in the user's
cache directory (``platformdirs.user_cache_dir``: ``$XDG_CACHE_HOME``, default ``~/.cache``, on
Linux). ``HSVL1_UNPACK_CACHE=off`` (or a directory that cannot
be created or written) gives the old behaviour: a temporary directory removed at exit.

What it buys, measured (``benchmarks/infra_ab.py``, ``unpack-cache``): the whole process
``cosim/run.py --scenarios I --controllers augmented --t-end 5 --no-plots`` took 0.60 s with the
warm cache against 0.66 s with ``fmpy.extract`` of the SSP and of every FMU into a temporary
directory of the process, the archive checks still made first (wall, median of 11 interleaved
pairs, ratio 0.91; CPU 0.58 s against 0.65 s, ratio 0.89; the same ratios, 0.90, on the machine
under heavy load, 4.11 s against 4.58 s). Every process that opens the system saves this, the
workers of a campaign included. Nothing simpler buys the same: every rule above is
behaviour a shared cache must have (``tests/cosim/test_unpack_cache.py``: a same-size edit found,
no half tree seen, no tree removed while in use, a full disk named as such), and without them
the simpler way is the temporary directory of ``HSVL1_UNPACK_CACHE=off``.
"""

from __future__ import annotations

import errno
import fcntl
import hashlib
import json
import os
import re
import shutil
import stat
import tempfile
import time
import zlib
from collections.abc import Callable
from pathlib import Path

import platformdirs

from cosim.common.scratch import pid_alive
from cosim.system.archives import CHUNK, Archive, write_error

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


def _crc32(path: Path) -> int:
    """CRC-32 of a file's content."""
    crc = 0
    with open(path, "rb", buffering=0) as f:
        while chunk := f.read(CHUNK):
            crc = zlib.crc32(chunk, crc)
    return crc


def _signature(st: os.stat_result) -> list[int]:
    """What a write, ``chmod`` or ``utime`` of a file changes: inode, size, modification and
    status-change times (ns)."""
    return [st.st_ino, st.st_size, st.st_mtime_ns, st.st_ctime_ns]


def _write_stamp(tree: Path, archive: Archive) -> None:
    """Record every member of the just unpacked ``tree``: name, size, CRC-32 and the file's
    :func:`_signature`, and the stamp's own creation times (the "seal"), taken after the last
    member was written: a file whose recorded times are not older than the seal may have been
    changed in the same clock tick, and is checked by its content (:func:`verified`)."""
    rows = []
    for m in archive.files:
        rows.append([m.name, m.size, m.crc, *_signature(os.lstat(tree.joinpath(*m.parts)))])
    fd = os.open(tree / STAMP, os.O_WRONLY | os.O_CREAT | os.O_EXCL | os.O_CLOEXEC, 0o644)
    with os.fdopen(fd, "w") as f:
        sealed = os.fstat(fd)
        json.dump({"format": 2, "seal": [sealed.st_mtime_ns, sealed.st_ctime_ns],
                   "members": rows}, f)


def verified(tree: Path, archive: Archive) -> bool:
    """Whether ``tree`` holds exactly what ``archive`` unpacks to: its stamp lists the archive's
    members with their sizes and CRC-32s, and every file is unchanged since it was written
    (:func:`_signature`, older than the seal) or has that CRC-32."""
    try:
        path = tree / STAMP
        files = archive.files
        if os.lstat(path).st_size > 4096 + sum(6 * len(m.name) + 256 for m in files):
            return False  # not a stamp this module wrote for this archive
        stamp = json.loads(path.read_text())
        seal_m, seal_c = stamp["seal"]
        rows = stamp["members"]
        if [r[:3] for r in rows] != [[m.name, m.size, m.crc] for m in files]:
            return False
        for m, row in zip(files, rows, strict=True):
            file = tree.joinpath(*m.parts)
            st = os.lstat(file)
            if not stat.S_ISREG(st.st_mode) or st.st_size != m.size:
                return False
            sig = row[3:]
            if _signature(st) == sig and sig[2] < seal_m and sig[3] < seal_c:
                continue
            if _crc32(file) != m.crc:
                return False
        return True
    except (OSError, ValueError, TypeError, KeyError):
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


#: The shared locks this process holds on the trees it uses, by tree (kept open until exit).
_HELD: dict[Path, int] = {}


def _hold(tree: Path) -> bool:
    """Take (once per process) a shared ``flock`` on ``tree``'s stamp, which keeps the tree from
    being removed while this process and its children live; ``False`` if the tree has no stamp or
    was renamed away (removed) before the lock was granted."""
    if tree in _HELD:
        return True
    try:
        fd = os.open(tree / STAMP, os.O_RDONLY | os.O_CLOEXEC)
    except OSError:
        return False
    try:
        fcntl.flock(fd, fcntl.LOCK_SH)  # waits only while a remover renames the tree aside
        if os.stat(tree / STAMP).st_ino != os.fstat(fd).st_ino:
            raise FileNotFoundError(tree)
    except OSError:
        os.close(fd)
        return False
    _HELD[tree] = fd
    return True


def _release(tree: Path) -> None:
    """Drop this process's shared lock on ``tree`` (:func:`_hold`)."""
    fd = _HELD.pop(tree, None)
    if fd is not None:
        os.close(fd)


def _evict(tree: Path) -> bool:
    """Remove ``tree`` unless a process uses it (holds its shared lock, :func:`_hold`): rename
    it aside under an exclusive lock taken without waiting, then delete it. ``False`` if in use.
    A tree without a stamp (half made by hand, or damaged) is removed as it is."""
    aside = tree.with_name(f"{_work_prefix()}removing-{tree.name}")
    try:
        fd = os.open(tree / STAMP, os.O_RDONLY | os.O_CLOEXEC)
    except FileNotFoundError:
        fd = None
    except OSError:
        return False
    try:
        if fd is not None:
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                return False
        try:
            os.rename(tree, aside)
        except OSError:
            return False
    finally:
        if fd is not None:
            os.close(fd)
    shutil.rmtree(aside, ignore_errors=True)
    return True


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
        if (mtime < limit or rank >= MAX_TREES) and tree not in _HELD:
            _evict(tree)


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
        Returns a fresh temporary directory of this process; used when caching is off, the
        cache directory cannot be written or the archive's directory cannot be read.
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
        if root is None:
            return _unpack_into(fallback(), arc)
        try:
            root.mkdir(parents=True, exist_ok=True)
            tree = root / f"{prefix}{fingerprint(arc)[:32]}"
            if _hold(tree):
                if verified(tree, arc):
                    os.utime(tree / STAMP)
                    return tree
                _release(tree)  # stale: replaced below
            work = Path(tempfile.mkdtemp(prefix=_work_prefix(), dir=root))
        except OSError:
            return _unpack_into(fallback(), arc)
        try:
            arc.extract(work)
            _stamp(work, arc)
            tree = _install(work, tree, arc)
        except BaseException:
            shutil.rmtree(work, ignore_errors=True)
            raise
        if not _hold(tree):  # removed by another process in the instant since it was installed
            return _unpack_into(fallback(), arc)
    _prune(root, tree)
    return tree


def _stamp(work: Path, arc: Archive) -> None:
    try:
        _write_stamp(work, arc)
    except OSError as exc:
        raise write_error(exc, arc.where, work / STAMP) from None


def _install(work: Path, tree: Path, arc: Archive) -> Path:
    """Rename the complete ``work`` to ``tree``, unless another process installed a verified
    ``tree`` meanwhile (then ``work`` goes); a stale ``tree`` is replaced, or, while another
    process still uses it, kept and ``work`` installed beside it. Returns the installed tree."""
    if tree.exists():  # a stale tree, or one another process just finished
        if verified(tree, arc):
            shutil.rmtree(work, ignore_errors=True)
            return tree
        if not _evict(tree):  # stale but in use by another process: ours goes beside it
            tree = tree.with_name(f"{tree.name}-{os.getpid()}")
    try:
        os.rename(work, tree)
    except OSError as exc:
        if not verified(tree, arc):
            if exc.errno in (errno.ENOSPC, errno.EDQUOT):
                raise write_error(exc, arc.where, tree) from None
            raise
        shutil.rmtree(work, ignore_errors=True)
    return tree


def _unpack_into(directory: Path, arc: Archive) -> Path:
    arc.extract(directory)
    return directory
