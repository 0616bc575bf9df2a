"""The ``oma model`` commands through typer's CliRunner on a local app."""

import json

import pandas as pd
import pytest
import typer
from typer.testing import CliRunner

from pipelines.commands.model import register

runner = CliRunner()


@pytest.fixture()
def app():
    a = typer.Typer()

    @a.callback()
    def _root() -> None:
        """test root"""

    register(a)
    return a


def test_modes_table(app):
    r = runner.invoke(app, ["model", "modes"])
    assert r.exit_code == 0, r.output
    lines = r.output.strip().splitlines()
    assert lines[0].split()[:3] == ["mode", "frequency_nd", "dominant_group"]
    assert len(lines) == 9
    assert float(lines[1].split()[1]) == pytest.approx(0.060, rel=0.01) and lines[1].split()[2] == "theta_C"


def test_modes_json_with_scales_and_params(app, tmp_path):
    f = tmp_path / "p.toml"
    f.write_text("K_contact = 0.2\n")
    r = runner.invoke(app, ["model", "modes", "--json", "--length-m", "4.13", "--time-s", "0.01157"])
    assert r.exit_code == 0, r.output
    rows = json.loads(r.output)
    assert rows[0]["frequency_hz"] == pytest.approx(rows[0]["frequency_nd"] / 0.01157)
    r2 = runner.invoke(app, ["model", "modes", "--json", "--params", str(f)])
    assert json.loads(r2.output)[3]["frequency_nd"] > rows[3]["frequency_nd"]  # stiffer contact
    bad = tmp_path / "bad.toml"
    bad.write_text("nope = 1\n")
    r3 = runner.invoke(app, ["model", "modes", "--params", str(bad)])
    assert r3.exit_code != 0 and "nope" in r3.output
    r4 = runner.invoke(app, ["model", "modes", "--time-s", "0.01"])
    assert r4.exit_code != 0


def test_simulate_writes_parquet(app, tmp_path):
    out = tmp_path / "tr.parquet"
    r = runner.invoke(app, ["model", "simulate", "--cabins", "1", "--speed", "0.028", "--out", str(out),
                            "--rate", "2", "--tail", "5"])
    assert r.exit_code == 0, r.output
    df = pd.read_parquet(out)
    expected = (["t"] + [f"theta_A{j}" for j in range(1, 5)] + ["theta_B1", "theta_B2", "theta_C",
                "theta_cab", "b_c", "v_tip"] + [f"acc_P{i}" for i in range(1, 9)]
                + [f"acc_A{j}" for j in range(1, 5)] + ["acc_B1", "acc_B2", "acc_C"])
    assert set(expected) <= set(df.columns)
    assert df["t"].iloc[-1] == pytest.approx(2.829 / 0.028 + 5, abs=0.5)
