import warnings

import numpy as np
import pytest

from sensors import read_card, read_dump
from sensors.format import DEFAULT_ACC_SCALE, DEFAULT_GYRO_SCALE, DEFAULT_TEMP_SCALE, HEADER_DTYPE, SECTOR
from sensors.synthetic import random_counts, small_placements
from sensors.writer import CardSpec, write_card, write_card_counts, write_dump


def test_counts_round_trip_bit_exact_with_rollover(tmp_path):
    counts = random_counts(10_000, seed=1)
    lay = write_card_counts(tmp_path / "S05", 5, counts, file_max_bytes=512 * 50, first_sample=123)
    files = sorted((tmp_path / "S05").glob("LOG*.BIN"))
    assert len(files) == len(lay.files) == -(-len(lay.blocks) // 49) > 1
    assert all(f.stat().st_size <= 512 * 50 for f in files)
    r = read_card(tmp_path / "S05")
    assert r.faults == []
    assert r.first_sample == 123 and r.n_samples == 10_000 and r.valid.all()
    assert np.array_equal(r.counts.T, counts)
    assert not r.saturated.any()
    # header fields as specified
    h = np.fromfile(files[1], dtype=HEADER_DTYPE, count=1)[0]
    assert bytes(h["magic"]) == b"IMUL" and h["version"] == 1 and h["sensor_id"] == 5 and h["file_number"] == 1
    assert h["first_sample"] == 123 + 49 * 35 and h["sample_rate_hz"] == 1000


def test_default_64mib_files(tmp_path):
    counts = random_counts(2000, seed=2)
    lay = write_card_counts(tmp_path / "S01", 1, counts)
    assert len(lay.files) == 1
    assert (tmp_path / "S01" / "LOG00000.BIN").stat().st_size == SECTOR * (1 + -(-2000 // 35))


def test_physical_round_trip_to_si(tmp_path):
    rng = np.random.default_rng(0)
    n = 3000
    acc = rng.normal(0, 20, (3, n))
    gyro = rng.normal(0, 5, (3, n))
    temp = rng.uniform(-20, 40, n)
    write_card(tmp_path / "S02", 2, acc, gyro, temp)
    r = read_card(tmp_path / "S02")
    assert np.max(np.abs(r.acc() - acc)) <= 0.5 * DEFAULT_ACC_SCALE * 1.0001
    assert np.max(np.abs(r.gyro() - gyro)) <= 0.5 * DEFAULT_GYRO_SCALE * 1.0001
    assert np.max(np.abs(r.temperature() - temp)) <= 0.5 * DEFAULT_TEMP_SCALE * 1.0001
    assert DEFAULT_ACC_SCALE == pytest.approx(16 * 9.80665 / 32768, rel=1e-6)


def test_full_scale_values_are_flagged_saturated(tmp_path):
    n = 700
    acc = np.zeros((3, n))
    acc[2] = 9.81
    acc[0, 100] = 200.0  # beyond +-16 g: clipped, its block flagged
    write_card(tmp_path / "S01", 1, acc, np.zeros((3, n)), np.full(n, 20.0))
    r = read_card(tmp_path / "S01")
    assert r.acc_saturated[70:105].all() and not r.acc_saturated[:70].any() and not r.acc_saturated[105:].any()
    assert [f.kind for f in r.faults] == ["saturation"]
    assert (r.faults[0].first_sample, r.faults[0].last_sample) == (70, 104)


def test_write_dump_and_read_dump(tmp_path):
    pls = small_placements((1, 2))
    cards = [CardSpec(p.id, counts=random_counts(800, seed=p.id)) for p in pls]
    write_dump(tmp_path, cards, pls)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        d = read_dump(tmp_path)
    assert d.sensor_ids == [1, 2] and d.faults == []
    assert d.manifest.sensor(2).at == ("A1",)
    assert np.array_equal(d.recordings[2].counts.T, cards[1].counts)
    assert d.cards is d.recordings


def test_a_turned_card_reads_its_two_axes_negated(tmp_path):
    """``turn_card``: a logger turned 180 deg about y reads x and z negated (accelerometer and gyroscope), y and
    the temperature as written; a block with a bad CRC is left as it was, and reported as before."""
    from sensors.writer import CorruptBlock, turn_card

    counts = random_counts(3000, seed=3)
    counts[0, 10] = -32768
    write_card_counts(tmp_path / "S02", 2, counts, file_max_bytes=512 * 40, faults=[CorruptBlock(5)])
    before = read_card(tmp_path / "S02")
    n_blocks = -(-3000 // 35)
    assert turn_card(tmp_path / "S02", "zx") == n_blocks - 1
    after = read_card(tmp_path / "S02")
    assert [(f.kind, f.file, f.offset) for f in after.faults] == [(f.kind, f.file, f.offset) for f in before.faults]
    assert np.array_equal(after.valid, before.valid) and not after.valid.all()
    want = counts.T.astype(np.int32)
    want[:, [0, 2, 3, 5]] *= -1
    want = np.clip(want, -32768, 32767)
    assert after.counts[10, 0] == 32767
    assert np.array_equal(after.counts[after.valid], want[after.valid])
    with pytest.raises(ValueError, match="two different sensor axes"):
        turn_card(tmp_path / "S02", "xx")
