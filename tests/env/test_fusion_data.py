"""Fusion datasets from the real simulator with the DNP3 layer running (small and fast)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import typer
from typer.testing import CliRunner

from gridresponder.cases import load_case
from gridresponder.cases.calendar import N_DAYS, TRAIN_DAYS, split_of
from gridresponder.cases.scenarios import get_scenario
from gridresponder.cli.commands_fusion import register
from gridresponder.env.fusion_data import (
    DatasetConfig,
    LabelThresholds,
    cyber_plan,
    generate_dataset,
    labels_of,
    simulate_day,
)
from gridresponder.errors import InputError
from gridresponder.fusion.features import LabelRule, read_table, stability_labels, validate_table


@pytest.fixture(scope="module")
def ieee24_table() -> pd.DataFrame:
    """One day of each of normal, uc1, uc2 (72 rows)."""
    return generate_dataset(load_case("ieee24"), ["normal", "uc1", "uc2"], 72, seed=3)


def test_ieee24_table_has_the_papers_87_features(ieee24_table: pd.DataFrame) -> None:
    spec = validate_table(ieee24_table)
    assert spec.n_features == 87
    assert len(spec.buses) == 24 and len(spec.branches) == 38
    assert len(ieee24_table) == 72
    assert set(ieee24_table["group"]) == {"normal/d0", "uc1/d0", "uc2/d0"}
    assert ieee24_table["converged"].all()


def test_rtt_and_labels_follow_the_attack(ieee24_table: pd.DataFrame) -> None:
    df = ieee24_table
    before = df[df["hour"] < 6]
    normal = df[df["scenario"] == "normal"]
    attacked = df[(df["scenario"] != "normal") & (df["hour"] >= 6)]
    assert normal["rtt_ms"].max() < 50.0 and before["rtt_ms"].max() < 50.0
    # calibrated flood: ~113-165 ms, or the 5 s timeout on a dropped frame
    assert (attacked["rtt_ms"] > 100.0).all()
    # the transformer 24-3 outage drives bus 3 below 0.95 pu: every post-trip hour unstable
    assert (attacked["label"] == 1).all()


def test_same_seed_same_table_other_seed_other_table(ieee24_table: pd.DataFrame) -> None:
    case = load_case("ieee24")
    again = generate_dataset(case, ["normal", "uc1", "uc2"], 72, seed=3)
    pd.testing.assert_frame_equal(again, ieee24_table)
    other = generate_dataset(case, ["normal"], 24, seed=4)
    assert not np.allclose(other["vm_pu_3"], ieee24_table["vm_pu_3"][:24])


def test_uc2_cyber_trace_and_label_rule_matches_fusion() -> None:
    case = load_case("ieee24")
    scen = [get_scenario("ieee24", s) for s in ("normal", "uc1", "uc2")]
    cfg = DatasetConfig()
    plan = cyber_plan(case, scen, cfg)
    assert plan.monitored == ("OS Gen 22", "OS OLTC 24-3")
    assert len({o for _, _, o in plan.devices}) == len(plan.devices)  # one outstation each
    day = simulate_day(case, scen[2], seed=0, scenario_index=2, day=0, plan=plan)
    h6 = day[6]
    assert h6.outaged == ("gen 22", "trafo 24-3") and h6.attacked == ("Gen 22", "OLTC 24-3")
    sids = {a.sid for a in h6.alerts}
    assert 5000001 in sids  # the SYN flood
    assert any("non-master" in a.msg for a in h6.alerts)  # the injected DIRECT_OPERATE
    assert day[5].alerts == () and day[5].outaged == ()
    rule = LabelRule()
    ref = stability_labels(
        np.array([s.result.vm_pu for s in day]),
        np.array([s.result.loading_percent for s in day]),
        max_i_ka=np.full(38, 100.0),  # loading % / 100 % = the rule on loading_percent
        converged=np.array([s.result.converged for s in day]),
        channel_lost=np.array([s.rtt_timed_out for s in day]),
        rule=rule,
    )
    np.testing.assert_array_equal(labels_of(day, LabelThresholds()), ref)


def test_dos_on_a_battery_times_out_and_is_unstable_on_wscc9() -> None:
    case = load_case("wscc9")
    df = generate_dataset(case, ["normal", "dos-battery1"], 48, seed=1)
    spec = validate_table(df)
    assert spec.n_features == 2 * case.n_bus + len(case.net.line) + len(case.net.trafo) + 1
    dos = df[(df["scenario"] == "dos-battery1") & (df["hour"] >= 6)]
    # SEVERE_FLOOD drops ~98 % of frames: most polls time out, a few get through slowly
    assert dos["rtt_timed_out"].mean() > 0.7 and (dos["rtt_ms"] > 100.0).all()
    assert (dos.loc[dos["rtt_timed_out"] == 1, "label"] == 1).all()
    assert (df[df["scenario"] == "normal"]["rtt_timed_out"] == 0).all()


def test_days_unset_draws_from_the_whole_year(ieee24_table: pd.DataFrame) -> None:
    doy = ieee24_table.groupby("group")["day_of_year"].nunique()
    assert (doy == 1).all()  # one drawn day per scenario-day
    assert ieee24_table["day_of_year"].between(0, N_DAYS - 1).all()
    case = load_case("wscc9")
    df = generate_dataset(case, ["normal"], 40 * 24, seed=0)
    splits = {split_of(int(d)) for d in df["day_of_year"].unique()}
    assert splits == {"train", "validation", "test"}  # 40 draws from 364 days reach all three


def test_days_pool_keeps_every_row_on_a_training_day() -> None:
    case = load_case("wscc9")
    cfg = DatasetConfig(days=TRAIN_DAYS)
    df = generate_dataset(case, ["normal", "dos-battery1"], 10 * 48, seed=2, config=cfg)
    assert len(df) == 480 and df["day_of_year"].nunique() > 5
    assert {split_of(int(d)) for d in df["day_of_year"]} == {"train"}
    one = generate_dataset(case, ["normal"], 48, seed=2, config=DatasetConfig(days=(100,)))
    assert (one["day_of_year"] == 100).all()
    assert one["group"].nunique() == 2 and not np.allclose(one["vm_pu_5"][:24], one["vm_pu_5"][24:])


def test_label_thresholds_mirror_fusion_label_rule() -> None:
    import dataclasses

    mine = dataclasses.asdict(LabelThresholds())
    theirs = dataclasses.asdict(LabelRule())
    assert mine == theirs


def test_bad_input() -> None:
    case = load_case("ieee24")
    with pytest.raises(InputError):
        generate_dataset(case, ["normal"], 0, seed=0)
    with pytest.raises(InputError):
        generate_dataset(case, ["no-such"], 24, seed=0)
    with pytest.raises(InputError):
        generate_dataset(case, [], 24, seed=0)
    with pytest.raises(InputError):
        DatasetConfig(days=(400,))
    for bad in ((), (-1,), (1.5,), (True,)):
        with pytest.raises(InputError):
            DatasetConfig(days=bad)  # type: ignore[arg-type]
    with pytest.raises(InputError):
        generate_dataset(case, ["uc1"], 24, seed=0, config=DatasetConfig(monitored=("OS X",)))


def _app() -> typer.Typer:
    app = typer.Typer()

    @app.callback()
    def _root() -> None:
        """Test root."""

    register(app)
    return app


def test_cli_dataset(tmp_path: Path) -> None:
    out = tmp_path / "d.parquet"
    args = ["fusion", "dataset", "--case", "wscc9", "--scenarios", "normal,dos-battery1"]
    res = CliRunner().invoke(_app(), [*args, "--samples", "48", "--out", str(out), "--json"])
    assert res.exit_code == 0, res.output
    summary = json.loads(res.stdout.strip().splitlines()[-1])
    assert summary["n_rows"] == 48 and summary["n_groups"] == 2
    df, spec = read_table(out)
    assert len(df) == 48 and spec.n_features == summary["n_features"]
    bad = CliRunner().invoke(_app(), [*args, "--samples", "48", "--out", str(tmp_path / "x.csv")])
    assert isinstance(bad.exception, InputError)
    bad = CliRunner().invoke(_app(), ["fusion", "dataset", "--case", "nope", "--out", str(out)])
    assert isinstance(bad.exception, InputError)
