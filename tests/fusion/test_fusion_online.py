from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from gridresponder.errors import InputError
from gridresponder.fusion.detectors import DetectorConfig
from gridresponder.fusion.features import feature_matrix
from gridresponder.fusion.online import OnlineDetector, bench_online

FAST = DetectorConfig(hgb_max_iter=80)
BALANCED = DetectorConfig(hgb_max_iter=10, hgb_balanced=True)


@pytest.fixture(scope="module")
def detector(table: pd.DataFrame) -> OnlineDetector:
    return OnlineDetector.fit(table, seed=0, config=FAST)


def test_fast_path_equals_predict_proba(detector: OnlineDetector, table: pd.DataFrame) -> None:
    assert detector.trees is not None
    x = feature_matrix(table, detector.columns)
    for row in x[::7]:
        z = detector.preprocessor.transform(row)
        ref = detector.model.predict_proba(z)[0, 1]  # type: ignore[union-attr]
        p, flag = detector.score(row)
        assert p == pytest.approx(ref, abs=1e-12)
        assert flag == (p >= detector.threshold)


def test_online_scores_the_training_classes(detector: OnlineDetector, table: pd.DataFrame) -> None:
    x = feature_matrix(table, detector.columns)
    flags = np.array([detector.score(r)[1] for r in x])
    np.testing.assert_array_equal(flags.astype(int), table["label"].to_numpy())
    np.testing.assert_allclose(
        [detector.score(r)[0] for r in x[:20]], detector.score_batch(x[:20]), atol=1e-3
    )


def test_score_accepts_a_mapping(detector: OnlineDetector, table: pd.DataFrame) -> None:
    row = table.iloc[10]
    by_name = {c: float(row[c]) for c in detector.columns}
    assert detector.score(by_name) == detector.score(row[list(detector.columns)].to_numpy(float))
    with pytest.raises(InputError):
        detector.score({"rtt_ms": 1.0})
    with pytest.raises(InputError):
        detector.score(np.zeros(3))


def test_cyber_columns_bypass_pca(detector: OnlineDetector) -> None:
    pre = detector.preprocessor
    assert "rtt_ms" in pre.columns and "rtt_timed_out" in pre.columns
    assert pre.pass_mask.sum() == 2
    assert pre.n_outputs == pre.n_components + 2


def test_physical_mode_and_benchmark(table: pd.DataFrame) -> None:
    det = OnlineDetector.fit(table, seed=0, mode="physical", config=FAST)
    assert "rtt_ms" not in det.columns
    us = bench_online(det, feature_matrix(table, det.columns)[:20], repeats=1)
    assert us > 0.0  # timing is reported, never asserted


def test_balanced_option_fits(table: pd.DataFrame) -> None:
    det = OnlineDetector.fit(table[table["scenario"] == "uc1"], seed=0, config=BALANCED)
    assert det.trees is not None
    assert det.score(feature_matrix(table, det.columns)[0])[0] >= 0.0
