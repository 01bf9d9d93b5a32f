"""The per-user unpack cache (:mod:`cosim.system.unpack_cache`): reused when the archive is the
same and the tree still matches it (a same-size edit of a cached file is found), a new tree when it
changed, a damaged tree unpacked again, never half a tree, a full disk reported as such, and the
old temporary behaviour when the cache is off or cannot be written."""

from __future__ import annotations

import builtins
import errno
import fcntl
import io
import os
import tempfile
import time
import zipfile
from pathlib import Path

import pytest

from cosim.system import unpack_cache
from cosim.system.archives import Archive, UnpackWriteError
from cosim.system.unpack_cache import STAMP, unpacked


def _archive(path: Path, files: dict[str, str]) -> Path:
    with zipfile.ZipFile(path, "w") as z:
        for name, text in files.items():
            z.writestr(name, text)
    return path


@pytest.fixture
def extractions(monkeypatch) -> list[Path]:
    """The directories :meth:`cosim.system.archives.Archive.extract` unpacked into, in order."""
    calls: list[Path] = []
    real = Archive.extract

    def counting(self, target: Path) -> None:
        calls.append(Path(target))
        real(self, target)

    monkeypatch.setattr(Archive, "extract", counting)
    return calls


@pytest.fixture
def cache(tmp_path, monkeypatch) -> Path:
    root = tmp_path / "cache"
    monkeypatch.setenv(unpack_cache.ENV, str(root))
    yield root
    for tree in list(unpack_cache._HELD):  # this test's trees: as if its process had ended
        unpack_cache._release(tree)


def _ended(tree: Path) -> Path:
    """``tree`` as a process that used it and has ended leaves it: no lock held on it."""
    unpack_cache._release(tree)
    return tree


def _held_elsewhere(tree: Path) -> int:
    """A shared lock on ``tree`` as another process using it holds one (another open file
    description: ``flock`` locks conflict between descriptions, even within one process)."""
    fd = os.open(tree / STAMP, os.O_RDONLY)
    fcntl.flock(fd, fcntl.LOCK_SH)
    return fd


def _entries(cache: Path) -> list[str]:
    """The names in the cache directory but its lock file."""
    return sorted(p.name for p in cache.iterdir() if p.name != ".lock")


def _temp(tmp_path: Path):
    made = []

    def fallback() -> Path:
        d = tmp_path / f"temp{len(made)}"
        d.mkdir()
        made.append(d)
        return d
    return fallback, made


def test_the_same_archive_is_unpacked_once(tmp_path, cache, extractions):
    a = _archive(tmp_path / "a.fmu", {"modelDescription.xml": "<x/>", "resources/r.txt": "r"})
    fallback, made = _temp(tmp_path)
    first = unpacked(a, "A-", fallback)
    second = unpacked(a, "A-", fallback)
    assert first == second and first.parent == cache and first.name.startswith("A-")
    assert len(extractions) == 1 and made == []
    assert (first / "resources" / "r.txt").read_text() == "r"
    assert _entries(cache) == [first.name]   # nothing else left


def test_a_changed_archive_gets_its_own_tree(tmp_path, cache):
    fallback, _ = _temp(tmp_path)
    a = _archive(tmp_path / "a.fmu", {"f": "one"})
    t1 = unpacked(a, "A-", fallback)
    _archive(a, {"f": "two"})
    st = a.stat()  # same size; a stamp of its own whatever the clock's granularity
    os.utime(a, ns=(st.st_atime_ns, st.st_mtime_ns + 10**9))
    t2 = unpacked(a, "A-", fallback)
    assert t1 != t2 and (t2 / "f").read_text() == "two" and (t1 / "f").read_text() == "one"


@pytest.mark.parametrize("damage", ["delete", "truncate", "stamp"])
def test_a_damaged_tree_is_unpacked_again(tmp_path, cache, damage, extractions):
    a = _archive(tmp_path / "a.fmu", {"f": "content", "g": "more"})
    fallback, _ = _temp(tmp_path)
    tree = unpacked(a, "A-", fallback)
    if damage == "delete":
        (tree / "f").unlink()
    elif damage == "truncate":
        (tree / "g").write_text("m")
    else:
        (tree / STAMP).write_text("not json")
    again = unpacked(a, "A-", fallback)
    assert again == tree and len(extractions) == 2
    assert (again / "f").read_text() == "content" and (again / "g").read_text() == "more"


def _tick_after(tree: Path) -> None:
    """Wait until a new file gets a status-change time later than the stamp of ``tree`` (the
    file system's clock has moved on), so an edit made now is not in the tick of the
    unpacking."""
    probe = tree.parent / ".probe"
    deadline = time.monotonic() + 10.0
    while time.monotonic() < deadline:
        probe.write_text("")
        later = probe.stat().st_ctime_ns > (tree / STAMP).stat().st_ctime_ns
        probe.unlink()
        if later:
            return
    raise AssertionError("the file system's clock did not move on within 10 s")


@pytest.mark.parametrize("when", ["at once", "a tick later"])
@pytest.mark.parametrize("restore_mtime", [False, True])
def test_a_same_size_edit_of_a_cached_file_is_found(tmp_path, cache, extractions, when,
                                                    restore_mtime):
    """A changed constant in a bundled module, of the same size, with or without its
    modification time put back: the tree is stale and the archive is unpacked afresh, whether
    the edit falls in the clock tick of the unpacking (then the file is read) or later (then its
    status-change time has moved)."""
    a = _archive(tmp_path / "a.fmu", {"resources/slave.py": "GAIN = 1.5\n", "other": "x"})
    fallback, _ = _temp(tmp_path)
    tree = unpacked(a, "A-", fallback)
    module = tree / "resources" / "slave.py"
    if when == "a tick later":
        _tick_after(tree)
    before = module.stat()
    module.write_text("GAIN = 9.5\n")
    if restore_mtime:
        os.utime(module, ns=(before.st_atime_ns, before.st_mtime_ns))
    assert module.stat().st_size == before.st_size
    again = unpacked(a, "A-", fallback)
    assert len(extractions) == 2
    assert (again / "resources" / "slave.py").read_text() == "GAIN = 1.5\n"


def test_a_touched_file_makes_the_tree_stale(tmp_path, cache, extractions):
    """Times that moved with the content unchanged (``touch``): the tree is unpacked afresh,
    in the same place (no other process uses it)."""
    a = _archive(tmp_path / "a.fmu", {"f": "content"})
    fallback, _ = _temp(tmp_path)
    tree = _ended(unpacked(a, "A-", fallback))
    _tick_after(tree)
    os.utime(tree / "f")
    assert unpacked(a, "A-", fallback) == tree and len(extractions) == 2


def test_an_unchanged_tree_is_reused_without_reading_its_files(tmp_path, cache, extractions,
                                                               monkeypatch):
    """Reuse reads the stamp only, no file of the tree (what makes it cheaper than
    unpacking)."""
    a = _archive(tmp_path / "a.fmu", {"f": "content", "g": "more"})
    fallback, _ = _temp(tmp_path)
    tree = unpacked(a, "A-", fallback)
    opened = []
    real_open = builtins.open

    def recording(file, *args, **kwargs):
        if not isinstance(file, int):
            opened.append(Path(file))
        return real_open(file, *args, **kwargs)

    monkeypatch.setattr(builtins, "open", recording)
    monkeypatch.setattr(io, "open", recording)
    assert unpacked(a, "A-", fallback) == tree and len(extractions) == 1
    assert [p for p in opened if tree in p.parents] == [tree / STAMP]


@pytest.mark.parametrize("setting", ["off", "unwritable"])
def test_no_cache_unpacks_into_the_temporary_directory(tmp_path, monkeypatch, setting):
    if setting == "off":
        monkeypatch.setenv(unpack_cache.ENV, "off")
    else:
        blocker = tmp_path / "a-file"
        blocker.write_text("x")
        monkeypatch.setenv(unpack_cache.ENV, str(blocker / "cache"))
    a = _archive(tmp_path / "a.fmu", {"f": "x"})
    fallback, made = _temp(tmp_path)
    got = unpacked(a, "A-", fallback)
    assert made == [got] and (got / "f").read_text() == "x"


class _FullDisk(io.RawIOBase):
    """A file opened for writing on a full disk: every write fails with ENOSPC."""

    def writable(self) -> bool:
        return True

    def write(self, data) -> int:
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))


def _full_disk_below(monkeypatch, below: Path) -> None:
    """Make every file opened for writing below ``below`` (by :func:`open`, as
    :mod:`zipfile` opens what it unpacks) fail its writes with ENOSPC."""
    real = builtins.open

    def fake_open(file, mode="r", *args, **kw):
        if "w" in str(mode) and str(os.path.abspath(file)).startswith(str(below)):
            real(file, mode, *args, **kw).close()  # the file is created, as on a full disk
            return _FullDisk()
        return real(file, mode, *args, **kw)

    monkeypatch.setattr(builtins, "open", fake_open)


@pytest.mark.parametrize("setting", ["cache", "off"])
def test_a_full_disk_is_reported_as_a_full_disk(tmp_path, cache, monkeypatch, setting):
    """ENOSPC while unpacking: one line saying the disk is full and naming the path, not
    "corrupt"; nothing is left in the cache."""
    if setting == "off":
        monkeypatch.setenv(unpack_cache.ENV, "off")
    a = _archive(tmp_path / "a.fmu", {"resources/f.txt": "x" * 5000})
    fallback, _ = _temp(tmp_path)
    _full_disk_below(monkeypatch, tmp_path)
    with pytest.raises(UnpackWriteError) as info:
        unpacked(a, "A-", fallback, label="x.ssp: resources/A.fmu")
    msg = str(info.value)
    assert "the disk is full" in msg and "f.txt" in msg and "x.ssp: resources/A.fmu" in msg
    assert "corrupt" not in msg and "\n" not in msg
    if setting == "cache":
        assert _entries(cache) == []


def test_a_full_disk_in_the_ssp_is_reported_by_load_system(tmp_path, cache, monkeypatch):
    from cosim.system.ssp import SSPError, load_system

    ssp = _archive(tmp_path / "sys.ssp", {"SystemStructure.ssd": "<x/>" * 100})
    _full_disk_below(monkeypatch, cache)
    with pytest.raises(SSPError, match=r"sys\.ssp: cannot unpack it: the disk is full .*"
                                       r"SystemStructure\.ssd"):
        load_system(ssp)


def test_a_failed_unpack_leaves_nothing(tmp_path, cache, monkeypatch):
    a = _archive(tmp_path / "a.fmu", {"f": "x", "g": "y"})

    def failing(self, target: Path) -> None:
        (target / "half").write_text("written before the failure")
        raise OSError("disk full")

    monkeypatch.setattr(Archive, "extract", failing)
    fallback, _ = _temp(tmp_path)
    with pytest.raises(OSError, match="disk full"):
        unpacked(a, "A-", fallback)
    assert _entries(cache) == []


def test_an_unreadable_archive_is_refused_before_anything_is_made(tmp_path, cache):
    bad = tmp_path / "bad.fmu"
    bad.write_bytes(b"PK\x03\x04 not really a zip")
    fallback, made = _temp(tmp_path)
    with pytest.raises(zipfile.BadZipFile):
        unpacked(bad, "B-", fallback)
    assert made == [] and not cache.exists()


def test_a_tree_finished_meanwhile_by_another_process_is_used(tmp_path, cache, monkeypatch,
                                                               extractions):
    """While this process waits for the cache's lock, another one unpacks the same archive:
    this one uses that tree and unpacks nothing."""
    a = _archive(tmp_path / "a.fmu", {"f": "x"})
    fallback, _ = _temp(tmp_path)
    real_lock = unpack_cache._lock
    state = {"raced": False}

    def after_another(root: Path) -> int | None:
        if not state["raced"]:
            state["raced"] = True
            _ended(unpacked(a, "A-", fallback))  # "the other process" holds the lock first
        return real_lock(root)

    monkeypatch.setattr(unpack_cache, "_lock", after_another)
    tree = unpacked(a, "A-", fallback)
    assert (tree / "f").read_text() == "x" and len(extractions) == 1
    assert _entries(cache) == [tree.name]


def test_unused_trees_are_pruned_when_a_new_one_is_made(tmp_path, cache):
    fallback, _ = _temp(tmp_path)
    old = _archive(tmp_path / "old.fmu", {"f": "old"})
    kept = _archive(tmp_path / "kept.fmu", {"f": "kept"})
    t_old = _ended(unpacked(old, "O-", fallback))
    t_kept = _ended(unpacked(kept, "K-", fallback))
    stale = time.time() - (unpack_cache.MAX_AGE_DAYS + 1) * 86400.0
    os.utime(t_old / STAMP, (stale, stale))
    new = _archive(tmp_path / "new.fmu", {"f": "new"})
    unpacked(new, "N-", fallback)
    assert not t_old.exists() and t_kept.exists()


def test_a_half_made_tree_is_removed_when_a_new_tree_is_made(tmp_path, cache):
    """A process killed while unpacking leaves a tree without its stamp (unpacking is done
    under the cache's lock, so nobody is still making it): the next new tree removes it."""
    cache.mkdir()
    half = cache / "X-0123"
    (half / "resources").mkdir(parents=True)
    fallback, _ = _temp(tmp_path)
    tree = unpacked(_archive(tmp_path / "a.fmu", {"f": "x"}), "A-", fallback)
    assert _entries(cache) == [tree.name]


def test_only_the_most_recently_used_trees_are_kept(tmp_path, cache, monkeypatch):
    monkeypatch.setattr(unpack_cache, "MAX_TREES", 3)
    fallback, _ = _temp(tmp_path)
    trees = []
    for i in range(5):
        a = _archive(tmp_path / f"a{i}.fmu", {"f": str(i)})
        trees.append(_ended(unpacked(a, f"T{i}-", fallback)))
        t = time.time() - 100.0 + i
        os.utime(trees[-1] / STAMP, (t, t))
    assert [t.exists() for t in trees] == [False, False, True, True, True]


def test_a_tree_in_use_is_never_pruned(tmp_path, cache, monkeypatch):
    """Many new trees (a test suite building SSP variants) used to prune the tree another
    process was reading (``contains no SystemStructure.ssd``): a tree whose lock is held, by
    another process or by this one, stays; once released it is pruned like any other."""
    monkeypatch.setattr(unpack_cache, "MAX_TREES", 2)
    fallback, _ = _temp(tmp_path)
    mine = unpacked(_archive(tmp_path / "mine.fmu", {"f": "m"}), "M-", fallback)
    theirs = _ended(unpacked(_archive(tmp_path / "theirs.fmu", {"f": "t"}), "T-", fallback))
    fd = _held_elsewhere(theirs)
    old = time.time() - (unpack_cache.MAX_AGE_DAYS + 1) * 86400.0
    for tree in (mine, theirs):
        os.utime(tree / STAMP, (old, old))
    for i in range(4):
        _ended(unpacked(_archive(tmp_path / f"n{i}.fmu", {"f": str(i)}), f"N{i}-", fallback))
    assert mine.exists() and (mine / "f").read_text() == "m"
    assert theirs.exists() and (theirs / "f").read_text() == "t"
    os.close(fd)
    _ended(mine)
    unpacked(_archive(tmp_path / "last.fmu", {"f": "l"}), "L-", fallback)
    assert not mine.exists() and not theirs.exists()


def test_a_stale_tree_in_use_elsewhere_is_kept_and_a_fresh_one_made_beside_it(tmp_path, cache):
    a = _archive(tmp_path / "a.fmu", {"f": "one"})
    fallback, _ = _temp(tmp_path)
    tree = _ended(unpacked(a, "A-", fallback))
    fd = _held_elsewhere(tree)
    (tree / "f").write_text("two")  # same size: stale
    fresh = unpacked(a, "A-", fallback)
    assert fresh != tree and (fresh / "f").read_text() == "one"
    assert (tree / "f").read_text() == "two"  # the other process's files are untouched
    os.close(fd)


def test_a_damaged_copy_of_a_cached_archive_is_not_served_the_good_tree(tmp_path, cache):
    good = _archive(tmp_path / "good.fmu", {"f": "x" * 1000})
    fallback, _ = _temp(tmp_path)
    unpacked(good, "A-", fallback)
    data = bytearray(good.read_bytes())
    data[40:60] = bytes(20)                      # member data, the central directory intact
    bad = tmp_path / "bad.fmu"
    bad.write_bytes(bytes(data))
    with pytest.raises(zipfile.BadZipFile):
        unpacked(bad, "A-", fallback)


@pytest.mark.usefixtures("real_ssp")
def test_a_second_process_reuses_the_unpacked_system(tmp_path, run_cli, monkeypatch):
    root = tmp_path / "cache"
    monkeypatch.setenv(unpack_cache.ENV, str(root))
    for i in range(2):
        proc = run_cli("--scenarios", "I", "--controllers", "baseline", "--t-end", "0.05",
                       "--no-plots", "--out", str(tmp_path / f"out{i}"))
        assert proc.returncode == 0, proc.stderr
        trees = _entries(root)
        stamps = {p: (root / p / STAMP).stat().st_ino for p in trees}
        if i == 0:
            first = stamps
    assert stamps == first            # the same trees, not unpacked again
    assert any(t.startswith("ssp-HypersonicL1-") for t in trees)
    assert any(t.startswith("HypersonicVehicle-") for t in trees)


# -- the bytes written are bounded by the zip directory, not by what the data inflates to --------

def _lying(path: Path, name: str, real: int, declared: int) -> Path:
    """A zip whose only member inflates to ``real`` zero bytes while its local header and its
    central directory declare ``declared``."""
    import struct

    with zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED) as z:
        z.writestr(name, bytes(real))
    data = bytearray(path.read_bytes())
    data[22:26] = struct.pack("<I", declared)            # local header: uncompressed size
    cd = data.rindex(b"PK\x01\x02")
    data[cd + 24:cd + 28] = struct.pack("<I", declared)  # central directory entry
    path.write_bytes(bytes(data))
    return path


def test_a_member_inflating_beyond_its_declared_size_is_stopped_there(tmp_path, cache):
    """The extraction writes no more of a member than its directory entry declares: a member
    whose data inflate to 1 MiB while it declares 100 bytes is refused as damaged (its CRC-32)
    with at most those 100 bytes written."""
    a = _lying(tmp_path / "a.fmu", "big", 1 << 20, 100)
    target = tmp_path / "out"
    target.mkdir()
    with Archive(a) as arc, pytest.raises(zipfile.BadZipFile, match="CRC"):
        arc.extract(target)
    assert (target / "big").stat().st_size <= 100


def test_a_zip_that_lies_about_its_sizes_writes_no_more_than_it_declares(tmp_path, cache):
    """An SSD that claims 1000 bytes but inflates to 64 MiB: refused as damaged after 1000
    bytes, nothing left in the cache, no 64 MiB in memory."""
    import tracemalloc

    from cosim.system.ssp import SSPError, load_system

    ssp = _lying(tmp_path / "liar.ssp", "SystemStructure.ssd", 64 << 20, 1000)
    tracemalloc.start()
    try:
        with pytest.raises(SSPError, match=r"liar\.ssp: the SSP archive is corrupt .*CRC"):
            load_system(ssp)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert peak < 8 << 20
    assert not cache.exists() or not [p for p in cache.rglob("*")
                                      if p.is_file() and p.name != ".lock"]


# -- the two places that rely on the zip format below zipfile's public API ------------------------

def test_the_zip_end_record_is_read_through_zipfile(tmp_path):
    """:func:`cosim.system.archives.directory_extent` (``zipfile._EndRecData``, the one use of
    zipfile's private API) gives the members and the bytes of the central directory; fails on a
    Python whose zipfile changed them."""
    from cosim.system.archives import directory_extent

    a = _archive(tmp_path / "a.zip", {"x": "1", "dir/y": "22", "z": "333"})
    with zipfile.ZipFile(a) as z:
        expected = sum(46 + len(i.filename.encode()) + len(i.extra) + len(i.comment)
                       for i in z.infolist())
    with open(a, "rb") as f:
        assert directory_extent(f) == (3, expected)
    (tmp_path / "not.zip").write_bytes(b"no end record here")
    with open(tmp_path / "not.zip", "rb") as f, pytest.raises(zipfile.BadZipFile):
        directory_extent(f)


def test_a_stored_members_data_are_found_from_its_local_header(tmp_path):
    """:func:`cosim.system.archives.stored_data_offset` (the local header, APPNOTE.TXT 4.3.7)
    points at the bytes :mod:`zipfile` reads for a stored member, with an extra field too."""
    from cosim.system.archives import stored_data_offset

    path = tmp_path / "s.zip"
    with zipfile.ZipFile(path, "w", zipfile.ZIP_STORED) as z:
        z.writestr("first.txt", "abc")
        info = zipfile.ZipInfo("second.bin")
        info.extra = b"\xca\xfe\x04\x00abcd"
        z.writestr(info, b"payload-bytes")
    with zipfile.ZipFile(path) as z, open(path, "rb") as f:
        for info in z.infolist():
            start = stored_data_offset(f.fileno(), info.header_offset)
            assert start is not None
            assert os.pread(f.fileno(), info.file_size, start) == z.read(info.filename)
        assert stored_data_offset(f.fileno(), 1) is None


# -- the SSP shipped to a cluster's workers is a cache too -------------------------------------

def test_a_same_size_edit_of_a_shipped_ssp_is_replaced(tmp_path, monkeypatch):
    """A worker reuses ``$TMPDIR/hsvl1-shipped-<uid>/<digest>-x.ssp`` only if it holds the
    shipped bytes, not merely as many."""
    import hashlib

    from cosim.runner.cluster import _materialize

    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path))
    data = b"the shipped system"
    digest = hashlib.sha256(data).hexdigest()
    path = Path(_materialize(data, digest, "x.ssp"))
    path.write_bytes(b"the shipped systEm")
    assert Path(_materialize(data, digest, "x.ssp")).read_bytes() == data


def test_the_cache_is_in_the_users_cache_directory(monkeypatch, tmp_path):
    """Default: ``hsvl1-cosim/unpacked`` under ``$XDG_CACHE_HOME`` (platformdirs on Linux);
    ``HSVL1_UNPACK_CACHE`` names another directory, ``off`` none."""
    monkeypatch.delenv(unpack_cache.ENV, raising=False)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    assert unpack_cache.cache_root() == tmp_path / "xdg" / "hsvl1-cosim" / "unpacked"
    monkeypatch.setenv(unpack_cache.ENV, str(tmp_path / "mine"))
    assert unpack_cache.cache_root() == tmp_path / "mine"
    monkeypatch.setenv(unpack_cache.ENV, "off")
    assert unpack_cache.cache_root() is None
