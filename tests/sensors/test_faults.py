"""One test per fault kind: exact location (file, byte offset, sample range) and all good samples kept."""

import warnings

import numpy as np
import pytest

from sensors import DumpWarning, Fault, read_card, read_dump
from sensors import writer as w
from sensors.format import HEADER_OFFSETS
from sensors.synthetic import random_counts, small_placements

N = 4000
PER_FILE = 39  # data blocks per file with file_max_bytes = 40 sectors
FMAX = 512 * 40


def _card(tmp_path, faults, sid=3, n=N, first_sample=0):
    counts = random_counts(n, seed=sid)
    lay = w.write_card_counts(tmp_path / f"S{sid:02d}", sid, counts, file_max_bytes=FMAX, faults=faults,
                              first_sample=first_sample)
    return counts, lay, read_card(tmp_path / f"S{sid:02d}")


def _assert_kept(counts, rec, lost_ranges, first_sample=0):
    """Every sample outside ``lost_ranges`` (inclusive) is present and bit-exact; the lost ones are masked."""
    expect = np.ones(counts.shape[1], bool)
    for a, b in lost_ranges:
        expect[a - first_sample : b - first_sample + 1] = False
    got = np.zeros(counts.shape[1], bool)
    lo = rec.first_sample - first_sample
    got[lo : lo + rec.n_samples] = rec.valid[: counts.shape[1] - lo]
    assert np.array_equal(got, expect)
    idx = np.flatnonzero(expect)
    assert np.array_equal(rec.counts[idx - lo].T, counts[:, idx])


def _only(rec, kind):
    fs = [f for f in rec.faults if f.kind == kind]
    others = [f for f in rec.faults if f.kind != kind]
    assert others == [], others
    return fs


def test_bad_crc(tmp_path):
    counts, lay, rec = _card(tmp_path, [w.CorruptBlock(50)])
    (f,) = _only(rec, "bad_crc")
    assert (f.sensor, f.file, f.offset) == (3, "S03/LOG00001.BIN", 512 + 512 * (50 - PER_FILE))
    assert (f.file, f.offset) == lay.block_location(50)
    assert (f.first_sample, f.last_sample) == (50 * 35, 51 * 35 - 1)
    _assert_kept(counts, rec, [(1750, 1784)])


def test_two_adjacent_bad_blocks_are_one_fault(tmp_path):
    counts, lay, rec = _card(tmp_path, [w.CorruptBlock(5), w.CorruptBlock(6, byte=3)])
    (f,) = _only(rec, "bad_crc")
    assert f.offset == 512 + 5 * 512 and (f.first_sample, f.last_sample) == (175, 244)
    _assert_kept(counts, rec, [(175, 244)])


def test_unwritten_interior(tmp_path):
    counts, lay, rec = _card(tmp_path, [w.UnwrittenBlocks(80, count=3, fill=0xFF)])
    (f,) = _only(rec, "unwritten")
    assert (f.file, f.offset) == ("S03/LOG00002.BIN", 512 + 512 * 2)
    assert (f.first_sample, f.last_sample) == (80 * 35, 83 * 35 - 1)
    _assert_kept(counts, rec, [(2800, 2904)])


@pytest.mark.parametrize("unwritten,fill", [(0, 0), (4, 0x00), (2, 0xFF)])
def test_truncated(tmp_path, unwritten, fill):
    counts, lay, rec = _card(tmp_path, [w.Truncate(100, partial_bytes=123, unwritten=unwritten, fill=fill)])
    (f,) = _only(rec, "truncated")
    assert f.file == "S03/LOG00002.BIN"
    assert f.offset == 512 + 512 * (100 - 2 * PER_FILE)
    assert f.first_sample is None and f.last_sample is None
    assert rec.last_sample == 100 * 35 - 1
    _assert_kept(counts, rec, [(3500, N - 1)])
    assert not (tmp_path / "S03" / "LOG00003.BIN").exists()


def test_file_shorter_than_header_is_truncated(tmp_path):
    counts, lay, rec0 = _card(tmp_path, [w.Truncate(2 * PER_FILE, partial_bytes=0)])
    p = tmp_path / "S03" / "LOG00002.BIN"
    p.write_bytes(p.read_bytes()[:200])
    rec = read_card(tmp_path / "S03")
    (f,) = _only(rec, "truncated")
    assert (f.file, f.offset, f.first_sample) == ("S03/LOG00002.BIN", 0, None)
    _assert_kept(counts, rec, [(2 * PER_FILE * 35, N - 1)])


def test_fifo_gap(tmp_path):
    counts, lay, rec = _card(tmp_path, [w.FifoGap(1000, 77)])
    (f,) = _only(rec, "gap")
    # block 28 holds 980..999 (short), block 29 starts at 1077 with the FIFO flag
    assert lay.block_samples(28) == (980, 999) and lay.block_samples(29)[0] == 1077
    assert (f.file, f.offset) == lay.block_location(29) == ("S03/LOG00000.BIN", 512 + 29 * 512)
    assert (f.first_sample, f.last_sample) == (1000, 1076)
    assert "FIFO" in f.message
    _assert_kept(counts, rec, [(1000, 1076)])


def test_saturation_flag_keeps_data(tmp_path):
    counts, lay, rec = _card(tmp_path, [w.Saturate(40, acc=True, gyro=True), w.Saturate(41, acc=False, gyro=True)])
    (f,) = _only(rec, "saturation")
    assert (f.file, f.offset) == ("S03/LOG00001.BIN", 512 + 512)
    assert (f.first_sample, f.last_sample) == (1400, 1469)
    assert rec.acc_saturated[1400:1435].all() and not rec.acc_saturated[1435:].any()
    assert rec.gyro_saturated[1400:1470].all() and rec.gyro_saturated.sum() == 70
    _assert_kept(counts, rec, [])


@pytest.mark.parametrize("what,offset", [("magic", 0), ("version", 4), ("crc", 508)])
def test_bad_header(tmp_path, what, offset):
    counts, lay, rec = _card(tmp_path, [w.BadHeader(file=1, what=what)])
    (f,) = _only(rec, "bad_header")
    assert (f.file, f.offset) == ("S03/LOG00001.BIN", offset)
    if what == "crc":
        # blocks carry their own CRC: nothing lost, scales borrowed from a good header
        _assert_kept(counts, rec, [])
    else:
        # foreign / unknown-format file ignored, everything else kept
        _assert_kept(counts, rec, [(PER_FILE * 35, 2 * PER_FILE * 35 - 1)])


def test_sensor_id_mismatch(tmp_path):
    counts, lay, rec = _card(tmp_path, [w.WrongSensorId(file=0, sensor_id=7)])
    (f,) = _only(rec, "sensor_id_mismatch")
    assert (f.sensor, f.file, f.offset) == (3, "S03/LOG00000.BIN", HEADER_OFFSETS["sensor_id"]) == (3, "S03/LOG00000.BIN", 6)
    assert "7" in f.message
    _assert_kept(counts, rec, [])


def test_cards_in_one_another_s_folders_are_read_as_their_headers_say(tmp_path):
    """S01 <-> S02 and S03 -> S04 -> S05 -> S03 copied into the wrong folders: each card read as the sensor its
    headers name, a ``sensor_id_mismatch`` fault naming both folders. S06's card alone naming sensor 7 (whose
    folder holds its own card) stays under S06."""
    import shutil

    from sensors import paper_layout

    pls = paper_layout()[:7]
    written = {p.id: random_counts(700, seed=p.id) for p in pls}
    w.write_dump(tmp_path, [w.CardSpec(p.id, counts=written[p.id],
                                       options={"faults": [w.WrongSensorId(0, 7)]} if p.id == 6 else {})
                            for p in pls], pls)
    for a, b in ((1, 2), (3, 4), (3, 5)):  # two swaps of S03 make the cycle 3 -> 4 -> 5 -> 3
        shutil.move(tmp_path / f"S{a:02d}", tmp_path / "tmp")
        shutil.move(tmp_path / f"S{b:02d}", tmp_path / f"S{a:02d}")
        shutil.move(tmp_path / "tmp", tmp_path / f"S{b:02d}")
    with pytest.warns(DumpWarning, match="sensor_id_mismatch: 6"):
        d = read_dump(tmp_path)
    for s in range(1, 8):
        assert np.array_equal(d.recordings[s].counts.T, written[s]), s
    held = {f.sensor: f for f in d.faults if f.kind == "sensor_id_mismatch"}
    assert set(held) == {1, 2, 3, 4, 5, 6}
    assert held[1].file == "S02/LOG00000.BIN" and held[1].offset == HEADER_OFFSETS["sensor_id"]
    assert "in folder S02" in held[1].message and "card of sensor 2 is in folder S01" in held[1].message
    assert held[3].file == "S04/LOG00000.BIN" and "card of sensor 4 is in folder S05" in held[3].message
    assert "read as sensor 3" in held[3].message
    assert held[6].file == "S06/LOG00000.BIN" and "data kept under S06" in held[6].message
    assert np.array_equal(d.recordings[7].counts.T, written[7]) and not d.recordings[7].faults


def test_missing_file(tmp_path):
    counts, lay, rec = _card(tmp_path, [w.MissingFile(1)])
    (f,) = _only(rec, "file_sequence")
    assert (f.file, f.offset) == ("S03/LOG00001.BIN", None)
    assert (f.first_sample, f.last_sample) == (PER_FILE * 35, 2 * PER_FILE * 35 - 1)
    _assert_kept(counts, rec, [(PER_FILE * 35, 2 * PER_FILE * 35 - 1)])


def test_duplicated_file_number(tmp_path):
    counts, lay, rec = _card(tmp_path, [w.DuplicateFileNumber(file=2, number=1)])
    fs = _only(rec, "file_sequence")
    assert {(f.file, f.offset) for f in fs} == {("S03/LOG00001.BIN", 12), ("S03/LOG00002.BIN", 12)}
    _assert_kept(counts, rec, [])


def _dump(tmp_path, faults_by_sensor, n=1500, **opts):
    pls = small_placements((1, 2, 3))
    cards = [w.CardSpec(p.id, counts=random_counts(n, p.id), options=dict(file_max_bytes=FMAX, faults=faults_by_sensor.get(p.id, ()), **opts))
             for p in pls]
    w.write_dump(tmp_path, cards, pls)
    return cards


def test_beacon_mismatch_across_cards(tmp_path):
    cards = _dump(tmp_path, {2: [w.WrongBeacon(file=0, start_beacon_us=w.DEFAULT_BEACON_US + 2_000_000)]})
    with pytest.warns(DumpWarning, match="beacon_mismatch"):
        d = read_dump(tmp_path)
    (f,) = d.faults
    assert (f.kind, f.sensor, f.file, f.offset) == ("beacon_mismatch", 2, "S02/LOG00000.BIN", 16)
    assert (f.first_sample, f.last_sample) == (0, PER_FILE * 35 - 1)
    assert d.start_beacon_us == w.DEFAULT_BEACON_US
    assert np.array_equal(d.recordings[2].counts.T, cards[1].counts)


def test_fault_warning_summary_and_dicts(tmp_path):
    _dump(tmp_path, {1: [w.CorruptBlock(3)], 3: [w.FifoGap(500, 10)]})
    with warnings.catch_warnings(record=True) as rec:
        warnings.simplefilter("always")
        d = read_dump(tmp_path)
    msgs = [str(x.message) for x in rec if issubclass(x.category, DumpWarning)]
    assert len(msgs) == 1 and "2 fault(s)" in msgs[0] and "bad_crc: 1" in msgs[0] and "gap: 1" in msgs[0]
    assert {f.kind for f in d.faults} == {"bad_crc", "gap"}
    dct = d.faults[0].to_dict()
    assert set(dct) == {"sensor", "file", "offset", "kind", "first_sample", "last_sample", "message"}


def test_fault_dataclass_checks():
    with pytest.raises(ValueError):
        Fault(1, "S01/LOG00000.BIN", 0, "nonsense", None, None, "")
    with pytest.raises(ValueError):
        Fault(1, "S01/LOG00000.BIN", 0, "gap", 5, None, "")
    with pytest.raises(ValueError):
        Fault(1, "S01/LOG00000.BIN", 0, "gap", 5, 4, "")


def test_out_of_sequence_block_is_set_aside(tmp_path):
    counts, lay, rec0 = _card(tmp_path, [])
    p = tmp_path / "S03" / "LOG00000.BIN"
    buf = bytearray(p.read_bytes())
    # a valid block copied over block 20 (a duplicated sector, CRC valid): block 20's samples are lost
    buf[512 + 20 * 512 : 512 + 21 * 512] = buf[512 + 5 * 512 : 512 + 6 * 512]
    p.write_bytes(bytes(buf))
    rec = read_card(tmp_path / "S03")
    (f,) = _only(rec, "gap")
    assert (f.file, f.offset, f.first_sample, f.last_sample) == ("S03/LOG00000.BIN", 512 + 20 * 512, 700, 734)
    assert "out of sequence" in f.message
    _assert_kept(counts, rec, [(700, 734)])


def test_jumps_found_across_the_chunks_of_a_long_card(tmp_path, monkeypatch):
    """Long cards are checked for index jumps a chunk of block pairs at a time: the same faults as at once."""
    import sensors.reader as reader

    faults = [w.FifoGap(1000, 77), w.FifoGap(2100, 5), w.FifoGap(3300, 40)]
    counts, lay, whole = _card(tmp_path, faults)
    monkeypatch.setattr(reader, "_PAIRS_PER_CHUNK", 3)  # pairs straddle chunk edges all along the card
    chunked = read_card(tmp_path / "S03")
    assert [str(f) for f in chunked.faults] == [str(f) for f in whole.faults]
    assert len([f for f in chunked.faults if f.kind == "gap"]) == 3
    _assert_kept(counts, chunked, [(1000, 1076), (2100, 2104), (3300, 3339)])
