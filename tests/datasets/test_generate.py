"""Fusion datasets from the plant: every event family appears, labels follow the rule, and
no feature is a copy of the label."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from gridresponder.cases import load_case
from gridresponder.cases.scenarios import (
    BreakerTrip,
    Congestion,
    DeviceUnreachable,
    LoadLoss,
    MaintenanceTraffic,
    MeasurementInjection,
    Outage,
    OutstationRestart,
    PortScan,
    Scenario,
    SetpointInjection,
    TelemetryDropout,
    UnsolicitedSpoof,
)
from gridresponder.datasets import DatasetConfig, generate_dataset
from gridresponder.errors import InputError
from gridresponder.fusion.features import CAUSES, validate_table
from gridresponder.fusion.leakage import label_copies

CASE = load_case("wscc9")
ON, OFF = 8, 14  # event hours of the hand-built days
NONE, CYBER, PHYSICAL, CP = (CAUSES.index(c) for c in CAUSES)

KINDS: dict[str, tuple[object, ...]] = {
    "normal": (),
    "dos": (DeviceUnreachable(device="Battery 1", start_hour=ON, end_hour=OFF),),
    "port-scan": (PortScan(start_hour=ON, end_hour=OFF),),
    "rejected": (SetpointInjection("OLTC 2-8", 40.0, ON, ON + 1),),
    "spoof": (UnsolicitedSpoof(device="OLTC 1-4", start_hour=ON),),
    "mitm": (MeasurementInjection(9, 0.05, ON, OFF),),
    "outage": (Outage("line", (6, 7), ON, OFF),),
    "load-loss": (LoadLoss(7, 0.5, ON, OFF),),
    "breaker-trip": (BreakerTrip("line", (6, 7), ON, OFF),),
    "injection": (SetpointInjection("OLTC 2-8", 16.0, ON, OFF),),
    "dos+outage": (
        DeviceUnreachable(device="OLTC 3-6", start_hour=ON, end_hour=OFF),
        Outage("line", (9, 4), ON, OFF),
    ),
    "congestion": (Congestion(device="Battery 1", start_hour=ON, end_hour=OFF),),
    "restart": (OutstationRestart(device="OLTC 3-6", start_hour=ON),),
    "maintenance": (MaintenanceTraffic(device="Capacitor 1", start_hour=ON, end_hour=OFF),),
    "dropout": (TelemetryDropout(device="Capacitor 2", start_hour=ON, end_hour=OFF),),
}


@pytest.fixture(scope="module")
def table() -> pd.DataFrame:
    scen = [Scenario(k, k, tuple(ev)) for k, ev in KINDS.items()]  # type: ignore[arg-type]
    cfg = DatasetConfig(p_operator_command=0.0)
    return generate_dataset(CASE, 0, seed=4, config=cfg, scenarios=scen, workers=2)


def _day(df: pd.DataFrame, kind: str) -> pd.DataFrame:
    return df[df["scenario"] == kind].sort_values("hour")


def test_table_validates_with_v2_labels(table: pd.DataFrame) -> None:
    validate_table(table)
    assert len(table) == 24 * len(KINDS)
    assert (table["label"] == (table["cause"] != NONE)).all()


@pytest.mark.parametrize(
    ("kind", "cause"),
    [
        ("normal", NONE),
        ("dos", CYBER),
        ("port-scan", CYBER),
        ("rejected", CYBER),  # the OLTC refused tap 40: no physical effect
        ("spoof", CYBER),
        ("mitm", CYBER),
        ("outage", PHYSICAL),
        ("load-loss", PHYSICAL),
        ("breaker-trip", CP),
        ("injection", CP),
        ("dos+outage", CP),  # a DoS during a contingency
        ("congestion", NONE),
        ("restart", NONE),
        ("maintenance", NONE),
        ("dropout", NONE),
    ],
)
def test_cause_per_hour(table: pd.DataFrame, kind: str, cause: int) -> None:
    day = _day(table, kind)
    causes = day["cause"].to_numpy()
    assert (causes[:ON] == NONE).all(), "no event before the onset"
    span = OFF if kind not in ("rejected", "spoof", "restart") else ON + 1
    if kind == "injection":  # one frame: the tap holds 16 until someone commands it back
        span = 24
    assert (causes[ON:span] == cause).all(), causes
    assert (causes[max(span, OFF) :] == NONE).all()
    onset = day["onset"].to_numpy()
    assert onset[ON] == (kind != "normal") and onset.sum() == (kind != "normal")


def _col(table: pd.DataFrame, kind: str, col: str) -> np.ndarray:
    return _day(table, kind)[col].to_numpy(float)


def test_evidence_of_each_family(table: pd.DataFrame) -> None:
    """What each family leaves on the wire or in the estimate, against the normal day."""
    quiet = slice(ON + 1, OFF)
    assert _col(table, "dos", "cy_timeouts")[quiet].min() >= 1
    assert _col(table, "dos", "cy_ids_1_5000001")[quiet].sum() > 0  # SYN flood rule
    assert _col(table, "port-scan", "cy_ids_122_1")[ON:OFF].sum() > 0
    assert _col(table, "port-scan", "cy_packets")[ON] > _col(table, "normal", "cy_packets")[ON]
    assert _col(table, "spoof", "cy_frames_fc_82")[ON : ON + 2].sum() >= 5
    assert _col(table, "rejected", "cy_frames_foreign")[ON : ON + 2].sum() > 0
    assert _col(table, "injection", "cy_frames_foreign")[ON : ON + 2].sum() > 0
    line = CASE.net.line
    (idx,) = line.index[((line.from_bus == 5) & (line.to_bus == 6))
                        | ((line.from_bus == 6) & (line.to_bus == 5))]  # fmt: skip
    for kind in ("breaker-trip", "outage"):  # Line 6-7 reports open, and only then
        closed = _col(table, kind, f"closed_line_{idx}")
        assert closed[ON:OFF].max() == 0.0 and closed[:ON].min() == 1.0, kind
    assert _col(table, "breaker-trip", "cy_frames_foreign")[ON] > 0
    assert _col(table, "outage", "cy_since_foreign_h")[OFF - 1] == 24.0
    mitm = _col(table, "mitm", "se_max_nres")[quiet]
    assert mitm.mean() > _col(table, "normal", "se_max_nres")[quiet].mean()
    # benign look-alikes leave cyber traces without being attacks
    assert _col(table, "dropout", "cy_timeouts")[quiet].min() >= 1
    assert _col(table, "dropout", "cy_ids_1_5000001").sum() == 0
    assert (
        _col(table, "congestion", "rtt_ms")[quiet].mean()
        > _col(table, "normal", "rtt_ms")[quiet].mean()
    )
    assert (
        _col(table, "restart", "cy_iin_restart").sum()
        + _col(table, "restart", "cy_timeouts")[ON : ON + 2].sum()
        > 0
    )
    assert (
        _col(table, "maintenance", "cy_frames_fc_01")[quiet].mean()
        > _col(table, "normal", "cy_frames_fc_01")[quiet].mean()
    )


def test_violating_is_the_true_band(table: pd.DataFrame) -> None:
    assert set(table["violating"].unique()) <= {0, 1}
    out = _day(table, "outage")["violating"].to_numpy()
    assert out.dtype.kind in "iu"


def test_no_feature_copies_the_label(table: pd.DataFrame) -> None:
    assert table["cause"].nunique() == 4
    assert label_copies(table) == []


@pytest.mark.slow
def test_no_feature_copies_the_label_on_drawn_days() -> None:
    df = generate_dataset(CASE, 24, seed=11, workers=2)
    assert df["cause"].nunique() >= 3
    assert label_copies(df) == []


def test_seeded_and_checked() -> None:
    a = generate_dataset(CASE, 1, seed=5)
    b = generate_dataset(CASE, 1, seed=5)
    pd.testing.assert_frame_equal(a, b)
    with pytest.raises(InputError, match="n_days"):
        generate_dataset(CASE, 0, seed=0)
