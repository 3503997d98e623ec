"""Schema v2: the cause rule, validation of the new columns, spec inference, label copies."""

from __future__ import annotations

import itertools

import numpy as np
import pandas as pd
import pytest

from gridresponder.errors import InputError
from gridresponder.fusion.features import (
    CAUSES,
    FeatureSpec,
    cause_labels,
    is_v2,
    validate_table,
)
from gridresponder.fusion.leakage import label_copies
from gridresponder.fusion.synthetic import v2_spec


def test_cause_labels_truth_table() -> None:
    assert CAUSES == ("none", "cyber", "physical", "cyber_physical")
    combos = list(itertools.product((False, True), repeat=3))
    cy, ph, cp = (np.array(col) for col in zip(*combos, strict=True))
    expect = {
        (False, False, False): 0,
        (True, False, False): 1,
        (False, True, False): 2,
        (True, True, False): 3,  # a cyber and a physical event at once
        (False, False, True): 3,
        (True, False, True): 3,
        (False, True, True): 3,
        (True, True, True): 3,
    }
    got = cause_labels(cy, ph, cp)
    assert got.dtype == np.int64
    assert [int(v) for v in got] == [expect[c] for c in combos]
    with pytest.raises(InputError):
        cause_labels([True], [True, False], [False])
    with pytest.raises(InputError):
        cause_labels([2], [0], [0])


def test_v2_spec_is_inferred_in_table_order(v2_table: pd.DataFrame) -> None:
    spec = validate_table(v2_table)
    assert spec == v2_spec()
    cols = list(v2_table.columns)
    extras = [c for c in cols if c.startswith(("closed_", "se_"))]
    cyber = [c for c in cols if c.startswith("cy_")]
    assert spec.physical_columns == (
        tuple(c for c in cols if c.startswith(("vm_pu_", "va_degree_", "i_ka_"))) + tuple(extras)
    )
    assert spec.cyber_columns == ("rtt_ms", *cyber)
    assert spec.closed_columns == tuple(f"closed_{k}" for k in range(10))
    assert spec.paper_columns("cyber_physical")[-1] == "rtt_ms"
    assert len(spec.paper_columns("physical")) == 8 + 8 + 10
    assert "rtt_timed_out" not in spec.cyber_columns and spec.is_cyber("rtt_timed_out")
    assert spec.passthrough(spec.physical_columns) == tuple(extras)
    assert is_v2(v2_table)


def test_v1_tables_keep_their_spec(table: pd.DataFrame, spec24: FeatureSpec) -> None:
    spec = validate_table(table)
    assert spec.physical_extras == () and spec.cyber_extras == ()
    assert spec.cyber_physical_columns == spec24.paper_columns("cyber_physical")
    assert not is_v2(table)


def test_spec_rejects_bad_extras() -> None:
    with pytest.raises(InputError):
        FeatureSpec(("1",), ("0",), physical_extras=("cy_x",))
    with pytest.raises(InputError):
        FeatureSpec(("1",), ("0",), cyber_extras=("cy_",))
    with pytest.raises(InputError):
        FeatureSpec(("1",), ("0",), physical_extras=("se_a", "se_a"))


def _broken(df: pd.DataFrame, how: str) -> pd.DataFrame:
    out = df.head(72).copy()
    first_event = int(np.flatnonzero(out["cause"].to_numpy() != 0)[0])
    if how == "cause_range":
        out.loc[out.index[first_event], "cause"] = 4
    elif how == "label_vs_cause":
        out.loc[out.index[first_event], "label"] = 0
    elif how == "cause_float":
        out["cause"] = out["cause"].astype(float)
        out.loc[out.index[0], "cause"] = 0.5
    elif how == "violating":
        out.loc[out.index[0], "violating"] = 2
    elif how == "onset_missing":
        out = out.drop(columns=["onset"])
    elif how == "closed":
        out["closed_3"] = out["closed_3"].astype(float)
        out.loc[out.index[0], "closed_3"] = 0.5
    elif how == "hour_twice":
        out.loc[out.index[1], "hour"] = out["hour"].iloc[0]
    else:
        raise AssertionError(how)
    return out


@pytest.mark.parametrize(
    "how",
    [
        "cause_range",
        "label_vs_cause",
        "cause_float",
        "violating",
        "onset_missing",
        "closed",
        "hour_twice",
    ],
)
def test_v2_validation_rejects(v2_table: pd.DataFrame, how: str) -> None:
    with pytest.raises(InputError) as err:
        validate_table(_broken(v2_table, how))
    assert "\n" not in str(err.value)


def test_label_rule_message_names_the_row(v2_table: pd.DataFrame) -> None:
    df = _broken(v2_table, "label_vs_cause")
    row = int(np.flatnonzero(df["cause"].to_numpy() != 0)[0])
    with pytest.raises(InputError, match=f"row {row}: label must equal cause != none"):
        validate_table(df)


def test_synthetic_v2_has_every_cause_and_no_label_copy(v2_table: pd.DataFrame) -> None:
    counts = v2_table["cause"].value_counts()
    assert set(counts.index) == {0, 1, 2, 3}
    # heavy-load hours that violate with no event are cause none
    assert ((v2_table["violating"] == 1) & (v2_table["cause"] == 0)).any()
    assert label_copies(v2_table) == []


def test_label_copies_finds_planted_copies(v2_table: pd.DataFrame) -> None:
    df = v2_table.copy()
    df["cy_leak"] = df["cause"].map({0: 15.0, 1: 130.0, 2: 15.0, 3: 130.0})
    df["se_binary_leak"] = 3.0 * df["label"]
    df["se_violating_leak"] = 2.0 * df["violating"] + 1.0
    df["cy_constant"] = 4.0
    partial = np.where(df["cause"] == 0, 1.0, np.arange(len(df), dtype=float))
    df["cy_partial"] = partial  # constant for none only: not a copy
    assert label_copies(df) == ["cy_leak", "se_binary_leak", "se_violating_leak"]  # table order
    assert "cy_constant" in label_copies(df, include_constant=True)
    assert label_copies(v2_table.drop(columns=["cause", "violating", "onset"])) == []
