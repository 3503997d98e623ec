r"""Detection metrics for the unstable (positive) class, written from the paper's eq. (1).

.. math::

    \xi = \frac{TP}{TP + FP}, \qquad \rho = \frac{TP}{TP + FN}, \qquad
    F_1 = \frac{2 \xi \rho}{\xi + \rho}

A ratio whose denominator is zero is reported as 0.0 (sklearn's ``zero_division=0``).
PR-AUC is average precision, :math:`AP = \sum_k (R_k - R_{k-1}) P_k` over the distinct
score thresholds in decreasing order (sklearn's ``average_precision_score`` definition).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from gridresponder.errors import InputError


@dataclass(frozen=True, slots=True)
class ConfusionCounts:
    """Binary confusion matrix, positive = unstable (label 1).

    Attributes:
        tp: unstable predicted unstable.
        fp: stable predicted unstable (false alarms).
        fn: unstable predicted stable (missed).
        tn: stable predicted stable.
    """

    tp: int
    fp: int
    fn: int
    tn: int


@dataclass(frozen=True, slots=True)
class Scores:
    """Precision, recall and F1 of the unstable class (eq. 1), each in [0, 1]."""

    precision: float
    recall: float
    f1: float

    def to_dict(self) -> dict[str, float]:
        """``{"precision", "recall", "f1"}`` as plain floats."""
        return {"precision": self.precision, "recall": self.recall, "f1": self.f1}


def _binary(y: npt.ArrayLike, name: str) -> npt.NDArray[np.bool_]:
    arr = np.asarray(y).reshape(-1)
    if arr.size and not np.all(np.isin(arr, (0, 1))):
        msg = f"{name} must hold only 0/1 labels"
        raise InputError(msg)
    return arr.astype(bool)


def confusion_counts(y_true: npt.ArrayLike, y_pred: npt.ArrayLike) -> ConfusionCounts:
    """Count TP, FP, FN, TN.

    Args:
        y_true: (n,) true labels, 0 stable / 1 unstable.
        y_pred: (n,) predicted labels, 0 / 1.
    """
    t = _binary(y_true, "y_true")
    p = _binary(y_pred, "y_pred")
    if t.shape != p.shape:
        msg = f"y_true and y_pred differ in length ({t.size} vs {p.size})"
        raise InputError(msg)
    return ConfusionCounts(
        tp=int(np.sum(t & p)),
        fp=int(np.sum(~t & p)),
        fn=int(np.sum(t & ~p)),
        tn=int(np.sum(~t & ~p)),
    )


def scores_from_counts(c: ConfusionCounts) -> Scores:
    """Eq. (1) from a confusion matrix; 0.0 where a denominator is zero."""
    precision = c.tp / (c.tp + c.fp) if (c.tp + c.fp) else 0.0
    recall = c.tp / (c.tp + c.fn) if (c.tp + c.fn) else 0.0
    f1 = 2 * precision * recall / (precision + recall) if (precision + recall) else 0.0
    return Scores(float(precision), float(recall), float(f1))


def precision_recall_f1(y_true: npt.ArrayLike, y_pred: npt.ArrayLike) -> Scores:
    """Eq. (1) straight from label vectors (unstable class)."""
    return scores_from_counts(confusion_counts(y_true, y_pred))


def average_precision(y_true: npt.ArrayLike, score: npt.ArrayLike) -> float:
    """PR-AUC as average precision of the unstable class.

    Args:
        y_true: (n,) true labels, 0 / 1.
        score: (n,) higher = more likely unstable (probability or anomaly score).

    Returns:
        AP in [0, 1]; 0.0 when there is no positive.
    """
    t = _binary(y_true, "y_true")
    s = np.asarray(score, dtype=float).reshape(-1)
    if s.shape != t.shape:
        msg = f"y_true and score differ in length ({t.size} vs {s.size})"
        raise InputError(msg)
    if not np.all(np.isfinite(s)):
        raise InputError("scores must be finite")
    n_pos = int(t.sum())
    if n_pos == 0:
        return 0.0
    order = np.argsort(-s, kind="mergesort")
    s_sorted, t_sorted = s[order], t[order]
    tps = np.cumsum(t_sorted)
    # keep the last index of each run of equal scores: ties form one threshold
    last = np.r_[np.flatnonzero(np.diff(s_sorted)), s_sorted.size - 1]
    tp_k = tps[last].astype(float)
    precision = tp_k / (last + 1.0)
    recall = tp_k / n_pos
    recall_prev = np.r_[0.0, recall[:-1]]
    return float(np.sum((recall - recall_prev) * precision))
