"""The v2 analysis: cause CV, detection delays and false alarms, permutation importance."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from fusion_helpers import FAST_TSNE

from gridresponder.errors import InputError
from gridresponder.fusion.cause import cause_cv, cause_scores
from gridresponder.fusion.detection import detection_scores, event_delays
from gridresponder.fusion.detectors import DetectorConfig
from gridresponder.fusion.features import FeatureSpec, validate_table
from gridresponder.fusion.plot import plot_cause_figure
from gridresponder.fusion.report import FusionReport, analyze

FAST = DetectorConfig(n_splits=3, hgb_max_iter=40, if_n_estimators=40)


@pytest.fixture(scope="module")
def v2_report(v2_table: pd.DataFrame) -> FusionReport:
    return analyze(
        v2_table, seed=2, paper_config=FAST_TSNE, detector_config=FAST, importance_repeats=1
    )


def test_v2_report_blocks(v2_report: FusionReport, v2_table: pd.DataFrame) -> None:
    d = v2_report.to_dict()
    json.dumps(d)  # plain JSON
    assert {"paper", "detectors", "cause", "detection", "detection_physical", "importance"} <= set(
        d
    )
    for mode in ("physical", "cyber_physical"):
        block = d["cause"][mode]
        assert set(block) == {"none", "cyber", "physical", "cyber_physical", "macro_f1"}
        for name in ("none", "cyber", "physical", "cyber_physical"):
            assert set(block[name]) == {"precision", "recall", "f1"}
    for key in ("detection", "detection_physical"):
        assert {"false_alarms_per_day", "delay_hours_median", "delay_hours_max"} <= set(d[key])
        onsets = int(((v2_table["onset"] == 1) & (v2_table["label"] == 1)).sum())
        assert d[key]["events"] == onsets and 0 <= d[key]["missed"] <= onsets
    imp = d["importance"]
    assert len(imp["top"]) == 15 and imp["top"][0]["mean"] >= imp["top"][-1]["mean"]
    assert d["meta"]["schema"] == "v2" and sum(d["meta"]["cause_counts"].values()) == 960


def test_fused_beats_physical_on_cause(v2_report: FusionReport) -> None:
    phys = v2_report.cause["physical"]
    fused = v2_report.cause["cyber_physical"]
    # physical features cannot see a cyber event: cyber hours look like none
    assert phys.per_class[1].recall < 0.2
    assert fused.macro_f1 > phys.macro_f1 + 0.2
    assert fused.per_class[1].f1 > 0.7
    imp = v2_report.importance
    assert imp is not None and imp.cyber_total > 0.0


def test_cause_scores_by_hand() -> None:
    t = np.array([0, 0, 0, 1, 1, 2, 3, 3])
    p = np.array([0, 0, 1, 1, 0, 2, 3, 2])
    s = cause_scores(t, p)
    # none: TP 2, FP 1 (the cyber row called none), FN 1 -> P 2/3, R 2/3
    assert s.per_class[0].precision == pytest.approx(2 / 3)
    assert s.per_class[0].recall == pytest.approx(2 / 3)
    # physical: TP 1, FP 1 -> P 1/2, R 1, F1 2/3; cyber_physical: P 1, R 1/2, F1 2/3
    assert s.per_class[2].f1 == pytest.approx(2 / 3)
    assert s.per_class[3].f1 == pytest.approx(2 / 3)
    assert s.per_class[1].f1 == pytest.approx(0.5)
    assert s.macro_f1 == pytest.approx((2 / 3 + 0.5 + 2 / 3 + 2 / 3) / 4)
    assert s.confusion[3] == (0, 0, 1, 1)
    assert cause_scores([0, 0, 1], [0, 0, 1]).macro_f1 == 1.0  # absent causes do not count


def test_cause_cv_is_out_of_fold(v2_table: pd.DataFrame) -> None:
    spec = validate_table(v2_table)
    cv = cause_cv(v2_table, spec, "cyber_physical", seed=0, config=FAST)
    seen = np.concatenate([te for _, te in cv.folds])
    assert np.array_equal(np.sort(seen), np.arange(len(v2_table)))  # each row held out once
    groups = v2_table["group"].to_numpy()
    for _, te in cv.folds:
        held = set(groups[te])
        rest = np.setdiff1d(np.arange(len(v2_table)), te)
        assert held.isdisjoint(set(groups[rest]))  # no scenario-day on both sides
    np.testing.assert_allclose(cv.probability.sum(axis=1), 1.0)
    with pytest.raises(InputError):
        cause_cv(v2_table.drop(columns=["cause", "violating", "onset"]), spec, "physical", seed=0)


def _hand_table() -> pd.DataFrame:
    """Three 8-hour days with known events (see test_detection_by_hand)."""
    cause = {
        "A": [0, 0, 2, 2, 2, 2, 1, 1],  # events at 2 (physical) and 6 (cyber, back to back)
        "B": [0, 0, 0, 3, 3, 0, 0, 0],  # benign onset at 1 (cause none), event at 3
        "C": [0, 0, 0, 0, 0, 0, 0, 0],  # event-free
    }
    onset = {"A": [0, 0, 1, 0, 0, 0, 1, 0], "B": [0, 1, 0, 1, 0, 0, 0, 0], "C": [0] * 8}
    rows = []
    for g in ("A", "B", "C"):
        for h in range(8):
            c = cause[g][h]
            rows.append(
                {
                    "scenario": g,
                    "day": 0,
                    "hour": h,
                    "group": f"{g}/d0",
                    "label": int(c != 0),
                    "cause": c,
                    "violating": 0,
                    "onset": onset[g][h],
                    "vm_pu_1": 1.0 + 0.01 * h,
                    "va_degree_1": -1.0,
                    "i_ka_0": 0.2,
                    "rtt_ms": 15.0,
                    "rtt_timed_out": 0,
                }
            )
    return pd.DataFrame(rows)


def test_detection_by_hand() -> None:
    df = _hand_table()
    assert validate_table(df) == FeatureSpec(("1",), ("0",))
    flags = np.zeros(24, dtype=int)
    flags[[0, 4]] = 1  # A: a false alarm at 0; the physical event caught at 4 (2 h late)
    flags[8 + 3] = 1  # B: caught at its onset hour (0 h)
    flags[8 + 6] = 1  # B: false alarm in a quiet hour after the event
    flags[16 + 2] = 1  # C: false alarm
    # A's cyber event (6..7) is never flagged: missed; B's benign onset is no event
    d = detection_scores(df, flags)
    assert d.delays_hours == (2, 0)
    assert (d.events, d.missed) == (3, 1)
    assert d.delay_hours_median == pytest.approx(1.0) and d.delay_hours_max == 2
    assert d.false_alarms == 3
    # event-free exposure: A 2/8 + B 6/8 + C 8/8 = 2 days
    assert d.event_free_days == pytest.approx(2.0)
    assert d.false_alarms_per_day == pytest.approx(1.5)
    # recall: 2 of the 8 abnormal rows flagged; precision: 2 of 5 flags
    assert d.recall == pytest.approx(2 / 8) and d.precision == pytest.approx(2 / 5)
    perm = np.random.default_rng(0).permutation(24)  # row order does not matter
    again = event_delays(df.iloc[perm].reset_index(drop=True), flags[perm])
    assert sorted(again[0]) == [0, 2] and again[1:] == (3, 1)
    none = detection_scores(df, np.zeros(24, dtype=int))
    assert none.missed == 3 and none.delay_hours_median is None and none.false_alarms == 0
    with pytest.raises(InputError):
        detection_scores(df, flags[:5])


def test_cause_figure(v2_report: FusionReport, tmp_path: Path) -> None:
    assert v2_report.causes is not None
    out = plot_cause_figure(v2_report.paper, v2_report.causes, tmp_path / "f" / "cause.png")
    data = out.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 10_000
    with pytest.raises(InputError):
        plot_cause_figure(v2_report.paper, v2_report.causes[:10], tmp_path / "x.png")
    with pytest.raises(InputError):
        plot_cause_figure({}, v2_report.causes, tmp_path / "x.png")


def test_v1_report_has_no_v2_blocks(table: pd.DataFrame) -> None:
    d = analyze(table, seed=0, run_paper=False, detector_config=FAST).to_dict()
    assert not {"cause", "detection", "detection_physical", "importance"} & set(d)
    assert d["meta"]["schema"] == "v1"
    with pytest.raises(InputError):
        analyze(table, seed=0, run_paper=False, importance_repeats=-1)
