"""The per-user unpack cache (:mod:`cosim.unpack_cache`, issue 14): reused when the archive is
the same, a new tree when it changed, a damaged tree unpacked again, never half a tree, and the
old temporary behaviour when the cache is off or cannot be written."""

from __future__ import annotations

import os
import time
import zipfile
from pathlib import Path

import pytest

from cosim import unpack_cache
from cosim.unpack_cache import STAMP, unpacked


def _archive(path: Path, files: dict[str, str]) -> Path:
    with zipfile.ZipFile(path, "w") as z:
        for name, text in files.items():
            z.writestr(name, text)
    return path


class Unpacker:
    """Counts its calls; unpacks with zipfile."""

    def __init__(self, archive: Path) -> None:
        self.archive = archive
        self.calls = 0

    def __call__(self, target: Path) -> None:
        self.calls += 1
        with zipfile.ZipFile(self.archive) as z:
            z.extractall(target)


@pytest.fixture
def cache(tmp_path, monkeypatch) -> Path:
    root = tmp_path / "cache"
    monkeypatch.setenv(unpack_cache.ENV, str(root))
    return root


def _temp(tmp_path: Path):
    made = []

    def fallback() -> Path:
        d = tmp_path / f"temp{len(made)}"
        d.mkdir()
        made.append(d)
        return d
    return fallback, made


def test_the_same_archive_is_unpacked_once(tmp_path, cache):
    a = _archive(tmp_path / "a.fmu", {"modelDescription.xml": "<x/>", "resources/r.txt": "r"})
    unpack = Unpacker(a)
    fallback, made = _temp(tmp_path)
    first = unpacked(a, "A-", unpack, fallback)
    second = unpacked(a, "A-", unpack, fallback)
    assert first == second and first.parent == cache and first.name.startswith("A-")
    assert unpack.calls == 1 and made == []
    assert (first / "resources" / "r.txt").read_text() == "r"
    assert [p.name for p in cache.iterdir()] == [first.name]   # no work directory left


def test_a_changed_archive_gets_its_own_tree(tmp_path, cache):
    fallback, _ = _temp(tmp_path)
    a = _archive(tmp_path / "a.fmu", {"f": "one"})
    t1 = unpacked(a, "A-", Unpacker(a), fallback)
    _archive(a, {"f": "two"})
    st = a.stat()  # same size; a stamp of its own whatever the clock's granularity
    os.utime(a, ns=(st.st_atime_ns, st.st_mtime_ns + 10**9))
    t2 = unpacked(a, "A-", Unpacker(a), fallback)
    assert t1 != t2 and (t2 / "f").read_text() == "two" and (t1 / "f").read_text() == "one"


@pytest.mark.parametrize("damage", ["delete", "truncate", "stamp"])
def test_a_damaged_tree_is_unpacked_again(tmp_path, cache, damage):
    a = _archive(tmp_path / "a.fmu", {"f": "content", "g": "more"})
    fallback, _ = _temp(tmp_path)
    tree = unpacked(a, "A-", Unpacker(a), fallback)
    if damage == "delete":
        (tree / "f").unlink()
    elif damage == "truncate":
        (tree / "g").write_text("m")
    else:
        (tree / STAMP).write_text("not json")
    unpack = Unpacker(a)
    again = unpacked(a, "A-", unpack, fallback)
    assert again == tree and unpack.calls == 1
    assert (again / "f").read_text() == "content" and (again / "g").read_text() == "more"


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
    got = unpacked(a, "A-", Unpacker(a), fallback)
    assert made == [got] and (got / "f").read_text() == "x"


def test_a_failed_unpack_leaves_nothing(tmp_path, cache):
    a = _archive(tmp_path / "a.fmu", {"f": "x"})

    def failing(target: Path) -> None:
        (target / "half").write_text("written before the failure")
        raise OSError("disk full")

    fallback, _ = _temp(tmp_path)
    with pytest.raises(OSError, match="disk full"):
        unpacked(a, "A-", failing, fallback)
    assert list(cache.iterdir()) == []


def test_an_unreadable_archive_takes_the_temporary_path_and_its_error(tmp_path, cache):
    bad = tmp_path / "bad.fmu"
    bad.write_bytes(b"PK\x03\x04 not really a zip")
    fallback, made = _temp(tmp_path)
    with pytest.raises(zipfile.BadZipFile):
        unpacked(bad, "B-", Unpacker(bad), fallback)
    assert len(made) == 1


def test_a_tree_finished_meanwhile_by_another_process_is_used(tmp_path, cache):
    """The race: while this process unpacks, another one completes the same tree first."""
    a = _archive(tmp_path / "a.fmu", {"f": "x"})
    fallback, _ = _temp(tmp_path)

    def racing(target: Path) -> None:
        unpacked(a, "A-", Unpacker(a), fallback)       # "the other process" finishes first
        Unpacker(a)(target)

    tree = unpacked(a, "A-", racing, fallback)
    assert (tree / "f").read_text() == "x"
    assert [p.name for p in cache.iterdir()] == [tree.name]


def test_unused_trees_are_pruned_when_a_new_one_is_made(tmp_path, cache):
    fallback, _ = _temp(tmp_path)
    old = _archive(tmp_path / "old.fmu", {"f": "old"})
    kept = _archive(tmp_path / "kept.fmu", {"f": "kept"})
    t_old = unpacked(old, "O-", Unpacker(old), fallback)
    t_kept = unpacked(kept, "K-", Unpacker(kept), fallback)
    stale = time.time() - (unpack_cache.MAX_AGE_DAYS + 1) * 86400.0
    os.utime(t_old / STAMP, (stale, stale))
    new = _archive(tmp_path / "new.fmu", {"f": "new"})
    unpacked(new, "N-", Unpacker(new), fallback)
    assert not t_old.exists() and t_kept.exists()


def test_abandoned_unpacking_directories_are_removed_when_a_new_tree_is_made(tmp_path, cache):
    """A process killed while unpacking (or stopped by a signal before it held its directory)
    leaves ``.unpacking-<pid>-*`` behind; the next new tree removes it once that pid is gone, or
    after a day. A live process's fresh one stays."""
    import subprocess

    dead = subprocess.Popen(["true"])
    dead.wait()
    cache.mkdir()
    gone = cache / f"{unpack_cache.WORK_PREFIX}{dead.pid}-abc"
    old = cache / f"{unpack_cache.WORK_PREFIX}{os.getpid()}-old"
    busy = cache / f"{unpack_cache.WORK_PREFIX}{os.getpid()}-busy"
    for d in (gone, old, busy):
        (d / "half").mkdir(parents=True)
    two_days = time.time() - 2 * 86400.0
    os.utime(old, (two_days, two_days))
    fallback, _ = _temp(tmp_path)
    a = _archive(tmp_path / "a.fmu", {"f": "x"})
    tree = unpacked(a, "A-", Unpacker(a), fallback)
    assert sorted(p.name for p in cache.iterdir()) == sorted([busy.name, tree.name])


def test_only_the_most_recently_used_trees_are_kept(tmp_path, cache, monkeypatch):
    monkeypatch.setattr(unpack_cache, "MAX_TREES", 3)
    fallback, _ = _temp(tmp_path)
    trees = []
    for i in range(5):
        a = _archive(tmp_path / f"a{i}.fmu", {"f": str(i)})
        trees.append(unpacked(a, f"T{i}-", Unpacker(a), fallback))
        t = time.time() - 100.0 + i
        os.utime(trees[-1] / STAMP, (t, t))
    assert [t.exists() for t in trees] == [False, False, True, True, True]


def test_a_damaged_copy_of_a_cached_archive_is_not_served_the_good_tree(tmp_path, cache):
    good = _archive(tmp_path / "good.fmu", {"f": "x" * 1000})
    fallback, _ = _temp(tmp_path)
    unpacked(good, "A-", Unpacker(good), fallback)
    data = bytearray(good.read_bytes())
    data[40:60] = bytes(20)                      # member data, the central directory intact
    bad = tmp_path / "bad.fmu"
    bad.write_bytes(bytes(data))
    with pytest.raises(zipfile.BadZipFile):
        unpacked(bad, "A-", Unpacker(bad), fallback)


@pytest.mark.usefixtures("real_ssp")
def test_a_second_process_reuses_the_unpacked_system(tmp_path, run_cli, monkeypatch):
    root = tmp_path / "cache"
    monkeypatch.setenv(unpack_cache.ENV, str(root))
    for i in range(2):
        proc = run_cli("--scenarios", "I", "--controllers", "baseline", "--t-end", "0.05",
                       "--no-plots", "--out", str(tmp_path / f"out{i}"))
        assert proc.returncode == 0, proc.stderr
        trees = sorted(p.name for p in root.iterdir())
        stamps = {p: (root / p / STAMP).stat().st_ino for p in trees}
        if i == 0:
            first = stamps
    assert stamps == first            # the same trees, not unpacked again
    assert any(t.startswith("ssp-HypersonicL1-") for t in trees)
    assert any(t.startswith("HypersonicVehicle-") for t in trees)
