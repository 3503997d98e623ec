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


@pytest.fixture(scope="module")
def v2_detector(v2_table: pd.DataFrame) -> OnlineDetector:
    return OnlineDetector.fit(v2_table, seed=1, config=FAST)


def test_cause_fast_path_equals_predict_proba(
    v2_detector: OnlineDetector, v2_table: pd.DataFrame
) -> None:
    cm = v2_detector.cause_model
    assert cm is not None and v2_detector.cause_trees is not None
    assert v2_detector.cause_trees.n_outputs == 4  # one tree per cause per iteration
    x = feature_matrix(v2_table, v2_detector.columns)
    rows = np.r_[np.flatnonzero(v2_table["cause"].to_numpy() != 0)[:20], np.arange(0, 960, 37)]
    for row in x[rows]:
        z = cm.preprocessor.transform(row)
        ref = cm.model.predict_proba(z)[0]  # type: ignore[union-attr]
        p_abnormal, probs = v2_detector.score_cause(row)
        assert len(probs) == 4 and sum(probs) == pytest.approx(1.0, abs=1e-12)
        np.testing.assert_allclose(probs, ref, atol=1e-12)
        assert p_abnormal == v2_detector.score(row)[0]


def test_cause_model_fits_the_training_causes(
    v2_detector: OnlineDetector, v2_table: pd.DataFrame
) -> None:
    x = feature_matrix(v2_table, v2_detector.columns)
    got = [int(np.argmax(v2_detector.cause_probabilities(r))) for r in x[::5]]
    truth = v2_table["cause"].to_numpy()[::5]
    assert np.mean(np.array(got) == truth) > 0.95


def test_cause_model_with_two_and_one_cause(v2_table: pd.DataFrame) -> None:
    two = v2_table[v2_table["cause"].isin([0, 2])].reset_index(drop=True)
    det = OnlineDetector.fit(two, seed=0, config=FAST)
    assert det.cause_trees is not None and det.cause_trees.n_outputs == 1  # binary trees
    row = feature_matrix(two, det.columns)[int(np.argmax(two["cause"].to_numpy()))]
    probs = det.cause_probabilities(row)
    assert probs[1] == probs[3] == 0.0
    cm = det.cause_model
    assert cm is not None
    np.testing.assert_allclose(probs, cm.predict_proba(row)[0], atol=1e-12)
    one = v2_table[v2_table["cause"] == 0].reset_index(drop=True)
    det1 = OnlineDetector.fit(one, seed=0, config=FAST)
    assert det1.cause_probabilities(feature_matrix(one, det1.columns)[0]) == (1.0, 0.0, 0.0, 0.0)


def test_v1_detector_has_no_cause_model(detector: OnlineDetector, table: pd.DataFrame) -> None:
    assert detector.cause_model is None
    with pytest.raises(InputError):
        detector.score_cause(feature_matrix(table, detector.columns)[0])
