"""The ``rid`` CLI command (registered on a local Typer app; the lead wires it into main)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import typer
from typer.testing import CliRunner

from gridresponder.cli.commands_rid import register
from gridresponder.errors import InputError


@pytest.fixture()
def app() -> typer.Typer:
    a = typer.Typer()
    register(a)

    @a.command("noop")
    def noop() -> None:  # a second command keeps "rid" a sub-command
        """No-op."""

    return a


def test_rid_json_t1(app: typer.Typer, tmp_path: Path) -> None:
    f = tmp_path / "psi.npy"
    np.save(f, np.array([[1, 2], [1, 2], [0, 1]], dtype=float).T)  # T1: Ψ = Aᵀ
    res = CliRunner().invoke(app, ["rid", "--matrix", str(f), "--json"])
    assert res.exit_code == 0, res.output
    out = json.loads(res.stdout)
    assert out["essential"] == [0, 2]
    assert out["critical"] == [2]
    assert out["redundant"] == [1]
    assert out["ineffective"] == []
    assert out["groups"] == [[0, 1], [2]]
    assert out["fully_controllable"] is True
    assert out["rank"] == 2 and out["states"] == 2
    assert out["substitutes"] == {"0": [1], "2": []}


def test_rid_text_and_options(app: typer.Typer, tmp_path: Path) -> None:
    f = tmp_path / "psi.npy"
    np.save(f, np.array([[1.0, 0.0, 5e-4], [0.0, 1.0, 1.0]]))
    res = CliRunner().invoke(
        app, ["rid", "--matrix", str(f), "--mode", "practical", "--threshold", "0.8", "--json"]
    )
    assert json.loads(res.stdout)["critical"] == [0]
    txt = CliRunner().invoke(app, ["rid", "--matrix", str(f)])
    assert txt.exit_code == 0 and "rank 2" in txt.stdout


@pytest.mark.parametrize("kind", ["missing", "1d", "nan", "text", "mode"])
def test_rid_bad_input(app: typer.Typer, tmp_path: Path, kind: str) -> None:
    f = tmp_path / "psi.npy"
    args = ["rid", "--matrix", str(f)]
    if kind == "1d":
        np.save(f, np.ones(3))
    elif kind == "nan":
        np.save(f, np.array([[1.0, np.nan]]))
    elif kind == "text":
        f.write_text("not a matrix")
    elif kind == "mode":
        np.save(f, np.eye(2))
        args += ["--mode", "fuzzy"]
    with pytest.raises(InputError):
        app(args, standalone_mode=False)


def test_rid_case_json(app: typer.Typer) -> None:
    res = CliRunner().invoke(
        app, ["rid", "--case", "wscc9", "--scenario", "dos-battery1", "--json"]
    )
    assert res.exit_code == 0, res.output
    out = json.loads(res.stdout)
    assert out["critical"] == ["Capacitor 1", "Capacitor 2"]
    assert out["hour"] == 17 and out["mode"] == "practical"
    assert out["dos"]["lost"] == ["Battery 1"]
    assert out["states"][:2] == ["V bus 5", "V bus 9"]
    assert out["action_space_reduction_percent"] == pytest.approx(66.67)
    txt = CliRunner().invoke(app, ["rid", "--case", "wscc9", "--scenario", "dos-battery1"])
    assert txt.exit_code == 0 and "Capacitor 1" in txt.stdout and "DoS lost" in txt.stdout


@pytest.mark.parametrize(
    "args",
    [
        ["--case", "nope"],
        ["--case", "wscc9", "--scenario", "uc1"],
        ["--case", "wscc9", "--hour", "24"],
        ["--case", "wscc9", "--matrix", "x.npy"],
        [],
    ],
)
def test_rid_case_bad_input(app: typer.Typer, args: list[str]) -> None:
    with pytest.raises(InputError):
        app(["rid", *args], standalone_mode=False)
