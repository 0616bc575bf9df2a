import json
from pathlib import Path

from typer.testing import CliRunner

from pipelines.cli import app

SAMPLE = Path(__file__).resolve().parents[2] / "sample_data" / "tower5-uphill"


def test_ingest_sample_dump_uses_the_model_inclination(tmp_path):
    """Without --battery-inclination-deg the battery is taken at the model's phi_R (uphill: negative),
    so what remains of each logger's orientation is its small mounting misalignment."""
    res = CliRunner().invoke(app, ["ingest", str(SAMPLE), "--out", str(tmp_path)])
    assert res.exit_code == 0, res.output
    report = json.loads((tmp_path / "ingest_report.json").read_text())
    truth = json.loads((SAMPLE / "truth.json").read_text())
    assert {(f["sensor"], f["kind"]) for f in report["faults"]} == {(3, "bad_crc"), (7, "gap"), (14, "truncated")}
    for s in report["sensors"]:
        # the misalignment is the gravity-visible part of the true mounting tilt (never more than it)
        assert s["misalignment_deg"] <= truth["tilt_deg"][s["name"]] + 0.1, s["name"]
        assert (tmp_path / s["parquet"]).is_file()
