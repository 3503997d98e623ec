from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from fusion_helpers import fingerprint_table
from sklearn.ensemble import HistGradientBoostingClassifier
from sklearn.metrics import average_precision_score
from sklearn.model_selection import KFold, cross_val_predict

from gridresponder.errors import InputError
from gridresponder.fusion.detectors import DetectorConfig, evaluate_detector, grouped_splits
from gridresponder.fusion.features import FeatureSpec, feature_matrix

FAST = DetectorConfig(n_splits=4, hgb_max_iter=60, if_n_estimators=60)


def test_splits_never_leak_groups(table: pd.DataFrame) -> None:
    groups = table["group"].to_numpy()
    splits = grouped_splits(groups, table["label"].to_numpy(), n_splits=5, seed=0)
    assert len(splits) == 5
    seen = np.zeros(len(table), dtype=int)
    for tr, te in splits:
        assert set(groups[tr]).isdisjoint(groups[te])
        assert len(tr) + len(te) == len(table)
        seen[te] += 1
    np.testing.assert_array_equal(seen, 1)  # each row tested exactly once


@pytest.mark.filterwarnings("ignore:The least populated class")
def test_splits_cap_and_errors() -> None:
    splits = grouped_splits(["a", "a", "b", "b", "c"], [0, 1, 0, 1, 0], n_splits=10, seed=0)
    assert len(splits) == 3
    with pytest.raises(InputError):
        grouped_splits(["a", "a"], [0, 1], n_splits=2, seed=0)


def test_grouped_cv_defeats_fingerprint_leakage(spec24: FeatureSpec) -> None:
    df = fingerprint_table(spec24)
    cols = spec24.cyber_physical_columns
    x, y = feature_matrix(df, cols), df["label"].to_numpy()
    # a leaky row-level KFold memorises the group fingerprints
    leaky = cross_val_predict(
        HistGradientBoostingClassifier(max_iter=60, random_state=0),
        x,
        y,
        cv=KFold(4, shuffle=True, random_state=0),
        method="predict_proba",
    )[:, 1]
    assert average_precision_score(y, leaky) > 0.95
    honest = evaluate_detector(df, spec24, "hgb", "cyber_physical", seed=0, config=FAST)
    assert honest.pr_auc < 0.85


def test_rtt_carries_the_signal(rtt_only_table: pd.DataFrame, spec24: FeatureSpec) -> None:
    phys = evaluate_detector(rtt_only_table, spec24, "hgb", "physical", seed=0, config=FAST)
    cp = evaluate_detector(rtt_only_table, spec24, "hgb", "cyber_physical", seed=0, config=FAST)
    assert cp.f1 > 0.95 and cp.pr_auc > 0.95
    assert phys.pr_auc < 0.7
    assert cp.n_splits == 4


def test_isolation_forest_detects_physical_sag(table: pd.DataFrame, spec24: FeatureSpec) -> None:
    s = evaluate_detector(table, spec24, "isolation_forest", "cyber_physical", seed=0, config=FAST)
    base_rate = table["label"].mean()
    assert s.pr_auc > base_rate + 0.3
    assert set(s.to_dict()) == {"precision", "recall", "f1", "pr_auc"}


def test_detector_errors(table: pd.DataFrame, spec24: FeatureSpec) -> None:
    with pytest.raises(InputError):
        evaluate_detector(table, spec24, "svm", "physical", seed=0)
    with pytest.raises(InputError):
        DetectorConfig(threshold=1.5)
    with pytest.raises(InputError):
        DetectorConfig(n_splits=1)
