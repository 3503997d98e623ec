from __future__ import annotations

import json
from pathlib import Path

import typer
from typer.testing import CliRunner

from gridresponder.cli.commands_fusion import register
from gridresponder.errors import InputError
from gridresponder.fusion.features import write_table
from gridresponder.fusion.synthetic import make_synthetic_table, make_synthetic_v2_table


def _app() -> typer.Typer:
    app = typer.Typer()

    @app.callback()
    def _root() -> None:
        """Test root."""

    register(app)
    return app


def test_analyze_json_and_plot(tmp_path: Path) -> None:
    small = make_synthetic_table(n_days=2, physical_shift_pu=0.08, seed=2)  # 144 rows
    data = write_table(small, tmp_path / "t.parquet")
    res = CliRunner().invoke(
        _app(),
        [
            "fusion",
            "analyze",
            "--data",
            str(data),
            "--json",
            "--plot",
            str(tmp_path),
            "--tsne-iter",
            "100",
        ],
    )
    assert res.exit_code == 0, res.output
    out = json.loads(res.stdout)  # one JSON object and nothing else
    assert set(out) >= {"paper", "detectors", "meta", "figure"}
    assert Path(out["figure"]).is_file()
    assert set(out["paper_by_use_case"]) == {"UC1", "UC2"}


def test_analyze_bad_file_is_input_error(tmp_path: Path) -> None:
    res = CliRunner().invoke(_app(), ["fusion", "analyze", "--data", str(tmp_path / "x")])
    assert isinstance(res.exception, InputError)
    res = CliRunner().invoke(
        _app(), ["fusion", "analyze", "--data", str(tmp_path / "x"), "--clusterer", "spectral"]
    )
    assert isinstance(res.exception, InputError)


def test_analyze_v2_json_and_human(tmp_path: Path) -> None:
    v2 = make_synthetic_v2_table(n_days=10, seed=5)  # 240 rows
    data = write_table(v2, tmp_path / "v2.parquet")
    base = ["fusion", "analyze", "--data", str(data), "--tsne-iter", "100"]
    res = CliRunner().invoke(
        _app(), [*base, "--json", "--plot", str(tmp_path), "--importance-repeats", "1"]
    )
    assert res.exit_code == 0, res.output
    out = json.loads(res.stdout)
    assert {"cause", "detection", "detection_physical", "importance", "cause_figure"} <= set(out)
    assert set(out["cause"]) == {"physical", "cyber_physical"}
    assert Path(out["cause_figure"]).is_file() and Path(out["figure"]).is_file()
    human = CliRunner().invoke(_app(), [*base, "--importance-repeats", "0"])
    assert human.exit_code == 0, human.output
    assert "four-way cause" in human.stdout and "macro-F1" in human.stdout
    assert "false alarms/event-free day" in human.stdout
    assert "permutation importance" not in human.stdout  # skipped with 0 repeats
    bad = CliRunner().invoke(_app(), [*base, "--importance-repeats", "-1"])
    assert isinstance(bad.exception, InputError)
