"""``gridresponder scenarios families|generate``: listing, TOML files that read back, bad input."""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Literal

import pytest

from gridresponder.cases import load_case
from gridresponder.cases.scenario_files import read_scenario_file
from gridresponder.cases.scenarios import get_scenario, resolve
from gridresponder.cli import main as cli
from gridresponder.env.families import generate

FAMILIES = (
    "normal",
    "dos",
    "dos2",
    "line-outage",
    "breaker-trip",
    "injection",
    "load-loss",
    "held-out",
)


def invoke(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str], *argv: str
) -> tuple[int, str, str]:
    """Run the real entry point with ``argv``: (exit code, stdout, stderr)."""
    monkeypatch.setattr(sys, "argv", ["gridresponder", *argv])
    try:
        cli.main()
        code = 0
    except SystemExit as exc:
        code = int(exc.code or 0)
    out = capsys.readouterr()
    return code, out.out, out.err


def test_families_one_line_each_and_json(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    code, out, _ = invoke(monkeypatch, capsys, "scenarios", "families", "--case", "wscc9")
    assert code == 0
    lines = out.strip().split("\n")
    assert [ln.split()[0] for ln in lines] == list(FAMILIES)
    assert "OLTC 3-6" in lines[-1]
    code, out, _ = invoke(
        monkeypatch, capsys, "scenarios", "families", "--case", "ieee24", "--json"
    )
    d = json.loads(out)
    assert code == 0 and d["case"] == "ieee24"
    assert [f["name"] for f in d["families"]] == list(FAMILIES)
    assert [f["name"] for f in d["families"] if f["held_out"]] == ["held-out"]


@pytest.mark.parametrize(
    ("case", "family", "split"),
    [("wscc9", "dos2", "train"), ("ieee24", "held-out", "eval"), ("wscc9", "injection", "eval")],
)
def test_generate_writes_files_that_read_back_equal(
    monkeypatch: pytest.MonkeyPatch,
    capsys: pytest.CaptureFixture[str],
    tmp_path: Path,
    case: str,
    family: str,
    split: Literal["train", "eval"],
) -> None:
    out_dir = tmp_path / "gen"
    code, out, err = invoke(
        monkeypatch,
        capsys,
        *("scenarios", "generate", "--case", case, "--family", family),
        *("--n", "6", "--seed", "4", "--split", split, "--out", str(out_dir), "--json"),
    )
    assert code == 0, err
    d = json.loads(out)
    files = sorted(out_dir.glob("*.toml"))
    assert len(files) == 6 == len(d["scenarios"])
    expected = generate(load_case(case), family, 6, 4, split=split)
    by_name = {s.name: s for s in expected}
    for f in files:
        entry = read_scenario_file(f)
        assert entry.cases == (case,)
        assert f.name == f"{entry.scenario.name}.toml"
        assert entry.scenario == by_name[entry.scenario.name]
        # and it runs as a scenario file of that case
        assert resolve(get_scenario(case, str(f)), load_case(case)).scenario == entry.scenario


def test_generate_plain_output_is_one_line(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    code, out, _ = invoke(
        monkeypatch,
        capsys,
        *("scenarios", "generate", "--case", "wscc9", "--family", "normal"),
        *("--n", "2", "--out", str(tmp_path)),
    )
    assert code == 0 and len(out.strip().split("\n")) == 1
    assert len(list(Path(tmp_path).glob("*.toml"))) == 2


@pytest.mark.parametrize(
    ("extra", "message"),
    [
        (("--family", "nope"), "unknown --family 'nope'"),
        (("--family", "held-out", "--split", "train"), "no train split"),
        (("--family", "dos", "--split", "test"), "--split must be one of train, eval"),
        (("--family", "dos", "--n", "0"), "--n must be an integer"),
        (("--family", "dos", "--seed", "-1"), "--seed must be a seed"),
        (("--family", "dos", "--case", "nowhere"), "unknown case 'nowhere'"),
    ],
)
def test_bad_input_exit_2_one_line(
    monkeypatch: pytest.MonkeyPatch,
    capsys: pytest.CaptureFixture[str],
    tmp_path: Path,
    extra: tuple[str, ...],
    message: str,
) -> None:
    code, out, err = invoke(
        monkeypatch,
        capsys,
        *("scenarios", "generate", "--case", "wscc9", "--out", str(tmp_path / "o")),
        *extra,
    )
    lines = [ln for ln in err.split("\n") if ln.strip()]
    assert code == 2 and out == ""
    assert len(lines) == 1 and lines[0].startswith("error: ") and message in lines[0], err
    if "family" in message:
        assert all(f in lines[0] for f in FAMILIES)
    assert not list((tmp_path / "o").glob("*.toml"))
