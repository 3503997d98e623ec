"""The engine's per-case detector: trained on training days only, scores test days sensibly."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from gridresponder.cases import load_case
from gridresponder.cases.calendar import TEST_DAYS, TRAIN_DAYS
from gridresponder.cases.scenarios import scenario_names
from gridresponder.env.fusion_data import DatasetConfig, generate_dataset
from gridresponder.errors import InputError
from gridresponder.sim.detector import EngineDetector, fit_case_detector


def _probabilities(det: EngineDetector, df: pd.DataFrame) -> np.ndarray:
    spec = det.spec
    return np.array(
        [
            det.probability(
                row[list(spec.vm_columns)].to_numpy(float),
                row[list(spec.va_columns)].to_numpy(float),
                row[list(spec.i_columns)].to_numpy(float),
                float(row["rtt_ms"]),
                bool(row["rtt_timed_out"]),
            )
            for _, row in df.iterrows()
        ]
    )


@pytest.fixture(scope="module")
def wscc9() -> EngineDetector:
    """The cached wscc9 detector (default arguments)."""
    return fit_case_detector("wscc9")


@pytest.fixture(scope="module")
def wscc9_test_days() -> pd.DataFrame:
    """Four test-split days each of normal and dos-battery1, a seed the detector never used."""
    cfg = DatasetConfig(days=TEST_DAYS)
    return generate_dataset(
        load_case("wscc9"), ["normal", "dos-battery1"], 8 * 24, seed=11, config=cfg
    )


def test_trained_per_case_on_training_days_only(wscc9: EngineDetector) -> None:
    assert wscc9.scenarios == scenario_names("wscc9") and wscc9.scenarios[0] == "normal"
    assert wscc9.n_rows == 6 * 24 * len(wscc9.scenarios)
    assert wscc9.training_days_of_year and set(wscc9.training_days_of_year) <= set(TRAIN_DAYS)
    assert wscc9.fit_s > 0.0
    assert fit_case_detector("wscc9") is wscc9  # cached per arguments


def test_diverged_state_scores_one(wscc9: EngineDetector) -> None:
    nb, nbr = len(wscc9.spec.buses), len(wscc9.spec.branches)
    nan = np.full(nb, np.nan)
    assert wscc9.probability(nan, nan, np.full(nbr, np.nan), 5000.0, True) == 1.0
    with pytest.raises(InputError):
        wscc9.probability(np.ones(nb + 1), np.zeros(nb + 1), np.zeros(nbr), 10.0, False)


def test_dos_hours_score_above_stable_normal_hours(
    wscc9: EngineDetector, wscc9_test_days: pd.DataFrame
) -> None:
    df = wscc9_test_days
    normal = df[(df["scenario"] == "normal") & (df["label"] == 0)]
    dos = df[(df["scenario"] == "dos-battery1") & (df["hour"] >= 6) & (df["rtt_timed_out"] == 1)]
    assert len(normal) >= 5 and len(dos) >= 20
    p_normal, p_dos = _probabilities(wscc9, normal), _probabilities(wscc9, dos)
    assert ((p_normal >= 0.0) & (p_normal <= 1.0)).all()
    # a timed-out poll is unstable by the label rule: the detector must have learned that
    assert p_dos.mean() > 0.9
    assert p_normal.mean() < 0.5
    assert p_dos.mean() > p_normal.mean() + 0.4


def test_uc2_test_day_scores_above_a_stable_normal_hour_on_ieee24() -> None:
    det = fit_case_detector("ieee24", days_per_scenario=3)
    assert set(det.training_days_of_year) <= set(TRAIN_DAYS)
    cfg = DatasetConfig(days=TEST_DAYS)
    df = generate_dataset(load_case("ieee24"), ["normal", "uc2"], 6 * 24, seed=12, config=cfg)
    normal = df[(df["scenario"] == "normal") & (df["label"] == 0)]
    uc2 = df[(df["scenario"] == "uc2") & (df["hour"] >= 6)]
    assert len(normal) >= 5
    p_normal, p_uc2 = _probabilities(det, normal), _probabilities(det, uc2)
    # generator 22 and transformer 24-3 out: bus 3 under-voltage every post-trip hour
    assert p_uc2.mean() > 0.9 and p_uc2.mean() > p_normal.mean() + 0.4


def test_fitting_is_seeded(wscc9_test_days: pd.DataFrame) -> None:
    fit = fit_case_detector.__wrapped__
    rows = wscc9_test_days.iloc[::7]
    a = _probabilities(fit("wscc9", seed=3, days_per_scenario=2), rows)
    b = _probabilities(fit("wscc9", seed=3, days_per_scenario=2), rows)
    c = _probabilities(fit("wscc9", seed=4, days_per_scenario=2), rows)
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, c)


def test_bad_input() -> None:
    with pytest.raises(InputError):
        fit_case_detector("wscc9", days_per_scenario=0)
    with pytest.raises(InputError):
        fit_case_detector("no-such-case")
