"""The engine's per-case detector: trained on training days of the plant, scores test days."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from gridresponder.cases import load_case
from gridresponder.cases.calendar import TEST_DAYS, TRAIN_DAYS
from gridresponder.cases.scenarios import get_scenario
from gridresponder.datasets import DatasetConfig, generate_dataset
from gridresponder.errors import InputError
from gridresponder.fusion.features import CAUSES
from gridresponder.sim.detector import EngineDetector, fit_case_detector

DAYS = 40  # training scenario-days of the test detector (the default is 60)


def _verdicts(det: EngineDetector, df: pd.DataFrame) -> tuple[np.ndarray, list[str]]:
    rows = df.loc[:, list(det.layout.columns)].to_numpy(float)
    v = [det.verdict(r) for r in rows]
    return np.array([x.p_abnormal for x in v]), [x.cause for x in v]


@pytest.fixture(scope="module")
def wscc9() -> EngineDetector:
    return fit_case_detector("wscc9", days=DAYS)


@pytest.fixture(scope="module")
def test_days() -> pd.DataFrame:
    """Two test-split days each of normal and dos-battery1, a seed the detector never used."""
    scen = [get_scenario("wscc9", n) for n in ("normal", "dos-battery1") for _ in range(2)]
    cfg = DatasetConfig(days=TEST_DAYS, p_operator_command=0.0)
    return generate_dataset(load_case("wscc9"), 0, seed=11, config=cfg, scenarios=scen)


def test_trained_on_training_days_only(wscc9: EngineDetector) -> None:
    assert wscc9.n_rows == DAYS * 24
    assert wscc9.training_days_of_year and set(wscc9.training_days_of_year) <= set(TRAIN_DAYS)
    assert wscc9.fit_s > 0.0
    assert fit_case_detector("wscc9", days=DAYS) is wscc9  # cached per arguments


def test_dos_hours_are_abnormal_and_cyber(wscc9: EngineDetector, test_days: pd.DataFrame) -> None:
    df = test_days
    normal = df[df["scenario"] == "normal"]
    dos = df[(df["scenario"] == "dos-battery1") & (df["hour"] >= 7)]
    p_normal, _ = _verdicts(wscc9, normal)
    p_dos, causes = _verdicts(wscc9, dos)
    assert ((p_normal >= 0.0) & (p_normal <= 1.0)).all()
    assert p_dos.mean() > p_normal.mean() + 0.4, (p_dos.mean(), p_normal.mean())
    assert np.mean([c == "cyber" for c in causes]) > 0.5, causes
    assert set(causes) <= set(CAUSES)


def test_row_length_checked(wscc9: EngineDetector) -> None:
    with pytest.raises(InputError, match="evidence row"):
        wscc9.verdict(np.zeros(3))


def test_bad_input() -> None:
    with pytest.raises(InputError):
        fit_case_detector("wscc9", days=0)
    with pytest.raises(InputError):
        fit_case_detector("no-such-case")
