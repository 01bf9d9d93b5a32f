"""The output model of the master: a batch replaces the files it owns in ``--out`` all at once.

A *batch* is one invocation of ``cosim/run.py``. It never writes into ``OUT`` itself:

1. :meth:`BatchOutput.open` checks ``OUT`` (:func:`check_out`: a directory or absent, not a file,
   not an ancestor of the working directory or the repository, and a directory a batch may replace:
   see "Ownership" below), takes the lock ``.<name>.lock`` beside ``OUT`` (``filelock``'s
   ``flock`` lock plus the holder's pid, :meth:`BatchOutput._lock`; a second batch into the same
   ``OUT`` is refused, the lock of a dead process is taken over because the kernel drops its
   ``flock``) and creates the staging directory ``.<name>.staging-<pid>`` beside ``OUT``, on the
   same file system.
2. The batch writes everything into :attr:`BatchOutput.staging`.
3. :meth:`BatchOutput.carry_over` hard-links (or copies) into the staging directory every entry of
   the old ``OUT`` the batch does *not* own: a matrix batch owns :data:`MATRIX_OWNED`, a
   Monte-Carlo campaign :data:`CAMPAIGN_OWNED`; files of other commands (``performance.md``,
   ``design.md`` of ``hsvl1-cosim report``) and of the other kind of batch are kept.
4. :meth:`BatchOutput.commit` swaps the staging directory and ``OUT`` in one ``renameat2``
   ``RENAME_EXCHANGE`` call (fallback where the kernel or file system lacks it: two renames) and
   removes the old content. A batch that is abandoned (:meth:`BatchOutput.discard`, e.g. no run
   finished) leaves ``OUT`` untouched.

So after any ending, ``OUT`` holds exactly one batch's files (plus the kept files of other
commands), never a mixture. Every commit writes the marker :data:`MARKER` (``.hsvl1-batch.json``,
the constant text :data:`MARKER_TEXT`, the same on every run) into ``OUT``.

Ownership: a batch replaces only what it owns. :func:`check_out` accepts ``OUT`` when it does not
exist, is empty, or holds :data:`MARKER` (a batch of this project wrote it); any other directory
(a user's folder, the package's own ``cosim/``, ``.``) is refused with :class:`OutputError` before
anything is written. In an owned directory every entry the batch does not own is kept (carried
over), including files of the user; inside the entries it owns (``figures/``, ``timeseries/``,
``montecarlo/``, ``envelope/``) only files of the kinds a batch writes (:data:`OWNED_CONTENT`) may
be present, anything else there is refused too: nothing is ever deleted that a batch did not
write. A staging directory left by a killed process (``SIGKILL``) is removed by
the next batch that takes the lock.

A mount point (a container volume) cannot be renamed: then the lock (``.hsvl1-batch.lock``) and the
staging directory (``.hsvl1-staging-<pid>``) are inside ``OUT`` and :meth:`BatchOutput.commit` swaps
each owned entry on its own (every swap atomic, the set of them not).

Why not ``os.replace``: it cannot replace a non-empty directory, so the standard way is two
renames (``OUT`` aside, the staging directory into place), between which ``OUT`` does not exist:
a reader at that instant (a viewer, another tool, the next batch's check) finds no output, and a
crash there leaves the previous batch under another name. ``renameat2(RENAME_EXCHANGE)`` (Linux
3.15 and later; the standard library has no binding, hence :func:`_exchange` through
:mod:`ctypes`) swaps the two directories in one step: ``OUT`` exists at every instant and holds
one whole batch. What it buys is that behaviour, not speed (``benchmarks/infra_ab.py``,
``exchange``: ``cosim/run.py --scenarios I --controllers augmented --t-end 5 --no-plots``
0.55 s against 0.56 s with two renames, wall, median of 11 interleaved pairs, ratio 0.98; CPU
ratio 0.97; under heavy load 1.25 s against 1.18 s: the same); ``tests/cosim/test_output_model.py``
(``test_commit_swaps_out_in_one_step_where_the_kernel_can``) fails if the commit ever renames
``OUT`` away where the kernel can exchange. The mount-point mode is behaviour as well: renaming a
mount point fails (``EBUSY``), so without it a batch into a container volume could not commit
(``test_mount_point_out_is_committed_entry_by_entry``).
"""

from __future__ import annotations

import ctypes
import errno
import importlib.resources
import json
import logging
import os
import re
import shutil
import tempfile
from collections.abc import Iterable
from contextlib import suppress
from pathlib import Path

from filelock import FileLock, Timeout

from cosim.common.files import atomic_write
from cosim.common.scratch import pid_alive
from cosim.common.signals import STOP
from unitdecl.checkout import CheckoutNotFound, checkout_root

log = logging.getLogger("cosim.batch.output_dir")

#: Entries of ``OUT`` a scenario-matrix batch owns (replaced as a whole; docs/spec.md, section 6).
MATRIX_OWNED: frozenset[str] = frozenset(
    {"metrics.csv", "metrics.md", "run_metadata.json", "README.md", "timeseries", "figures"})
#: Entries of ``OUT`` a Monte-Carlo campaign owns (``README.md`` is re-rendered from the kept
#: matrix files when they are present, so that its campaign section matches).
CAMPAIGN_OWNED: frozenset[str] = frozenset({"montecarlo"})

#: The marker file a batch writes into ``OUT``: a directory holding it was written by a batch of
#: this project and may be replaced by the next one (module docstring, "Ownership").
MARKER = ".hsvl1-batch.json"
#: Its content: constant (no time, no pid), so that a committed ``results/`` stays byte-stable
#: across ``make run``; the volatile facts of a batch are in ``run_metadata.json``.
MARKER_TEXT = json.dumps({
    "written_by": "hypersonic-l1-cosim (cosim/run.py)",
    "format": 1,
    "about": "This directory is the output of a batch; the next batch into it replaces the "
             "entries it owns and keeps every other file (cosim/README.md, 'Output directory').",
}, indent=2) + "\n"
#: What may be inside an owned directory entry (matched against each file's name; no
#: subdirectories): a batch refuses to replace one that holds anything else.
OWNED_CONTENT: dict[str, tuple[str, ...]] = {
    "figures": ("*.png", "*.svg"),
    "timeseries": ("*.csv", "*.mat", "*.parquet"),
    "montecarlo": ("*.csv", "*.md", "*.json", "*.png", "*.svg", "*.parquet"),
    "envelope": ("*.csv", "*.md", "*.json", "*.png", "*.svg", "*.parquet"),
}
#: Temporary file of an interrupted :func:`cosim.common.files.atomic_write` (dropped, not kept).
_WRITER_TMP = re.compile(r"^\..+\.[A-Za-z0-9_]{8}\.tmp$")
#: Names a batch itself puts into a mount-point ``OUT`` (lock and staging; module docstring).
_INPLACE_LOCK = ".hsvl1-batch.lock"
_INPLACE_STAGING = ".hsvl1-staging-"

_RENAME_EXCHANGE = 2
_AT_FDCWD = -100


class OutputError(Exception):
    """``--out`` cannot be used (a file, not writable, locked by another batch, ...)."""


class OutputBusy(OutputError):
    """Another live batch holds the lock of the same ``--out``."""


def _exchange(a: Path, b: Path) -> bool:
    """Atomically swap the paths ``a`` and ``b`` (both exist); False if the system cannot."""
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        fn = libc.renameat2
    except (OSError, AttributeError):
        return False
    fn.argtypes = [ctypes.c_int, ctypes.c_char_p, ctypes.c_int, ctypes.c_char_p, ctypes.c_uint]
    if fn(_AT_FDCWD, os.fsencode(a), _AT_FDCWD, os.fsencode(b), _RENAME_EXCHANGE) == 0:
        return True
    err = ctypes.get_errno()
    if err in (errno.ENOSYS, errno.EINVAL, errno.ENOTSUP, errno.EOPNOTSUPP):
        return False
    raise OSError(err, os.strerror(err), str(b))


def _link_tree(src: Path, dst: Path) -> None:
    """Recreate ``src`` at ``dst``: directories made, files hard-linked (copied if that fails)."""
    if src.is_symlink():
        os.symlink(os.readlink(src), dst)
    elif src.is_dir():
        dst.mkdir()
        shutil.copystat(src, dst)
        for child in src.iterdir():
            _link_tree(child, dst / child.name)
    else:
        try:
            os.link(src, dst)
        except OSError:
            shutil.copy2(src, dst)


def _describe(exc: OSError) -> str:
    return exc.strerror or type(exc).__name__


def _names(paths: Iterable[str], most: int = 3) -> str:
    names = sorted(paths)
    more = f", ... ({len(names)} entries)" if len(names) > most else ""
    return ", ".join(names[:most]) + more


def _is_marker(path: Path) -> bool:
    """Whether ``path`` is a marker a batch of this project wrote (any format version)."""
    if path.is_symlink() or not path.is_file():
        return False
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return False
    return isinstance(doc, dict) and doc.get("written_by") == json.loads(MARKER_TEXT)["written_by"]


def _lock_holder(lock_path: Path) -> str | None:
    """The pid written in a lock file (``""`` while its holder has not written it yet), or None
    when there is no lock file."""
    try:
        with open(lock_path, "rb") as f:
            return f.read(64).decode("ascii", "replace").strip()
    except FileNotFoundError:
        return None


def _ours(name: str) -> bool:
    """Lock and staging of a batch into a mount point: not content of ``OUT``."""
    return name == _INPLACE_LOCK or name.startswith(_INPLACE_STAGING)


def _foreign_in_owned(entry: Path, name: str) -> str | None:
    """What in the owned entry ``name`` of ``OUT`` a batch did not write (None: nothing)."""
    if entry.is_symlink() or not entry.exists():
        return None  # a link is replaced, never followed
    patterns = OWNED_CONTENT.get(name)
    if patterns is None:
        return None if entry.is_file() else f"{name} is a directory, not a file a batch writes"
    if not entry.is_dir():
        return f"{name} is a file, not the directory a batch writes"
    for child in sorted(entry.iterdir()):
        if _WRITER_TMP.match(child.name):
            continue
        if child.is_symlink() or not child.is_file() \
                or not any(child.match(p) for p in patterns):
            return (f"{name}/{child.name} is not a file a batch writes (a batch replaces "
                    f"{name}/ as a whole)")
    return None


def ownership(target: Path, owned: Iterable[str] = ()) -> str | None:
    """Why a batch owning ``owned`` must not replace the directory ``target`` (None: it may).

    ``target`` may be used when it does not exist, is empty, or holds :data:`MARKER`; in the
    last case the entries in ``owned`` must hold only what a batch writes (:data:`OWNED_CONTENT`).
    """
    if not target.is_dir():
        return None
    entries = [p for p in target.iterdir() if not _ours(p.name)]
    if not entries:
        return None
    marker = target / MARKER
    if not (marker.exists() or marker.is_symlink()):
        return (f"not a directory a batch wrote (no {MARKER}; it holds "
                f"{_names(p.name for p in entries)}); a batch replaces only its own output: "
                "give a new or empty directory")
    if not _is_marker(marker):
        return f"its {MARKER} is not the marker of a batch of this project; give another directory"
    for name in sorted(owned):
        why = _foreign_in_owned(target / name, name)
        if why:
            return f"{why}; move it out of the directory or give another one"
    return None


def _never_out() -> list[Path]:
    """The folder holding the ``cosim`` package and the checkout, if there is one
    (:func:`unitdecl.checkout.checkout_root`): never a ``--out``."""
    package = Path(str(importlib.resources.files("cosim"))).resolve().parent
    try:
        return [package, checkout_root()]
    except CheckoutNotFound:
        return [package]


def _probe_writable(given: str, d: Path) -> None:
    """Create and remove a directory in ``d`` (catches read-only file systems and permissions)."""
    try:  # a stop signal only records itself (cosim.common.signals): the probe goes in any case
        tmp = tempfile.mkdtemp(prefix=".hsvl1-probe-", dir=d)
    except OSError as exc:
        raise OutputError(f"--out {given}: cannot write in {d} ({_describe(exc)})") from None
    shutil.rmtree(tmp, ignore_errors=True)
    STOP.raise_if_set()


def check_out(out: str | os.PathLike[str], owned: Iterable[str] = (),
              protect: Iterable[str | os.PathLike[str]] = ()) -> Path:
    """The check of ``--out``, made before anything is written (module docstring).

    ``out`` must be a directory or absent (not a file, not below a file), must not be or contain
    the working directory, the directory holding this package, the checkout or any of
    ``protect``, must be one a batch owning ``owned`` may replace (:func:`ownership`) and must be
    writable, as must the directory that holds it (the lock and the staging directory go there).
    Nothing is created.

    Returns
    -------
    Path
        The resolved target.

    Raises
    ------
    OutputError
        One line naming ``out`` and what is wrong.
    """
    given = str(out)
    t = Path(os.path.realpath(os.path.abspath(out)))
    if t.exists() and not t.is_dir():
        raise OutputError(f"--out {given}: is a file, not a directory")
    for p in (*(Path(os.path.realpath(x)) for x in protect), Path(os.path.realpath(os.getcwd())),
              *_never_out()):
        if p == t or t in p.parents:
            raise OutputError(f"--out {given}: contains {p}, which a batch must not replace; "
                              "give a directory of its own")
    try:
        why = ownership(t, owned)
    except OSError as exc:  # a directory that cannot be listed
        raise OutputError(f"--out {given}: cannot read {exc.filename or t} "
                          f"({_describe(exc)})") from None
    if why:
        raise OutputError(f"--out {given}: {why}")
    probe = t if t.is_dir() else t.parent
    while not probe.exists():
        probe = probe.parent
    if not probe.is_dir():
        raise OutputError(f"--out {given}: {probe} is a file, not a directory")
    for d in dict.fromkeys((probe, t.parent if probe == t else probe)):
        _probe_writable(given, d)
    return t


class BatchOutput:
    """Staging directory, lock and atomic replacement of one batch's output (module docstring).

    Parameters
    ----------
    out : path-like
        The ``--out`` directory as given.
    owned : iterable of str
        Names of the top-level entries of ``out`` this batch replaces.
    protect : iterable of path-like
        Directories ``out`` must not be or contain (default: the working directory).

    Use as a context manager: ``__exit__`` discards the staging directory unless
    :meth:`commit` ran, and releases the lock.
    """

    def __init__(self, out: str | os.PathLike[str], owned: Iterable[str],
                 protect: Iterable[str | os.PathLike[str]] = ()) -> None:
        self.given = str(out)
        self.target = Path(os.path.realpath(os.path.abspath(out)))
        self.owned = frozenset(owned)
        self.protect = [Path(os.path.realpath(p)) for p in (*protect, os.getcwd())]
        name = self.target.name or "out"
        #: ``out`` is a mount point (a container volume, say): it cannot be renamed, so the
        #: lock and the staging directory go inside it and :meth:`commit` swaps entry by entry.
        self.inplace = os.path.ismount(self.target)
        home = self.target if self.inplace else self.target.parent
        self.lock_path = home / (_INPLACE_LOCK if self.inplace else f".{name}.lock")
        self._staging_prefix = _INPLACE_STAGING if self.inplace else f".{name}.staging-"
        self._home = home
        self.staging = home / f"{self._staging_prefix}{os.getpid()}"
        self._filelock: FileLock | None = None
        self.committed = False

    # -- opening ------------------------------------------------------------------------------

    def _fail(self, why: str) -> OutputError:
        return OutputError(f"--out {self.given}: {why}")

    def _lock(self) -> None:
        """Take the lock of ``out`` without waiting, or refuse naming its holder.

        The lock is :class:`filelock.FileLock` (on Linux an ``flock`` of :attr:`lock_path`, which
        the kernel drops when its holder dies: the lock file of a killed batch is simply taken
        over). filelock names the holder only of its soft (marker-file) locks, so the pid is kept
        beside it: written into the file on every acquisition (its ``on_acquired`` hook,
        :meth:`_write_pid`) and read back for the refusal. The soft fallback is off (filelock
        allows none with ``on_acquired``): a file system without ``flock`` is refused, as before
        filelock. :meth:`close` removes the file while still holding it, so a batch that
        opened it just before sees it unlinked and tries again (up to 20 times).

        Raises
        ------
        OutputBusy
            Another live batch holds the lock.
        OutputError
            The lock file cannot be created or locked.
        """
        # no ``mode``: the file gets 0666 less the umask, like every file a batch writes
        lock = FileLock(self.lock_path, thread_local=False, blocking=False,
                        fallback_to_soft=False, on_acquired=self._write_pid)
        for _attempt in range(20):
            try:
                lock.acquire()
            except Timeout:
                holder = _lock_holder(self.lock_path)
                if holder is None:  # released and removed in the meantime: lock the next one
                    continue
                raise OutputBusy(f"--out {self.given}: another batch is writing it (pid "
                                 f"{holder or 'unknown'}, lock {self.lock_path}); wait until it "
                                 "ends") from None
            except OSError as exc:  # opening the file (it names it) or the flock call
                what = (f"cannot write in {self.lock_path.parent}" if exc.filename
                        else f"cannot lock {self.lock_path}")
                raise self._fail(f"{what}: {_describe(exc)}") from None
            self._filelock = lock
            return
        raise self._fail(f"cannot lock {self.lock_path}: it keeps being replaced")

    @staticmethod
    def _write_pid(fd: int) -> None:
        """``on_acquired`` of the lock: replace the previous holder's pid by ours."""
        old = os.pread(fd, 64, 0).decode("ascii", "replace").strip()
        if old and old != str(os.getpid()):
            log.info("took over the lock of pid %s (%s)", old,
                     "alive" if old.isdigit() and pid_alive(int(old)) else "dead")
        os.ftruncate(fd, 0)
        os.pwrite(fd, f"{os.getpid()}\n".encode(), 0)

    def open(self) -> BatchOutput:
        """Check ``out``, take the lock, create an empty staging directory.

        Raises
        ------
        OutputError
            ``out`` is a file, a protected directory, a directory the batch does not own
            (:func:`check_out`), not writable, or (:class:`OutputBusy`) locked by another live
            batch.
        """
        check_out(self.given, self.owned, self.protect)
        try:
            self.target.parent.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise self._fail(f"cannot create {self.target.parent}: {_describe(exc)}") from None
        self._lock()
        try:
            for p in self._home.glob(f"{self._staging_prefix}*"):
                shutil.rmtree(p, ignore_errors=True)  # we hold the lock: nobody else stages now
            self.staging.mkdir()
        except OSError as exc:
            self.close()
            raise self._fail(f"cannot create {self.staging}: {_describe(exc)}") from None
        return self

    def __enter__(self) -> BatchOutput:
        """:meth:`open`, then a look at the stop flag: after a stop signal the lock file and the
        staging directory are removed again and :class:`~cosim.common.signals.BatchInterrupt`
        is raised."""
        self.open()
        if STOP.is_set():
            self.close()
            STOP.raise_if_set()
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # -- ending -------------------------------------------------------------------------------

    def carry_over(self) -> list[str]:
        """Link the entries of the old ``out`` that this batch does not own into the staging
        directory (files of other commands and of the user alike; only the temporary files of
        interrupted :func:`~cosim.common.files.atomic_write` calls are dropped); returns their
        names."""
        kept: list[str] = []
        if not self.target.is_dir():
            return kept
        for child in sorted(self.target.iterdir()):
            if child.name in self.owned or child.name == MARKER or _WRITER_TMP.match(child.name):
                continue
            if child == self.staging or child == self.lock_path \
                    or child.name.startswith(self._staging_prefix):
                continue
            dst = self.staging / child.name
            if dst.exists() or dst.is_symlink():
                continue
            _link_tree(child, dst)
            kept.append(child.name)
        return kept

    def commit(self) -> None:
        """Make the staging directory ``out`` (atomically where the system allows), remove the
        old content."""
        if self.committed:
            return
        t, s = self.target, self.staging
        atomic_write(s / MARKER, MARKER_TEXT)
        if self.inplace:
            self._commit_entries()
        elif not t.exists():
            os.rename(s, t)
        elif _exchange(s, t):
            shutil.rmtree(s, ignore_errors=True)
        else:  # no RENAME_EXCHANGE: a short window in which ``out`` does not exist
            old = t.parent / f"{self._staging_prefix}{os.getpid()}-old"
            os.rename(t, old)
            try:
                os.rename(s, t)
            except BaseException:
                os.rename(old, t)  # put the previous batch back
                raise
            shutil.rmtree(old, ignore_errors=True)
        self.committed = True

    def _commit_entries(self) -> None:
        """In-place commit (``out`` is a mount point): swap each owned entry on its own (each
        swap atomic, the set not: a crash in the middle of these few renames can mix them)."""
        t, s = self.target, self.staging
        for name in sorted(self.owned | {MARKER}):
            src, dst = s / name, t / name
            if src.exists():
                if dst.exists() and _exchange(src, dst):
                    continue
                if dst.is_dir() and not dst.is_symlink():
                    os.rename(dst, s / f".{name}.old")
                os.replace(src, dst)
            elif dst.exists() or dst.is_symlink():
                os.rename(dst, s / f".{name}.old")  # not produced by this batch: it goes
        shutil.rmtree(s, ignore_errors=True)

    def discard(self) -> None:
        """Remove the staging directory; ``out`` stays as it was."""
        if not self.committed:
            shutil.rmtree(self.staging, ignore_errors=True)

    def close(self) -> None:
        """Discard unless committed, then release the lock (idempotent)."""
        self.discard()
        if self._filelock is not None:
            with suppress(OSError):  # while still held (filelock keeps the file; see _lock)
                os.unlink(self.lock_path)
            self._filelock.release()
            self._filelock = None

