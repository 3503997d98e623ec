from __future__ import annotations

import numpy as np
import pytest
from sklearn.metrics import average_precision_score, precision_recall_fscore_support

from gridresponder.errors import InputError
from gridresponder.fusion.metrics import (
    ConfusionCounts,
    average_precision,
    confusion_counts,
    precision_recall_f1,
    scores_from_counts,
)


def test_hand_computed_confusion() -> None:
    # true:  1 1 1 1 0 0 0 0 0 0
    # pred:  1 1 1 0 1 1 0 0 0 0  -> TP 3, FN 1, FP 2, TN 4
    y = [1, 1, 1, 1, 0, 0, 0, 0, 0, 0]
    p = [1, 1, 1, 0, 1, 1, 0, 0, 0, 0]
    c = confusion_counts(y, p)
    assert c == ConfusionCounts(tp=3, fp=2, fn=1, tn=4)
    s = precision_recall_f1(y, p)
    assert s.precision == pytest.approx(3 / 5)
    assert s.recall == pytest.approx(3 / 4)
    assert s.f1 == pytest.approx(2 * 0.6 * 0.75 / (0.6 + 0.75))


def test_zero_division_is_zero() -> None:
    s = scores_from_counts(ConfusionCounts(tp=0, fp=0, fn=5, tn=5))
    assert (s.precision, s.recall, s.f1) == (0.0, 0.0, 0.0)
    s = scores_from_counts(ConfusionCounts(tp=4, fp=0, fn=0, tn=1))
    assert (s.precision, s.recall, s.f1) == (1.0, 1.0, 1.0)


def test_matches_sklearn_on_random_labels() -> None:
    rng = np.random.default_rng(0)
    for _ in range(20):
        y = rng.integers(0, 2, 200)
        p = rng.integers(0, 2, 200)
        s = precision_recall_f1(y, p)
        ref = precision_recall_fscore_support(y, p, average="binary", zero_division=0)
        assert (s.precision, s.recall, s.f1) == pytest.approx(ref[:3])


def test_average_precision_by_hand() -> None:
    # ranking by score: 1(0.9) 0(0.8) 1(0.7) 0(0.1): AP = 0.5*1 + 0.5*(2/3)
    ap = average_precision([1, 0, 1, 0], [0.9, 0.8, 0.7, 0.1])
    assert ap == pytest.approx(0.5 + 0.5 * 2 / 3)
    assert average_precision([0, 0], [0.1, 0.2]) == 0.0


def test_average_precision_matches_sklearn_with_ties() -> None:
    rng = np.random.default_rng(1)
    for _ in range(20):
        y = rng.integers(0, 2, 150)
        if y.sum() == 0:
            continue
        s = np.round(rng.random(150), 1)  # many ties
        assert average_precision(y, s) == pytest.approx(average_precision_score(y, s))


def test_metric_input_errors() -> None:
    with pytest.raises(InputError):
        confusion_counts([0, 1], [0])
    with pytest.raises(InputError):
        confusion_counts([0, 2], [0, 1])
    with pytest.raises(InputError):
        average_precision([0, 1], [0.1, np.nan])
