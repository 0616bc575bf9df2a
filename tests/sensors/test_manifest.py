from pathlib import Path

import pytest

from sensors import ManifestError, load_manifest, parse_manifest, read_dump
from sensors.manifest import find_key_line, manifest_text, paper_layout
from sensors.synthetic import random_counts, small_placements
from sensors.writer import CardSpec, write_dump

EXAMPLE = Path(__file__).resolve().parents[2] / "docs" / "campaign.example.toml"


@pytest.fixture
def text():
    return manifest_text(paper_layout(), name="paper-layout-example", cable_speed_m_s=5.0, cabin_spacing_m=102.0)


def test_paper_example_parses_and_matches_layout():
    c = load_manifest(EXAMPLE)
    assert c.sensors == paper_layout()
    assert c.acquisition.name == "paper-layout-example" and c.acquisition.cable_speed_m_s == 5.0
    assert c.scales.length_m == 4.13 and c.scales.time_s == 0.01157
    assert c.sensor(14).axis_normal == "+y" and c.sensor(1).fraction == 0.5 and c.sensor(7).fraction == 0.0


def test_manifest_text_round_trips(text):
    c = parse_manifest(text)
    assert c.sensors == paper_layout() and c.acquisition.cabin_spacing_m == 102.0


def _err(text):
    with pytest.raises(ManifestError) as ei:
        parse_manifest(text, "campaign.toml")
    return ei.value


def _line_of(text, needle, nth=0):
    hits = [i + 1 for i, ln in enumerate(text.splitlines()) if needle in ln]
    return hits[nth]


def test_unknown_key_named_with_line(text):
    bad = text.replace('axis_along = "+y"', 'axis_alog = "+y"', 1)
    e = _err(bad)
    assert e.key == "sensor[0].axis_alog" and e.line == _line_of(bad, "axis_alog")
    assert "axis_alog" in str(e) and f":{e.line}:" in str(e)


def test_unknown_top_level_and_section_keys(text):
    e = _err(text.replace("version = 1", "version = 1\ncolour = 3"))
    assert e.key == "colour" and e.line == 2
    e = _err(text.replace("[scales]", "[scales]\nmass_kg = 3.0"))
    assert e.key == "scales.mass_kg" and e.line == _line_of(text.replace("[scales]", "[scales]\nmass_kg = 3.0"), "mass_kg")


@pytest.mark.parametrize(
    "old,new,key",
    [
        ('id = 5', 'id = "5"', "sensor[4].id"),
        ("length_m = 4.13", "length_m = true", "scales.length_m"),
        ("length_m = 4.13", 'length_m = "4.13"', "scales.length_m"),
        ('at = ["P3", "A2"]', 'at = "P3"', None),  # a single string is accepted as one point
        ("fraction = 0.5", "fraction = [0.5]", "sensor[0].fraction"),
        ("version = 1", "version = 2", "version"),
    ],
)
def test_wrong_types(text, old, new, key):
    bad = text.replace(old, new, 1)
    if key is None:
        with pytest.raises(ManifestError) as ei:
            parse_manifest(bad)
        # one point given where the entry has a fraction: still a precise key
        assert ei.value.key.startswith("sensor[2].")
        return
    e = _err(bad)
    assert e.key == key
    assert e.line == _line_of(bad, new, 0)


@pytest.mark.parametrize(
    "old,new,key",
    [
        ('kind = "operational"', 'kind = "operationnal"', "acquisition.kind"),
        ('direction = "uphill"', 'direction = "up"', "acquisition.direction"),
        ('body = "tower"', 'body = "pylon"', "sensor[10].body"),
        ('axis_normal = "+y"', 'axis_normal = "y"', "sensor[13].axis_normal"),
        ('at = ["TOWER"]', 'at = ["P9"]', "sensor[10].at"),
        ('id = 14', 'id = 15', "sensor[13].id"),
        ('id = 14', 'id = 13', "sensor[13].id"),
        ('axis_along = "+x"\n\n[[sensor]]\nid = 12', 'axis_along = "-z"\n\n[[sensor]]\nid = 12', "sensor[10].axis_along"),
    ],
)
def test_bad_enums_and_values(text, old, new, key):
    assert old in text
    bad = text.replace(old, new, 1)
    e = _err(bad)
    assert e.key == key
    assert e.line is not None and e.line == find_key_line(bad, key)


def test_toml_syntax_error_has_line(text):
    e = _err(text.replace("[scales]", "[scales"))
    assert "not valid TOML" in str(e) and e.line is not None


def test_missing_keys(text):
    e = _err(text.replace('name = "paper-layout-example"\n', ""))
    assert e.key == "acquisition" and "name" in str(e)
    e = _err(text.replace('body = "cabin"\n', "", 1))
    assert e.key == "sensor[11]" and "body" in str(e) and e.line == _line_of(text, "[[sensor]]", 11)


def test_missing_file():
    with pytest.raises(ManifestError, match="not found"):
        load_manifest("/nonexistent/campaign.toml")


def test_sensor_not_on_cards(tmp_path):
    pls = small_placements((1, 2, 3))
    write_dump(tmp_path, [CardSpec(p.id, counts=random_counts(100, p.id)) for p in pls[:2]], pls)
    with pytest.raises(ManifestError) as ei:
        read_dump(tmp_path)
    e = ei.value
    assert e.key == "sensor[2].id" and "S03" in str(e)
    assert e.line == _line_of((tmp_path / "campaign.toml").read_text(), "id = 3")


def test_utf8_bom_accepted(tmp_path, text):
    # Windows editors save UTF-8 with a byte-order mark; tomllib alone calls it a syntax error
    p = tmp_path / "campaign.toml"
    p.write_bytes(b"\xef\xbb\xbf" + text.encode("utf-8"))
    assert load_manifest(p) == parse_manifest(text, str(p))
    # and a key error after it still names its line (the mark is not a line)
    p.write_bytes(b"\xef\xbb\xbf" + text.replace('kind = "operational"', 'kind = "bogus"').encode("utf-8"))
    with pytest.raises(ManifestError) as ei:
        load_manifest(p)
    assert ei.value.key == "acquisition.kind" and ei.value.line == _line_of(text, 'kind = "operational"')


def test_utf8_bom_dump_reads(tmp_path):
    pls = small_placements((1, 2))
    write_dump(tmp_path, [CardSpec(p.id, counts=random_counts(100, p.id)) for p in pls], pls)
    m = tmp_path / "campaign.toml"
    m.write_bytes(b"\xef\xbb\xbf" + m.read_bytes())
    assert read_dump(tmp_path).sensor_ids == [1, 2]


def test_with_axes_replaces_the_mounting_of_the_named_loggers_only():
    campaign = parse_manifest(manifest_text(paper_layout()[:3]))
    turned = campaign.with_axes({2: ("-x", "+y")})
    assert turned.sensor(2).axis_normal == "-x" and turned.sensor(2).axis_along == "+y"
    assert turned.sensor(1) == campaign.sensor(1) and turned.sensor(3) == campaign.sensor(3)
    assert turned.acquisition == campaign.acquisition and campaign.sensor(2).axis_normal != "-x"
    with pytest.raises(KeyError, match="9"):
        campaign.with_axes({9: ("-x", "+y")})
    with pytest.raises(ValueError):
        campaign.with_axes({2: ("+x", "-x")})  # parallel axes are no mounting


def test_with_places_exchanges_where_the_named_loggers_sit():
    campaign = parse_manifest(manifest_text(paper_layout()[:3]))
    moved = campaign.with_places({1: 3, 3: 1})
    for a, b in ((1, 3), (3, 1)):
        got, want = moved.sensor(a), campaign.sensor(b)
        assert (got.body, got.at, got.fraction) == (want.body, want.at, want.fraction)
        assert (got.axis_normal, got.axis_along) == (campaign.sensor(a).axis_normal, campaign.sensor(a).axis_along)
    assert moved.sensor(2) == campaign.sensor(2)
    with pytest.raises(ValueError, match="permutation"):
        campaign.with_places({1: 3})
    with pytest.raises(KeyError, match="9"):
        campaign.with_places({1: 9, 9: 1})
