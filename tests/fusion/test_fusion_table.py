from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from gridresponder.errors import InputError
from gridresponder.fusion.detectors import DetectorConfig
from gridresponder.fusion.features import FeatureSpec, stability_labels
from gridresponder.fusion.online import OnlineDetector
from gridresponder.fusion.table import build_table, feature_row


def _arrays(n: int, spec: FeatureSpec) -> dict[str, np.ndarray]:
    rng = np.random.default_rng(0)
    return {
        "vm_pu": rng.normal(1.0, 0.02, (n, len(spec.buses))),
        "va_degree": rng.normal(0.0, 5.0, (n, len(spec.buses))),
        "i_ka": rng.uniform(0.1, 0.5, (n, len(spec.branches))),
        "rtt_ms": rng.uniform(10.0, 20.0, n),
        "rtt_timed_out": np.zeros(n, dtype=bool),
    }


def test_build_table_canonical(spec24: FeatureSpec) -> None:
    n = 48
    arr = _arrays(n, spec24)
    labels = stability_labels(
        arr["vm_pu"],
        arr["i_ka"],
        max_i_ka=np.full(38, 1.0),
        converged=np.ones(n, bool),
        channel_lost=arr["rtt_timed_out"],
    )
    df = build_table(
        spec24,
        scenario=["normal"] * 24 + ["uc1"] * 24,
        day=[0] * n,
        hour=list(range(24)) * 2,
        label=labels,
        converged=[True] * n,
        **arr,
    )
    assert list(df.columns[:6]) == ["scenario", "day", "hour", "group", "label", "converged"]
    assert list(df.columns[6:]) == list(spec24.cyber_physical_columns) + ["rtt_timed_out"]
    assert df["group"].nunique() == 2 and df["group"].iloc[-1] == "uc1/d0"
    np.testing.assert_array_equal(df["vm_pu_24"], arr["vm_pu"][:, 23])
    np.testing.assert_array_equal(df["i_ka_37"], arr["i_ka"][:, 37])


def test_build_table_shape_errors(spec24: FeatureSpec) -> None:
    arr = _arrays(4, spec24)
    arr["vm_pu"] = arr["vm_pu"][:, :10]
    with pytest.raises(InputError):
        build_table(
            spec24, scenario=["a"] * 4, day=[0] * 4, hour=[0, 1, 2, 3], label=[0] * 4, **arr
        )


def test_feature_row_matches_table_columns(table: pd.DataFrame, spec24: FeatureSpec) -> None:
    det = OnlineDetector.fit(table, seed=0, config=DetectorConfig(hgb_max_iter=20))
    r = table.iloc[100]
    row = feature_row(
        spec24,
        vm_pu=r[list(spec24.vm_columns)].to_numpy(float),
        va_degree=r[list(spec24.va_columns)].to_numpy(float),
        i_ka=r[list(spec24.i_columns)].to_numpy(float),
        rtt_ms=float(r["rtt_ms"]),
        rtt_timed_out=bool(r["rtt_timed_out"]),
        columns=det.columns,
    )
    np.testing.assert_array_equal(row, r[list(det.columns)].to_numpy(float))
    with pytest.raises(InputError):
        feature_row(
            spec24,
            vm_pu=np.ones(24),
            va_degree=np.ones(24),
            i_ka=np.ones(38),
            rtt_ms=1.0,
            rtt_timed_out=False,
            columns=("nope",),
        )
