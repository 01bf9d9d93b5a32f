"""Bounded inputs, through the CLI in subprocesses (cosim/README.md, "Validation").

An SSP, a bare SSD and the FMUs are checked before anything is read or unpacked
(:mod:`cosim.system.archives`): only regular files (a FIFO, ``/dev/zero`` or a directory as
``--ssp`` is refused, never read), and the zip directory within the limits (members, each member's
and the total uncompressed size). A zip bomb (2 GiB of zero bytes in the SSP, in an FMU of the SSP,
or as its SSD) is refused at once: exit 2, one line naming the archive, the member and the limit,
nothing in the unpack cache, the peak memory of the process about that of a refused option, and a
time far below the seconds that writing 2 GiB takes. Every count option has an upper bound
(:mod:`cosim.cli.parsing`), checked before anything is planned. A full disk while unpacking is
reported as a full disk (a 4 MiB tmpfs in a private mount namespace, where the machine allows one).

The bombs are real: one raw deflate stream of 2 GiB of zero bytes (about 2 MB) is made once per
module and written into each archive as a member.
"""

from __future__ import annotations

import os
import resource
import shutil
import subprocess
import sys
import threading
import time
import zipfile
import zlib
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import pytest
from harness import PROG, ROOT, RUN, assert_clean_exit

SSP = ROOT / "build" / "HypersonicL1.ssp"
#: Size of every bomb member [bytes]: 2 GiB of zero bytes.
BOMB = 2 << 30
#: The bombs must be refused in far less than this [s] (a generous bound on a loaded machine;
#: writing the 2 GiB would take several seconds, inflating them alone about ten).
REFUSAL_S = 5.0
#: Peak memory a refused bomb may add to that of a refused option [KiB].
EXTRA_RSS_KIB = 32 * 1024
#: A child may map this much address space at most: a regression that reads a bomb into memory
#: fails with a MemoryError instead of exhausting the shared machine.
ADDRESS_SPACE = 3 << 30


@dataclass
class Measured:
    """A finished CLI process with its own peak resident memory and wall time."""

    proc: subprocess.CompletedProcess
    peak_kib: int
    wall_s: float


@pytest.fixture(scope="module", autouse=True)
def _built(real_ssp: Path) -> Path:
    """The project's SSP, (re)built once (``conftest.real_ssp``)."""
    return real_ssp


def _limit_memory() -> None:
    resource.setrlimit(resource.RLIMIT_AS, (ADDRESS_SPACE, ADDRESS_SPACE))


def run_measured(args: Sequence[str], tmp: Path, env: dict[str, str] | None = None,
                 timeout: float = 120.0) -> Measured:
    """``cosim/run.py ARGS`` with ``TMPDIR=tmp/tmp`` and ``HSVL1_UNPACK_CACHE=tmp/cache`` (plus
    ``env``); its peak RSS from ``wait4`` (this child's own, not the test process's maximum)."""
    tmpdir = tmp / "tmp"
    tmpdir.mkdir(parents=True, exist_ok=True)
    full = dict(os.environ, TMPDIR=str(tmpdir), HSVL1_UNPACK_CACHE=str(tmp / "cache"))
    full.pop("PYTHONPATH", None)
    full.update(env or {})
    start = time.monotonic()
    p = subprocess.Popen([sys.executable, str(RUN), *map(str, args)], cwd=ROOT, env=full,
                         stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
                         preexec_fn=_limit_memory)
    timer = threading.Timer(timeout, p.kill)
    timer.start()
    try:
        err = p.stderr.read()
        _, status, usage = os.wait4(p.pid, 0)
    finally:
        timer.cancel()
        p.stderr.close()
    wall = time.monotonic() - start
    p.returncode = os.waitstatus_to_exitcode(status)
    assert wall < timeout, f"{PROG} {' '.join(map(str, args))} did not end within {timeout} s"
    return Measured(subprocess.CompletedProcess(p.args, p.returncode, "", err),
                    usage.ru_maxrss, wall)


def assert_refused(m: Measured, words: Sequence[str], tmp: Path) -> str:
    """Exit 2, no traceback, one last line naming ``words``, ``TMPDIR`` clean (the checks of
    :func:`harness.assert_clean_exit`; the envelope's lines start ``cosim/run.py --envelope:``)."""
    if "--envelope" not in m.proc.args:
        return assert_clean_exit(m.proc, 2, words, tmpdir=tmp / "tmp")
    from harness import outcome_line

    err = m.proc.stderr
    assert m.proc.returncode == 2 and "Traceback" not in err, err[-3000:]
    line = outcome_line(err)
    assert line.startswith(f"{PROG} --envelope: error: "), line
    for w in words:
        assert w in line, f"{w!r} not in the outcome line {line!r}"
    assert list((tmp / "tmp").iterdir()) == []
    return line


@pytest.fixture(scope="module")
def baseline_rss(tmp_path_factory: pytest.TempPathFactory) -> int:
    """Peak RSS [KiB] of the CLI refusing a missing ``--ssp`` (imports, no system read)."""
    tmp = tmp_path_factory.mktemp("baseline")
    m = run_measured(["--ssp", tmp / "missing.ssp", "--out", tmp / "o"], tmp)
    assert_clean_exit(m.proc, 2, ["no such SSP"], tmpdir=tmp / "tmp")
    return m.peak_kib


# -- building the bombs ---------------------------------------------------------------------------

@dataclass(frozen=True)
class Stream:
    """A raw deflate stream and what it inflates to."""

    data: bytes
    crc: int
    size: int


@pytest.fixture(scope="module")
def zeros() -> Stream:
    """2 GiB of zero bytes as one raw deflate stream: a 16 MiB block compressed and fully
    flushed (which resets the compressor, so every block compresses to the same bytes), repeated,
    then the final empty block."""
    block = bytes(16 << 20)
    c = zlib.compressobj(6, zlib.DEFLATED, -15)
    first = c.compress(block) + c.flush(zlib.Z_FULL_FLUSH)
    again = c.compress(block) + c.flush(zlib.Z_FULL_FLUSH)
    assert first == again
    n = BOMB // len(block)
    crc = 0
    for _ in range(n):
        crc = zlib.crc32(block, crc)
    data = first * n + c.flush()
    assert zlib.decompressobj(-15).decompress(data[:len(first) + 1], 1 << 24) == block
    return Stream(data, crc, BOMB)


def add_raw(zf: zipfile.ZipFile, name: str, stream: Stream) -> None:
    """Write ``stream`` as the already-deflated member ``name`` of ``zf`` (open for writing):
    the same local header, data and directory entry that :mod:`zipfile` writes for a zip64
    member."""
    zi = zipfile.ZipInfo(name, date_time=(2024, 1, 1, 0, 0, 0))
    zi.compress_type = zipfile.ZIP_DEFLATED
    zi.CRC, zi.file_size, zi.compress_size = stream.crc, stream.size, len(stream.data)
    zi.header_offset = zf.fp.tell()
    zi.create_system = 3
    zi.external_attr = 0o644 << 16
    zf.fp.write(zi.FileHeader(zip64=True))
    zf.fp.write(stream.data)
    zf.filelist.append(zi)
    zf.NameToInfo[name] = zi
    zf.start_dir = zf.fp.tell()
    zf._didModify = True


def copy_with(src: Path | bytes, dst: Path, bombs: dict[str, Stream],
              replace: dict[str, bytes] | None = None) -> Path:
    """A copy of the zip ``src`` (path or bytes) with members replaced (``replace``), and the
    ``bombs`` added or put in place of the members of their names; FMUs stay stored."""
    import io

    replace = replace or {}
    source = zipfile.ZipFile(src if isinstance(src, Path) else io.BytesIO(src))
    with source, zipfile.ZipFile(dst, "w") as out:
        for info in source.infolist():
            if info.filename in bombs:
                continue
            body = replace.get(info.filename) or source.read(info.filename)
            out.writestr(info, body, compress_type=info.compress_type)
        for name, stream in bombs.items():
            add_raw(out, name, stream)
    return dst


@pytest.fixture(scope="module")
def bomb_ssps(zeros: Stream, tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """The project's SSP with a 2 GiB zero member: ``extra`` (beside the system), ``fmu``
    (inside ``resources/L1Pitch.fmu``), ``ssd`` (as ``SystemStructure.ssd``)."""
    base = tmp_path_factory.mktemp("bombs")
    with zipfile.ZipFile(SSP) as z:
        fmu = z.read("resources/L1Pitch.fmu")
    bomb_fmu = copy_with(fmu, base / "L1Pitch.fmu", {"resources/zeros.bin": zeros})
    return {
        "extra": copy_with(SSP, base / "extra.ssp", {"resources/zeros.bin": zeros}),
        "fmu": copy_with(SSP, base / "fmu.ssp", {},
                         {"resources/L1Pitch.fmu": bomb_fmu.read_bytes()}),
        "ssd": copy_with(SSP, base / "ssd.ssp", {"SystemStructure.ssd": zeros}),
    }


def _cache_files(tmp: Path) -> list[str]:
    cache = tmp / "cache"
    return sorted(str(p.relative_to(cache)) for p in cache.rglob("*")) if cache.exists() else []


# -- zip bombs -------------------------------------------------------------------------------------

@pytest.mark.parametrize("where, words", [
    ("extra", ["extra.ssp", "'resources/zeros.bin'", "2.0 GiB", "HSVL1_MAX_MEMBER_BYTES"]),
    ("fmu", ["fmu.ssp: resources/L1Pitch.fmu", "'resources/zeros.bin'", "2.0 GiB",
             "HSVL1_MAX_MEMBER_BYTES"]),
    ("ssd", ["ssd.ssp", "'SystemStructure.ssd'", "2.0 GiB", "HSVL1_MAX_MEMBER_BYTES"]),
])
def test_a_zip_bomb_is_refused_at_once_without_writing_or_reading_it(
        tmp_path: Path, bomb_ssps: dict[str, Path], baseline_rss: int, where: str,
        words: list[str]):
    m = run_measured(["--ssp", bomb_ssps[where], "--scenarios", "I", "--controllers",
                      "baseline", "--t-end", "0.05", "--no-plots", "--out", tmp_path / "o"],
                     tmp_path)
    assert_clean_exit(m.proc, 2, ["refused", *words], tmpdir=tmp_path / "tmp")
    assert _cache_files(tmp_path) == []          # nothing unpacked into the cache
    assert not (tmp_path / "o").exists()
    assert m.wall_s < REFUSAL_S, f"refused after {m.wall_s:.1f} s"
    assert m.peak_kib < baseline_rss + EXTRA_RSS_KIB, (
        f"peak RSS {m.peak_kib} KiB, a refused option takes {baseline_rss} KiB")


def test_a_bare_ssd_of_2_gib_is_refused_without_reading_it(tmp_path: Path, baseline_rss: int):
    ssd = tmp_path / "huge.ssd"
    with open(ssd, "wb") as f:   # sparse: no disk used
        f.truncate(BOMB)
    m = run_measured(["--ssp", ssd, "--out", tmp_path / "o"], tmp_path)
    assert_clean_exit(m.proc, 2, ["huge.ssd", "2.0 GiB", "HSVL1_MAX_MEMBER_BYTES", "refused"],
                      tmpdir=tmp_path / "tmp")
    assert m.peak_kib < baseline_rss + EXTRA_RSS_KIB


# -- not a regular file --------------------------------------------------------------------------

def _fifo(tmp: Path) -> Path:
    path = tmp / "system.ssp"
    os.mkfifo(path)
    return path


def _directory(tmp: Path) -> Path:
    path = tmp / "unpacked.ssp"
    path.mkdir()
    with zipfile.ZipFile(SSP) as z:
        z.extract("SystemStructure.ssd", path)
    return path


@pytest.mark.parametrize("make, words", [
    (_fifo, ["system.ssp", "is a FIFO", "not a regular file"]),
    (lambda tmp: Path("/dev/zero"), ["/dev/zero", "is a character device",
                                     "not a regular file"]),
    (_directory, ["unpacked.ssp", "is a directory", "not a regular file"]),
], ids=["fifo", "dev-zero", "directory"])
def test_an_ssp_that_is_not_a_regular_file_is_refused_unread(tmp_path: Path, make, words):
    """A FIFO would block the open (no writer), ``/dev/zero`` would be read until memory runs
    out, a directory is not an archive: each is refused from ``os.stat`` alone."""
    m = run_measured(["--ssp", make(tmp_path), "--out", tmp_path / "o"], tmp_path, timeout=60)
    assert_clean_exit(m.proc, 2, words, tmpdir=tmp_path / "tmp")
    assert not (tmp_path / "o").exists()


def test_the_envelope_refuses_a_fifo_as_its_system(tmp_path: Path):
    m = run_measured(["--envelope", "--ssp", _fifo(tmp_path), "--out", tmp_path / "o"],
                     tmp_path, timeout=60)
    assert_refused(m, ["system.ssp", "is a FIFO"], tmp_path)


# -- the limits are the user's to change -----------------------------------------------------------

@pytest.mark.parametrize("env, words", [
    ({"HSVL1_MAX_UNPACKED_BYTES": "8M"}, ["HypersonicL1.ssp", "more than the limit of 8.0 MiB",
                                          "HSVL1_MAX_UNPACKED_BYTES"]),
    ({"HSVL1_MAX_MEMBERS": "5"}, ["HypersonicL1.ssp", "more than the limit of 5",
                                  "HSVL1_MAX_MEMBERS"]),
    ({"HSVL1_MAX_MEMBER_BYTES": "1M"}, ["HypersonicL1.ssp", "per member",
                                        "HSVL1_MAX_MEMBER_BYTES"]),
    ({"HSVL1_MAX_UNPACKED_BYTES": "lots"}, ["HSVL1_MAX_UNPACKED_BYTES='lots'",
                                            "expected a size in bytes"]),
], ids=["total", "members", "member", "bad-value"])
def test_the_limits_are_set_by_environment_variables(tmp_path: Path, env: dict[str, str],
                                                     words: list[str]):
    m = run_measured(["--ssp", SSP, "--scenarios", "I", "--controllers", "baseline",
                      "--t-end", "0.05", "--no-plots", "--out", tmp_path / "o"], tmp_path, env)
    assert_clean_exit(m.proc, 2, words, tmpdir=tmp_path / "tmp")
    assert _cache_files(tmp_path) == []


def _unpacked_sizes(ssp: Path) -> tuple[int, int]:
    """Uncompressed bytes of the SSP's own members and of the members of the FMUs it holds."""
    with zipfile.ZipFile(ssp) as z:
        own = sum(i.file_size for i in z.infolist())
        fmus = 0
        for i in z.infolist():
            if i.filename.endswith(".fmu"):
                with z.open(i) as f, zipfile.ZipFile(f) as fmu:
                    fmus += sum(j.file_size for j in fmu.infolist())
    return own, fmus


def test_the_fmus_inside_an_ssp_count_towards_its_total(tmp_path: Path):
    """A limit the SSP's own members pass (about 10 MB) but not with its FMUs unpacked (about
    11 MB more; the limit halfway): refused before anything is written."""
    own, fmus = _unpacked_sizes(SSP)
    m = run_measured(["--ssp", SSP, "--scenarios", "I", "--controllers", "baseline",
                      "--t-end", "0.05", "--no-plots", "--out", tmp_path / "o"], tmp_path,
                     {"HSVL1_MAX_UNPACKED_BYTES": str(own + fmus // 2)})
    assert_clean_exit(m.proc, 2, ["HypersonicL1.ssp", "with the FMUs it holds",
                                  "HSVL1_MAX_UNPACKED_BYTES"], tmpdir=tmp_path / "tmp")
    assert _cache_files(tmp_path) == []


# -- counts ----------------------------------------------------------------------------------------

@pytest.mark.parametrize("args, words", [
    (["--monte-carlo", "1000000000"], ["--monte-carlo must be <= 10000", "1000000000"]),
    (["--workers", "100000"], ["--workers must be <= 256", "100000"]),
    (["--envelope", "--workers", "100000"], ["--workers must be <= 256"]),
    (["--envelope", "--arity", "1000000000"], ["--arity must be <= 64", "1000000000"]),
    (["--envelope", "--map-seeds", "1000000000"], ["--map-seeds must be <= 1000"]),
], ids=["monte-carlo", "workers", "envelope-workers", "arity", "map-seeds"])
def test_every_count_has_an_upper_bound_checked_up_front(tmp_path: Path, args: list[str],
                                                         words: list[str]):
    m = run_measured([*args, "--t-end", "0.05", "--no-plots" if "--envelope" not in args
                      else "--no-linear", "--out", tmp_path / "o"], tmp_path, timeout=120)
    assert_refused(m, words, tmp_path)
    assert "MemoryError" not in m.proc.stderr
    assert not (tmp_path / "o").exists()


# -- a full disk -----------------------------------------------------------------------------------

def _private_tmpfs_works() -> bool:
    if shutil.which("unshare") is None or not sys.platform.startswith("linux"):
        return False
    probe = subprocess.run(["unshare", "-rm", "sh", "-c",
                            "mount -t tmpfs -o size=1m tmpfs /mnt 2>/dev/null || "
                            "mount -t tmpfs -o size=1m tmpfs /tmp"],
                           capture_output=True, timeout=30)
    return probe.returncode == 0


def test_a_full_disk_while_unpacking_is_reported_as_a_full_disk(tmp_path: Path):
    """The unpack cache on a 4 MiB tmpfs (mounted in a private mount namespace of the CLI's
    own): the 16-MB SSP cannot be unpacked; the report says the disk is full and names the path,
    not "corrupt"."""
    if not _private_tmpfs_works():
        pytest.skip("no private mount namespace with a tmpfs on this machine")
    cache = tmp_path / "small"
    cache.mkdir()
    tmpdir = tmp_path / "tmp"
    tmpdir.mkdir()
    env = dict(os.environ, TMPDIR=str(tmpdir), HSVL1_UNPACK_CACHE=str(cache))
    env.pop("PYTHONPATH", None)
    script = (f'mount -t tmpfs -o size=4m tmpfs "{cache}" && exec "$0" "$@"')
    proc = subprocess.run(["unshare", "-rm", "sh", "-c", script, sys.executable, str(RUN),
                           "--ssp", str(SSP), "--scenarios", "I", "--controllers", "baseline",
                           "--t-end", "0.05", "--no-plots", "--out", str(tmp_path / "o")],
                          cwd=ROOT, env=env, capture_output=True, text=True, timeout=240)
    line = assert_clean_exit(proc, 2, ["HypersonicL1.ssp", "the disk is full", str(cache)],
                             tmpdir=tmpdir)
    assert "corrupt" not in line
    assert list(cache.iterdir()) == []            # the tmpfs is gone with its namespace


# -- a campaign given to --envelope is an input too ------------------------------------------------

def test_the_envelope_refuses_a_fifo_as_its_campaign(tmp_path: Path):
    """``--campaign runs.csv`` is read like every input: a FIFO is refused unread (it would
    block the open forever)."""
    m = run_measured(["--envelope", "--campaign", _fifo(tmp_path), "--out", tmp_path / "o"],
                     tmp_path, timeout=60)
    assert_refused(m, ["--campaign", "is a FIFO", "not a regular file"], tmp_path)
    assert not (tmp_path / "o").exists()


@pytest.mark.parametrize("meta, words", [
    ("{not json", ["campaign.json", "not a campaign.json"]),
    ('["a list"]', ["campaign.json", "not a campaign.json"]),
    ('{"options": 3}', ["campaign.json", "'options' is not an object"]),
], ids=["not-json", "not-an-object", "options-not-an-object"])
def test_the_envelope_refuses_a_damaged_campaign_json(tmp_path: Path, meta: str,
                                                      words: list[str]):
    """The metadata beside ``runs.csv`` names the system and horizon of the re-runs: a damaged
    one is one line (exit 2), not a traceback."""
    camp = tmp_path / "camp"
    camp.mkdir()
    (camp / "runs.csv").write_text("seed,scenario,controller,status,t_unstable\n"
                                   "1,VI,augmented,unstable,250.0\n")
    (camp / "campaign.json").write_text(meta)
    m = run_measured(["--envelope", "--campaign", camp / "runs.csv", "--out", tmp_path / "o"],
                     tmp_path, timeout=120)
    assert_refused(m, words, tmp_path)
    assert not (tmp_path / "o").exists()
