"""Inputs checked before they are read or unpacked: the SSP, a bare SSD, the FMUs.

A system file given to the master (``--ssp``) or found in it is opened only if it is a regular
file (a FIFO, ``/dev/zero``, a device or a directory is refused, never read), and an archive is
unpacked only if its zip directory stays within the limits below. The declared sizes bound what
is written: :meth:`Archive.extract` is :meth:`zipfile.ZipFile.extract`, which reads a member
up to the size its directory entry declares and then checks the CRC-32, so a member whose data
inflates to more than its entry says (a zip bomb that lies) is refused as damaged after at most
that many bytes, never after the disk or the memory is full (``tests/cosim/test_unpack_cache.py``
checks it). Nothing is written before the checks pass.

===================================  ==========================  ===================================
environment variable                 default                     bounds
===================================  ==========================  ===================================
``HSVL1_MAX_UNPACKED_BYTES``         1 GiB                       the uncompressed total of one
                                                                 archive (an SSP counts the FMUs
                                                                 it holds as well); a file's size
``HSVL1_MAX_MEMBER_BYTES``           256 MiB                     one member, and a bare SSD or
                                                                 parameter file read into memory
``HSVL1_MAX_MEMBERS``                10000                       members of one archive
===================================  ==========================  ===================================

Values are whole numbers of bytes, optionally with a binary suffix (``512M``, ``2G``, ``64KiB``).
The project's SSP holds 7 members (16 MB) and each of its FMUs 75; all unpacked, 33 MB.
"""

from __future__ import annotations

import errno
import io
import os
import re
import stat
import struct
import zipfile
from dataclasses import dataclass
from pathlib import Path, PurePosixPath
from typing import IO, Any, BinaryIO

#: Environment variables of the limits (module docstring).
ENV_MAX_BYTES = "HSVL1_MAX_UNPACKED_BYTES"
ENV_MAX_MEMBER_BYTES = "HSVL1_MAX_MEMBER_BYTES"
ENV_MAX_MEMBERS = "HSVL1_MAX_MEMBERS"
DEFAULT_MAX_BYTES = 1 << 30
DEFAULT_MAX_MEMBER_BYTES = 256 << 20
DEFAULT_MAX_MEMBERS = 10_000
#: Zip central directory allowed per member [bytes] (a 46-byte header, the name, extra fields):
#: bounds what :mod:`zipfile` reads into memory before the members can be counted.
DIRECTORY_BYTES_PER_MEMBER = 1024
#: Bytes read at a time where a file is checked by its content.
CHUNK = 1 << 20
#: A zip member's local file header (APPNOTE.TXT 4.3.7): signature, version, flags, method,
#: time, date, CRC-32, compressed and uncompressed size, name length, extra field length.
_LOCAL_HEADER = struct.Struct("<4s5H3L2H")
_LOCAL_HEADER_SIGNATURE = b"PK\x03\x04"

_SUFFIX = {"": 1, "k": 1 << 10, "m": 1 << 20, "g": 1 << 30, "t": 1 << 40}
_SIZE = re.compile(r"\s*(\d+)\s*([kmgt]?)(?:i?b)?\s*", re.IGNORECASE)
_KIND = ((stat.S_ISDIR, "a directory"), (stat.S_ISFIFO, "a FIFO (named pipe)"),
         (stat.S_ISCHR, "a character device"), (stat.S_ISBLK, "a block device"),
         (stat.S_ISSOCK, "a socket"))
_FULL = (errno.ENOSPC, errno.EDQUOT)


class InputError(ValueError):
    """An input file refused before it is read or unpacked; the message is one line naming it."""


class LimitError(InputError):
    """An input larger than a limit of the module docstring."""


class UnpackWriteError(InputError):
    """Writing the unpacked files failed (a full disk says so); the archive itself may be fine."""


@dataclass(frozen=True)
class Limits:
    """The limits of the module docstring.

    Attributes
    ----------
    total : int
        Uncompressed bytes of one archive, and the largest file accepted.
    member : int
        Bytes of one member, and of a file read into memory.
    members : int
        Members of one archive.
    """

    total: int = DEFAULT_MAX_BYTES
    member: int = DEFAULT_MAX_MEMBER_BYTES
    members: int = DEFAULT_MAX_MEMBERS

    @classmethod
    def from_env(cls) -> Limits:
        """The limits set by the environment, defaults elsewhere.

        Raises
        ------
        InputError
            If a variable is set to something other than a positive size.
        """
        return cls(_env_size(ENV_MAX_BYTES, DEFAULT_MAX_BYTES),
                   _env_size(ENV_MAX_MEMBER_BYTES, DEFAULT_MAX_MEMBER_BYTES),
                   _env_size(ENV_MAX_MEMBERS, DEFAULT_MAX_MEMBERS, count=True))


def parse_size(text: str) -> int:
    """``"512M"`` -> 536870912: a whole number with an optional binary suffix.

    Raises
    ------
    ValueError
        If ``text`` is not such a number.
    """
    m = _SIZE.fullmatch(text)
    if not m:
        raise ValueError(text)
    return int(m.group(1)) * _SUFFIX[m.group(2).lower()]


def _env_size(name: str, default: int, count: bool = False) -> int:
    raw = os.environ.get(name)
    if raw is None or not raw.strip():
        return default
    try:
        value = int(raw) if count else parse_size(raw)
    except ValueError:
        value = 0
    if value < 1:
        what = "a whole number >= 1" if count else "a size in bytes >= 1 (e.g. 1073741824, 2G)"
        raise InputError(f"{name}={raw!r}: expected {what}")
    return value


def human(n: int) -> str:
    """``2147483648`` -> ``"2.0 GiB (2147483648 bytes)"``."""
    for unit, size in (("GiB", 1 << 30), ("MiB", 1 << 20), ("KiB", 1 << 10)):
        if n >= size:
            return f"{n / size:.1f} {unit} ({n} bytes)"
    return f"{n} bytes"


# -- regular files ---------------------------------------------------------------------------------

def _refuse_irregular(st: os.stat_result, where: str) -> None:
    if stat.S_ISREG(st.st_mode):
        return
    kind = next((k for test, k in _KIND if test(st.st_mode)), "not a regular file")
    raise InputError(f"{where}: is {kind}, not a regular file; refused without reading it")


def open_regular(path: Path, label: str | None = None) -> BinaryIO:
    """``path`` opened for reading, if it is a regular file.

    It is examined with ``os.stat`` first (which does not open it, so a FIFO cannot block), then
    opened non-blocking and examined again through the open descriptor, so a file swapped for a
    FIFO or a device in between is refused too.

    Raises
    ------
    FileNotFoundError
        If there is no such file.
    InputError
        If it is a directory, FIFO, device or socket, or cannot be examined or opened.
    """
    where = label or str(path)
    try:
        _refuse_irregular(os.stat(path), where)
        fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK | os.O_CLOEXEC)
    except FileNotFoundError:
        raise
    except OSError as exc:
        raise InputError(f"{where}: cannot read it: {exc.strerror}") from None
    try:
        _refuse_irregular(os.fstat(fd), where)
        os.set_blocking(fd, True)
        return os.fdopen(fd, "rb")
    except BaseException:
        os.close(fd)
        raise


def read_bounded(path: Path, label: str | None = None) -> bytes:
    """The bytes of a regular file of at most the member limit; the limit is checked on the size
    before reading and on the bytes read.

    Raises
    ------
    FileNotFoundError, InputError, LimitError
    """
    where = label or str(path)
    limit = Limits.from_env().member
    with open_regular(path, label) as f:
        size = os.fstat(f.fileno()).st_size
        if size > limit:
            raise _too_large_file(where, size, limit)
        data = f.read(limit + 1)
    if len(data) > limit:
        raise _too_large_file(where, len(data), limit)
    return data


def _too_large_file(where: str, size: int, limit: int) -> LimitError:
    return LimitError(f"{where}: the file is {human(size)}, more than the limit of {human(limit)} "
                      f"({ENV_MAX_MEMBER_BYTES}); refused without reading it")


# -- archives --------------------------------------------------------------------------------------

@dataclass(frozen=True)
class Member:
    """One member of an archive as its zip directory declares it.

    Attributes
    ----------
    name : str
        The name in the archive.
    parts : tuple of str
        Its path below the target directory (``.`` and empty parts dropped).
    size, compressed, crc : int
        Declared uncompressed size, compressed size and CRC-32.
    date_time : tuple
    is_dir : bool
    """

    name: str
    parts: tuple[str, ...]
    size: int
    compressed: int
    crc: int
    date_time: tuple[int, ...]
    is_dir: bool


class Archive:
    """A zip archive (SSP, FMU) whose directory has passed the limits; open until closed.

    Use as ``with Archive(path) as archive: archive.extract(target)``.

    Parameters
    ----------
    path : Path
    label : str, optional
        How messages name the archive (default: ``path``).

    Raises
    ------
    FileNotFoundError, InputError, LimitError
        Not a regular file, or beyond a limit (nothing has been written).
    zipfile.BadZipFile, EOFError, OSError
        A damaged archive.
    """

    def __init__(self, path: Path, label: str | None = None) -> None:
        #: The archive file (``None`` for an archive held by another, :meth:`_inner`).
        self.path: Path | None = Path(path)
        self.where = label or str(path)
        #: The limits of the module docstring, read from the environment now.
        self.limits = Limits.from_env()
        self._file: IO[bytes] = open_regular(self.path, label)
        try:
            self.stat = os.fstat(self._file.fileno())
            self._open(self.stat.st_size)
        except BaseException:
            self._file.close()
            raise

    @classmethod
    def _inner(cls, file: IO[bytes], size: int, where: str, limits: Limits) -> Archive:
        """An archive held by another (read through ``file``, ``size`` bytes)."""
        self = cls.__new__(cls)
        self.path, self.where, self.limits, self._file = None, where, limits, file
        self._open(size)
        return self

    def _open(self, size: int) -> None:
        self._check_directory_size(size)
        self._zip = zipfile.ZipFile(self._file)
        self.members = self._read_members()

    def __enter__(self) -> Archive:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        """Close the archive file."""
        zf = getattr(self, "_zip", None)
        if zf is not None:
            zf.close()
        self._file.close()

    @property
    def files(self) -> list[Member]:
        """The members that are files (not directories)."""
        return [m for m in self.members if not m.is_dir]

    @property
    def total(self) -> int:
        """Declared uncompressed bytes of all members."""
        return sum(m.size for m in self.members)

    def _check_directory_size(self, size: int) -> None:
        """Refuse an archive file beyond the total limit, or whose zip directory declares more
        members (or more directory bytes) than the member limit allows, before
        :class:`zipfile.ZipFile` reads that directory into memory."""
        lim = self.limits
        if size > lim.total:
            raise LimitError(f"{self.where}: the file is {human(size)}, more than the limit of "
                             f"{human(lim.total)} ({ENV_MAX_BYTES}); refused without unpacking "
                             "it")
        count, dir_size = directory_extent(self._file)
        if count > lim.members or dir_size > lim.members * DIRECTORY_BYTES_PER_MEMBER:
            raise self._too_many(max(count, dir_size // DIRECTORY_BYTES_PER_MEMBER))

    def _too_many(self, count: int) -> LimitError:
        return LimitError(f"{self.where}: {count} members or more, more than the limit of "
                          f"{self.limits.members} ({ENV_MAX_MEMBERS}); refused without "
                          "unpacking it")

    def _read_members(self) -> tuple[Member, ...]:
        infos = self._zip.infolist()
        lim = self.limits
        if len(infos) > lim.members:
            raise self._too_many(len(infos))
        members, total = [], 0
        for info in infos:
            m = Member(info.filename, self._safe_parts(info.filename), info.file_size,
                       info.compress_size, info.CRC, tuple(info.date_time), info.is_dir())
            if m.size > lim.member:
                raise LimitError(f"{self.where}: member {m.name!r} unpacks to {human(m.size)}, "
                                 f"more than the limit of {human(lim.member)} per member "
                                 f"({ENV_MAX_MEMBER_BYTES}); refused without unpacking it")
            total += m.size
            if total > lim.total:
                raise self.total_error(sum(x.file_size for x in infos))
            members.append(m)
        return tuple(members)

    def total_error(self, total: int, what: str = "") -> LimitError:
        """The refusal of ``total`` uncompressed bytes (``what``: e.g. ", with the FMUs it
        holds")."""
        return LimitError(f"{self.where}: unpacks to {human(total)} in all{what}, more than the "
                          f"limit of {human(self.limits.total)} ({ENV_MAX_BYTES}); refused "
                          "without unpacking it")

    def _safe_parts(self, name: str) -> tuple[str, ...]:
        """The path of member ``name`` below the target; refuses one that would leave it."""
        p = PurePosixPath(name)
        if (p.is_absolute() or ".." in p.parts or "\\" in name or ":" in name
                or "\x00" in name):
            raise InputError(f"{self.where}: unsafe member name {name!r} in archive")
        return tuple(x for x in p.parts if x not in ("", "."))

    def check_nested(self, suffix: str = ".fmu") -> None:
        """Check the member archives whose names end with ``suffix`` (the FMUs of an SSP) like
        this one, before anything is unpacked, and this archive's total with theirs.

        A stored member (how the project packs its FMUs) is read in place (:class:`_Window`);
        a compressed one through :mod:`zipfile` (within this archive's limits). Measured on the
        project's SSP: 8 ms in place, 97 ms through ``ZipFile.open`` (whose seek to the inner
        archive's end record reads each FMU through), per process start. A member that is not a
        readable zip is left to be reported when it is used.

        Raises
        ------
        InputError, LimitError
        """
        total = self.total
        for m in self.files:
            if not m.name.lower().endswith(suffix):
                continue
            try:
                inner = self._open_member(m)
            except InputError:
                raise
            except (zipfile.BadZipFile, EOFError, ValueError, OSError):
                continue  # not a zip: reported as corrupt where it is opened
            with inner:
                total += inner.total
        if total > self.limits.total:
            raise self.total_error(total, ", with the FMUs it holds")

    def _open_member(self, m: Member) -> Archive:
        where = f"{self.where}: {m.name}"
        info = self._zip.getinfo(m.name)
        if info.compress_type == zipfile.ZIP_STORED and hasattr(self._file, "fileno"):
            start = stored_data_offset(self._file.fileno(), info.header_offset)
            if start is not None:
                window = io.BufferedReader(_Window(self._file.fileno(), start, m.size))
                return Archive._inner(window, m.size, where, self.limits)
        return Archive._inner(self._zip.open(m.name), m.size, where, self.limits)

    def extract(self, target: Path) -> None:
        """Unpack every member into the existing directory ``target``
        (:meth:`zipfile.ZipFile.extract` of each; the names were checked by the constructor).

        :mod:`zipfile` reads each member up to the size its directory declares (within the
        limits) and then checks its CRC-32: a member that inflates to more is refused as damaged
        (``Bad CRC-32``) after at most its declared size was written.

        Raises
        ------
        UnpackWriteError
            Writing failed (``the disk is full`` for ENOSPC / EDQUOT), naming the path.
        zipfile.BadZipFile, EOFError, zlib.error, OSError
            A damaged member (CRC, truncated data) or the archive cannot be read.
        """
        for info, m in zip(self._zip.infolist(), self.members, strict=True):
            try:
                self._zip.extract(info, target)
            except OSError as exc:  # a write names its path; a full disk may not
                if exc.errno in _FULL or (exc.filename is not None
                                          and Path(exc.filename).is_relative_to(target)):
                    raise write_error(exc, self.where,
                                      exc.filename or target.joinpath(*m.parts)) from None
                raise


class _Window(io.RawIOBase):
    """``size`` bytes of the file ``fd`` from ``start``, as a read-only seekable file (``pread``:
    the descriptor's own position is left alone)."""

    def __init__(self, fd: int, start: int, size: int) -> None:
        super().__init__()
        self._fd, self._start, self._size, self._pos = fd, start, size, 0

    def readable(self) -> bool:
        return True

    def seekable(self) -> bool:
        return True

    def tell(self) -> int:
        return self._pos

    def seek(self, offset: int, whence: int = 0) -> int:
        base = (0, self._pos, self._size)[whence]
        self._pos = max(0, min(self._size, base + offset))
        return self._pos

    def readinto(self, buf: Any) -> int:  # a writable buffer
        n = min(len(buf), self._size - self._pos)
        if n <= 0:
            return 0
        data = os.pread(self._fd, n, self._start + self._pos)
        buf[:len(data)] = data
        self._pos += len(data)
        return len(data)


def directory_extent(file: IO[bytes]) -> tuple[int, int]:
    """``(members, bytes)`` of the central directory, as the zip end record of ``file``
    declares them (zip64 included), read without reading the directory itself.

    The one use of :mod:`zipfile`'s private API (``_EndRecData`` and its ``_ECD_*`` indices):
    the standard library has no public reader of the end record alone, and
    :class:`zipfile.ZipFile` reads the whole directory into memory, which is what the member
    limit must be checked before. ``tests/cosim/test_unpack_cache.py`` fails on a Python whose
    :mod:`zipfile` no longer has them.

    Raises
    ------
    zipfile.BadZipFile
        No end record: not a zip file.
    """
    zf: Any = zipfile  # private names, not in the stubs
    end = zf._EndRecData(file)  # the end record only (64 KiB at most)
    if end is None:
        raise zipfile.BadZipFile("File is not a zip file")
    return int(end[zf._ECD_ENTRIES_TOTAL]), int(end[zf._ECD_SIZE])


def stored_data_offset(fd: int, header_offset: int) -> int | None:
    """Where the data of the member whose local header starts at ``header_offset`` of the file
    ``fd`` begin (the header's fixed part, name and extra field skipped; APPNOTE.TXT 4.3.7);
    ``None`` if no local header is there."""
    header = os.pread(fd, _LOCAL_HEADER.size, header_offset)
    if len(header) != _LOCAL_HEADER.size or not header.startswith(_LOCAL_HEADER_SIGNATURE):
        return None
    *_, name_length, extra_length = _LOCAL_HEADER.unpack(header)
    return int(header_offset + _LOCAL_HEADER.size + name_length + extra_length)


def write_error(exc: OSError, where: str, path: Path | str) -> UnpackWriteError:
    """The one-line report of a failed write while unpacking ``where`` (a full disk says so,
    and every report names the path)."""
    why = exc.strerror or str(exc)
    if exc.errno in _FULL:
        return UnpackWriteError(f"{where}: cannot unpack it: the disk is full ({why}) while "
                                f"writing {path}")
    return UnpackWriteError(f"{where}: cannot unpack it: {why} ({path})")
