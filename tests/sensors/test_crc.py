import zlib

import numpy as np
import pytest

from sensors import crc


def _sectors(n, n_bad, seed=0):
    rng = np.random.default_rng(seed)
    s = rng.integers(0, 256, (n, 512), dtype=np.uint8)
    c = np.array([zlib.crc32(r[:508].tobytes()) for r in s], dtype="<u4")
    s[:, 508:] = c.view(np.uint8).reshape(n, 4)
    bad = rng.choice(n, n_bad, replace=False)
    s[bad, rng.integers(0, 512, n_bad)] ^= np.uint8(0x10)
    truth = np.ones(n, bool)
    truth[bad] = False
    return s, truth


@pytest.mark.parametrize("fn", [crc.sector_crc_ok_loop, crc.sector_crc_ok])
@pytest.mark.parametrize("n,n_bad", [(0, 0), (1, 0), (1, 1), (17, 3), (5000, 0), (5000, 1), (9000, 200)])
def test_crc_implementations_agree_with_zlib(fn, n, n_bad):
    s, truth = _sectors(n, n_bad)
    assert np.array_equal(fn(s), truth)


def _crc32_bitwise(data: bytes) -> int:
    """CRC-32 (reflected, polynomial 0xEDB88320) bit by bit: an implementation independent of zlib."""
    c = 0xFFFFFFFF
    for byte in data:
        c ^= byte
        for _ in range(8):
            c = (c >> 1) ^ 0xEDB88320 if c & 1 else c >> 1
    return c ^ 0xFFFFFFFF


def test_zlib_crc_is_the_format_crc():
    # the format's CRC-32 (docs/sd-card-format.md) is the IEEE one that zlib computes
    s, _ = _sectors(3, 0, seed=3)
    for r in s:
        assert _crc32_bitwise(r[:508].tobytes()) == zlib.crc32(r[:508].tobytes()) == int(r[508:].view("<u4")[0])
    assert crc.crc32_bytes(b"123456789") == _crc32_bitwise(b"123456789") == 0xCBF43926


def test_run_check_catches_identical_damage_in_many_sectors():
    # identical sectors with identical damage must not cancel in the whole-run check
    s = np.tile(np.frombuffer(crc._VALID_SECTOR, np.uint8), (6000, 1)).copy()
    s[[10, 4106, 5000], 7] ^= 1
    ok = crc.sector_crc_ok(s)
    assert np.flatnonzero(~ok).tolist() == [10, 4106, 5000]


def test_shape_checked():
    with pytest.raises(ValueError):
        crc.sector_crc_ok(np.zeros((3, 511), np.uint8))


def test_default_check_with_the_zlib_fallback(monkeypatch):
    """Without isal the reader falls back to zlib's CRC-32 and finds the same bad sectors."""
    assert crc._fast_crc32(b"ropeway", 7) == zlib.crc32(b"ropeway", 7)
    monkeypatch.setattr(crc, "_fast_crc32", zlib.crc32)
    crc._expected_run_crc.cache_clear()
    try:
        s, truth = _sectors(3000, 5, seed=4)
        assert np.array_equal(crc.sector_crc_ok(s), truth)
    finally:
        crc._expected_run_crc.cache_clear()
