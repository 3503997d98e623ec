from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from gridresponder.errors import InputError
from gridresponder.fusion.features import (
    META_COLUMNS,
    FeatureSpec,
    LabelRule,
    label_table,
    read_table,
    stability_labels,
    validate_table,
    write_table,
)


def test_rts24_has_87_features(spec24: FeatureSpec) -> None:
    assert spec24.n_features == 24 + 24 + 38 + 1 == 87
    assert len(spec24.physical_columns) == 86
    assert spec24.cyber_physical_columns[-1] == "rtt_ms"
    assert spec24.vm_columns[0] == "vm_pu_1" and spec24.vm_columns[-1] == "vm_pu_24"
    assert spec24.va_columns[0] == "va_degree_1"
    assert spec24.i_columns[0] == "i_ka_0"
    assert "rtt_timed_out" not in spec24.cyber_physical_columns
    assert spec24.columns_for("cyber_physical", with_timeout_flag=True)[-1] == "rtt_timed_out"
    assert spec24.all_columns[: len(META_COLUMNS)] == META_COLUMNS


def test_spec_rejects_bad_names() -> None:
    with pytest.raises(InputError):
        FeatureSpec(("1", "1"), ("a",))
    with pytest.raises(InputError):
        FeatureSpec(("bus 1",), ("a",))
    with pytest.raises(InputError):
        FeatureSpec((), ("a",))
    with pytest.raises(InputError):
        FeatureSpec.from_counts(2, 2).columns_for("optical")


def test_infer_round_trips(table: pd.DataFrame, spec24: FeatureSpec) -> None:
    assert FeatureSpec.infer(list(table.columns)) == spec24
    assert validate_table(table) == spec24


def test_stability_rule_each_condition() -> None:
    vm = np.array([[1.0, 1.0], [0.94, 1.0], [1.0, 1.06], [1.0, 1.0], [1.0, 1.0], [1.0, 1.0]])
    i_ka = np.array([[0.5], [0.5], [0.5], [1.01], [0.5], [0.5]])
    conv = np.array([True, True, True, True, False, True])
    lost = np.array([False, False, False, False, False, True])
    got = stability_labels(vm, i_ka, max_i_ka=[1.0], converged=conv, channel_lost=lost)
    np.testing.assert_array_equal(got, [0, 1, 1, 1, 1, 0])  # a lost channel is no violation
    with_loss = LabelRule(use_channel_loss=True)
    got = stability_labels(
        vm, i_ka, max_i_ka=[1.0], converged=conv, channel_lost=lost, rule=with_loss
    )
    np.testing.assert_array_equal(got, [0, 1, 1, 1, 1, 1])
    only_v = LabelRule(use_overload=False, use_divergence=False, use_channel_loss=False)
    got = stability_labels(vm, i_ka, max_i_ka=[1.0], converged=conv, channel_lost=lost, rule=only_v)
    np.testing.assert_array_equal(got, [0, 1, 1, 0, 0, 0])
    wide = LabelRule(vm_min_pu=0.90, vm_max_pu=1.10, use_channel_loss=True)
    got = stability_labels(vm, i_ka, max_i_ka=[1.0], converged=conv, channel_lost=lost, rule=wide)
    np.testing.assert_array_equal(got, [0, 0, 0, 1, 1, 1])


def test_label_rule_validation() -> None:
    with pytest.raises(InputError):
        LabelRule(vm_min_pu=1.1, vm_max_pu=1.0)
    with pytest.raises(InputError):
        stability_labels(
            [[1.0]], [[0.1, 0.2]], max_i_ka=[1.0], converged=[True], channel_lost=[False]
        )


def test_label_table_uses_timeout_column(table: pd.DataFrame, spec24: FeatureSpec) -> None:
    sub = table.head(30).copy()
    sub.loc[:, list(spec24.vm_columns)] = 1.0
    sub["rtt_timed_out"] = 0
    sub.loc[sub.index[3], "rtt_timed_out"] = 1
    sub.loc[sub.index[5], "vm_pu_7"] = 0.9
    big = np.full(38, 100.0)
    got = label_table(sub, spec24, max_i_ka=big, rule=LabelRule(use_channel_loss=True))
    expect = np.zeros(30, dtype=int)
    expect[[3, 5]] = 1
    np.testing.assert_array_equal(got, expect)
    expect[3] = 0  # the default rule: the timed-out poll is no violation
    np.testing.assert_array_equal(label_table(sub, spec24, max_i_ka=big), expect)


def _broken(table: pd.DataFrame, how: str) -> pd.DataFrame:
    df = table.head(40).copy()
    if how == "missing":
        return df.drop(columns=["group"])
    if how == "label":
        df.loc[df.index[0], "label"] = 2
        return df
    if how == "nan":
        df.loc[df.index[1], "vm_pu_3"] = np.nan
        return df
    if how == "hour":
        df.loc[df.index[0], "hour"] = 24
        return df
    if how == "group":
        df.loc[df.index[0], "group"] = df["group"].iloc[-1]
        df.loc[df.index[0], "day"] = 99
        return df
    if how == "rtt":
        df.loc[df.index[0], "rtt_ms"] = -1.0
        return df
    if how == "feature":
        return df.drop(columns=["i_ka_5"])
    if how == "text":
        df["vm_pu_2"] = "x"
        return df
    if how == "empty":
        return df.iloc[0:0]
    raise AssertionError(how)


@pytest.mark.parametrize(
    "how", ["missing", "label", "nan", "hour", "group", "rtt", "feature", "text", "empty"]
)
def test_validate_rejects_malformed(table: pd.DataFrame, spec24: FeatureSpec, how: str) -> None:
    with pytest.raises(InputError) as err:
        validate_table(_broken(table, how), spec24 if how == "feature" else None)
    assert "\n" not in str(err.value)


def test_parquet_round_trip(table: pd.DataFrame, tmp_path: Path) -> None:
    path = write_table(table, tmp_path / "sub" / "t.parquet")
    back, spec = read_table(path)
    pd.testing.assert_frame_equal(back, table)
    assert spec.n_features == 87


def test_read_rejects_missing_and_corrupt(tmp_path: Path) -> None:
    with pytest.raises(InputError):
        read_table(tmp_path / "nope.parquet")
    bad = tmp_path / "bad.parquet"
    bad.write_bytes(b"not parquet")
    with pytest.raises(InputError):
        read_table(bad)
