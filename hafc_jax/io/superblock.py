"""The HDF5 superblock of a results file, read (and its status flags cleared) without libhdf5.

A results file is written with ``libver="latest"``: superblock version 3 at offset 0
(HDF5 File Format Specification, section II.A, "Superblock version 2 and 3")::

    0   signature  \\x89HDF\\r\\n\\x1a\\n          8 bytes
    8   version (2 or 3)                       1
    9   size of offsets O, 10 size of lengths  1 + 1
    11  file consistency flags                 1   bit 0: open for writing, bit 2: SWMR writing
    12  base address, superblock extension address, end-of-file address, root object header
        address                                4 x O
    12 + 4 O  checksum (Jenkins lookup3 over everything before it)   4

A writer that dies (SIGKILL, the OOM killer, a pre-empted job) leaves the flags set, and
libhdf5 then refuses to open the file for writing (and, but in SWMR mode, for reading). The
sweep clears them itself (what HDF5's ``h5clear -s`` does) once it has made sure that no live
process is writing (:mod:`hafc_jax.io.lock`). The end-of-file address tells the readers how
big the file must at least be: a shorter file is truncated, and reading it is refused instead
of letting libhdf5 retry its damaged metadata for minutes (the SWMR reader's retries).
"""

from __future__ import annotations

import os
import struct
from dataclasses import dataclass
from pathlib import Path

SIGNATURE = b"\x89HDF\r\n\x1a\n"
FLAG_WRITE = 0x01
FLAG_SWMR_WRITE = 0x04
_M = 0xFFFFFFFF


class SuperblockError(ValueError):
    """Not an HDF5 file we can read the superblock of (one line)."""


def _rot(x: int, k: int) -> int:
    return ((x << k) | (x >> (32 - k))) & _M


def lookup3(data: bytes, initval: int = 0) -> int:
    """Bob Jenkins' lookup3 ``hashlittle``, as HDF5's ``H5_checksum_lookup3``."""
    n = len(data)
    a = b = c = (0xDEADBEEF + n + initval) & _M
    i = 0
    while n > 12:
        a = (a + int.from_bytes(data[i : i + 4], "little")) & _M
        b = (b + int.from_bytes(data[i + 4 : i + 8], "little")) & _M
        c = (c + int.from_bytes(data[i + 8 : i + 12], "little")) & _M
        a = (a - c) & _M
        a ^= _rot(c, 4)
        c = (c + b) & _M
        b = (b - a) & _M
        b ^= _rot(a, 6)
        a = (a + c) & _M
        c = (c - b) & _M
        c ^= _rot(b, 8)
        b = (b + a) & _M
        a = (a - c) & _M
        a ^= _rot(c, 16)
        c = (c + b) & _M
        b = (b - a) & _M
        b ^= _rot(a, 19)
        a = (a + c) & _M
        c = (c - b) & _M
        c ^= _rot(b, 4)
        b = (b + a) & _M
        n -= 12
        i += 12
    if n == 0:
        return c
    tail = data[i:] + bytes(12 - n)  # the missing bytes add nothing
    a = (a + int.from_bytes(tail[0:4], "little")) & _M
    b = (b + int.from_bytes(tail[4:8], "little")) & _M
    c = (c + int.from_bytes(tail[8:12], "little")) & _M
    c ^= b
    c = (c - _rot(b, 14)) & _M
    a ^= c
    a = (a - _rot(c, 11)) & _M
    b ^= a
    b = (b - _rot(a, 25)) & _M
    c ^= b
    c = (c - _rot(b, 16)) & _M
    a ^= c
    a = (a - _rot(c, 4)) & _M
    b ^= a
    b = (b - _rot(a, 14)) & _M
    c ^= b
    c = (c - _rot(b, 24)) & _M
    return c


@dataclass(frozen=True)
class Superblock:
    version: int
    flags: int  # file consistency flags (versions 2, 3); 0 for older superblocks
    eof_address: int | None  # end-of-file address (bytes the file must at least hold)
    file_size: int
    checksum_ok: bool

    @property
    def open_for_writing(self) -> bool:
        return bool(self.flags & (FLAG_WRITE | FLAG_SWMR_WRITE))

    @property
    def truncated(self) -> bool:
        return self.eof_address is not None and self.file_size < self.eof_address


def _layout(head: bytes) -> tuple[int, int]:
    """(offset of the checksum, size of offsets) of a version 2/3 superblock."""
    size_off = head[9]
    if size_off not in (2, 4, 8, 16):
        raise SuperblockError(f"size of offsets {size_off} is not 2, 4, 8 or 16")
    return 12 + 4 * size_off, size_off


def read_superblock(path: str | Path) -> Superblock:
    """The superblock at offset 0 (results files have no user block)."""
    path = Path(path)
    with open(path, "rb") as fh:
        head = fh.read(12 + 4 * 16 + 4)
        size = os.fstat(fh.fileno()).st_size
    if len(head) < 9 or head[:8] != SIGNATURE:
        raise SuperblockError("no HDF5 signature at the start of the file")
    version = head[8]
    if version not in (2, 3):  # version 0/1 superblocks keep no flags nor a checksum
        return Superblock(version, 0, None, size, True)
    if len(head) < 12:
        raise SuperblockError("the superblock is cut short")
    at, size_off = _layout(head)
    if len(head) < at + 4:
        raise SuperblockError("the superblock is cut short")
    eof = int.from_bytes(head[12 + 2 * size_off : 12 + 3 * size_off], "little")
    stored = struct.unpack("<I", head[at : at + 4])[0]
    return Superblock(version, head[11], eof, size, stored == lookup3(head[:at]))


def clear_status_flags(path: str | Path) -> bool:
    """Clear the file consistency flags a dead writer left (``h5clear -s``); True if they were
    set. The caller must hold the file's writer lock (no live writer may have it open)."""
    path = Path(path)
    with open(path, "r+b") as fh:
        head = fh.read(12 + 4 * 16 + 4)
        if head[:8] != SIGNATURE or len(head) < 12 or head[8] not in (2, 3):
            return False
        if head[11] == 0:
            return False
        at, _ = _layout(head)
        stored = struct.unpack("<I", head[at : at + 4])[0]
        if stored != lookup3(head[:at]):
            raise SuperblockError("the superblock's checksum is wrong (the file is damaged)")
        new = head[:11] + b"\x00" + head[12:at]
        fh.seek(0)
        fh.write(new + struct.pack("<I", lookup3(new)))
        fh.flush()
        os.fsync(fh.fileno())
    return True
