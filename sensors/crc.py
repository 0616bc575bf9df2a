"""CRC-32 (IEEE 802.3, as ``zlib.crc32``) of many 512-byte sectors at once.

Two interchangeable implementations return the same boolean "CRC is good"
mask for an ``(n_sectors, 512)`` uint8 array whose last four bytes hold the
little-endian CRC-32 of bytes 0..507:

- :func:`sector_crc_ok_loop`: ``zlib.crc32`` per sector in a Python loop
  (~0.4 us/sector on the development machine), the reference;
- :func:`sector_crc_ok` (the one the reader uses): one CRC-32 call (ISA-L's when installed, else zlib's) over a whole run
  of sectors, compared with the value that a run of that many *valid* sectors
  must have, bisecting only the runs that fail.  CRC-32 is affine over GF(2):
  the CRC of a concatenation depends only on the CRCs of the parts and their
  lengths, and every valid sector (data + its own CRC) has the same CRC-32
  residue ``0x2144DF1C``.  Hence a run of ``n`` valid sectors has one
  predictable CRC, whatever the data.  A run with bad sectors matches it only
  if the error polynomials cancel, which for independent errors has
  probability 2**-32 -- the same order as a single bad sector passing its own
  CRC.  Runs of at most ``_LEAF`` sectors are checked one by one, so the
  final verdict on every *reported* bad sector always comes from its own CRC.
  The whole-run call runs in C at memory speed (~2 GB/s) and releases the GIL.
"""

from __future__ import annotations

import zlib

try:  # ISA-L's CRC-32 is the same function as zlib's, about 6x faster (SIMD); zlib is the fallback
    from isal.isal_zlib import crc32 as _fast_crc32
except ImportError:  # pragma: no cover - isal is a dependency, but the reader must not need it
    _fast_crc32 = zlib.crc32
from functools import lru_cache

import numpy as np

SECTOR = 512
_CRC_AT = 508
_LEAF = 16
_FANOUT = 16
_TOP = 4096


def _check_shape(sectors: np.ndarray) -> np.ndarray:
    sectors = np.asarray(sectors)
    if sectors.dtype != np.uint8 or sectors.ndim != 2 or sectors.shape[1] != SECTOR:
        raise ValueError(f"sectors must be a (n, {SECTOR}) uint8 array, got {sectors.dtype} {sectors.shape}")
    return sectors


def _stored_crc(sectors: np.ndarray) -> np.ndarray:
    return np.ascontiguousarray(sectors[:, _CRC_AT:]).view("<u4")[:, 0]


def sector_crc_ok_loop(sectors: np.ndarray) -> np.ndarray:
    """Per-sector check with ``zlib.crc32`` in a Python loop.

    Parameters
    ----------
    sectors : (n, 512) uint8 array

    Returns
    -------
    (n,) bool array, True where the stored CRC matches bytes 0..507.
    """
    sectors = _check_shape(sectors)
    buf = np.ascontiguousarray(sectors)
    if len(buf) == 0:
        return np.ones(0, dtype=bool)
    mv = buf.data.cast("B")  # not memoryview(buf): numpy's stubs give ndarray __buffer__ only from Python 3.12
    computed = np.fromiter(
        (zlib.crc32(mv[i * SECTOR : i * SECTOR + _CRC_AT]) for i in range(len(buf))),
        dtype=np.uint32,
        count=len(buf),
    )
    return computed == _stored_crc(buf)


_VALID_SECTOR = bytes(_CRC_AT) + zlib.crc32(bytes(_CRC_AT)).to_bytes(4, "little")


@lru_cache(maxsize=256)
def _expected_run_crc(n: int) -> int:
    """CRC-32 of ``n`` concatenated valid sectors (independent of their content)."""
    if n == 0:
        return 0
    if n == 1:
        return zlib.crc32(_VALID_SECTOR)
    half = n // 2
    # crc(A + B) is crc(B) continued from crc(A); doubling keeps the cost O(log n) calls
    # of growing size, dominated by the last one.  Cached: chunk sizes repeat.
    return _fast_crc32(_VALID_SECTOR * (n - half), _expected_run_crc(half))


def _run_ok(mv: memoryview, start: int, stop: int) -> bool:
    return _fast_crc32(mv[start * SECTOR : stop * SECTOR]) == _expected_run_crc(stop - start)


def sector_crc_ok(sectors: np.ndarray) -> np.ndarray:
    """Per-sector CRC check: whole-run ``zlib.crc32`` with bisection of failing runs.

    Parameters
    ----------
    sectors : (n, 512) uint8 array (C-contiguous input avoids a copy)

    Returns
    -------
    (n,) bool array, True where the stored CRC matches bytes 0..507.
    """
    sectors = _check_shape(sectors)
    buf = np.ascontiguousarray(sectors)
    n = len(buf)
    ok = np.ones(n, dtype=bool)
    if n == 0:
        return ok
    mv = buf.data.cast("B")  # not memoryview(buf): numpy's stubs give ndarray __buffer__ only from Python 3.12
    # start from fixed-size runs so that one bad sector costs one small re-check
    stack = [(a, min(a + _TOP, n)) for a in range(0, n, _TOP)][::-1]
    while stack:
        a, b = stack.pop()
        if b - a <= _LEAF:
            ok[a:b] = sector_crc_ok_loop(buf[a:b])
            continue
        if _run_ok(mv, a, b):
            continue
        # split a failing run into _FANOUT pieces: with k bad sectors the extra work is
        # O(k * log_FANOUT(n)) CRC calls over shrinking runs, not O(k * n)
        edges = np.linspace(a, b, min(_FANOUT, b - a) + 1).astype(int)
        stack.extend((int(x), int(y)) for x, y in zip(edges[-2::-1], edges[:0:-1]) if y > x)
    return ok


def crc32_bytes(data: bytes | bytearray | memoryview) -> int:
    """Plain CRC-32 of a byte string (``zlib.crc32``)."""
    return zlib.crc32(data)
