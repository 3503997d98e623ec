"""Which features carry the cause signal: permutation importance on held-out folds.

For each fold of :func:`~gridresponder.fusion.cause.cause_cv`, the model fitted on the
training side is scored on its *held-out* rows with
:func:`sklearn.inspection.permutation_importance` (scorer: macro-F1 over the four causes,
``n_repeats`` shuffles of one raw column at a time, seeded per fold). A feature's importance
is the drop in held-out macro-F1 when it is shuffled: its mean and standard deviation over
every fold's repeats. Raw columns are permuted *before* the preprocessing, so a |V| column
is scored as itself even though the model sees principal components.

The cyber and physical totals sum the mean drops over the cyber columns (``rtt_ms``,
``cy_*``, ``rtt_timed_out``) and over the physical ones. Correlated columns share their
signal (shuffling one leaves its twin), so the totals are lower bounds of what a family
carries, not a decomposition of the score.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
import pandas as pd
from sklearn.inspection import permutation_importance
from sklearn.metrics import f1_score
from threadpoolctl import threadpool_limits

from gridresponder.errors import InputError
from gridresponder.fusion.cause import CauseCV, CauseModel
from gridresponder.fusion.features import FeatureSpec, feature_matrix

logger = logging.getLogger(__name__)


@dataclass(frozen=True, slots=True)
class FeatureImportance:
    """One feature's drop in held-out macro-F1 when shuffled.

    Attributes:
        feature: the column name.
        mean: mean drop over every fold's repeats (macro-F1 points, 0..1).
        std: standard deviation of the drop over the same repeats.
    """

    feature: str
    mean: float
    std: float


@dataclass(frozen=True, slots=True)
class ImportanceResult:
    """Permutation importance of the fused cause model.

    Attributes:
        top: the ``top_k`` features by mean drop, largest first.
        cyber_total: summed mean drop of the cyber columns.
        physical_total: summed mean drop of the physical columns.
        n_repeats: shuffles per column per fold.
        n_folds: folds whose held-out rows were used.
    """

    top: tuple[FeatureImportance, ...]
    cyber_total: float
    physical_total: float
    n_repeats: int
    n_folds: int

    def to_dict(self) -> dict[str, object]:
        """``{"top": [{"feature", "mean", "std"}, ...], "cyber_total", "physical_total", ...}``."""
        return {
            "top": [{"feature": f.feature, "mean": f.mean, "std": f.std} for f in self.top],
            "cyber_total": self.cyber_total,
            "physical_total": self.physical_total,
            "n_repeats": self.n_repeats,
            "n_folds": self.n_folds,
            "scorer": "drop in held-out macro-F1 (four-way cause)",
        }


def _macro_f1(model: CauseModel, x: npt.NDArray[np.float64], y: npt.NDArray[np.int64]) -> float:
    return float(f1_score(y, model.predict(x), average="macro", zero_division=0))


def permutation_importances(
    df: pd.DataFrame,
    spec: FeatureSpec,
    cv: CauseCV,
    *,
    seed: int,
    n_repeats: int = 3,
    top_k: int = 15,
    n_threads: int | None = 1,
) -> ImportanceResult:
    """Permutation importance of ``cv``'s fold models on their held-out rows.

    Args:
        df: the table ``cv`` was fitted on (same row order).
        spec: its feature spec.
        cv: the cause cross-validation (normally the cyber-physical one).
        seed: seeds the shuffles (one derived seed per fold).
        n_repeats: shuffles per column per fold.
        top_k: features reported.
        n_threads: OpenMP/BLAS thread limit while scoring.
    """
    if n_repeats < 1 or top_k < 1:
        raise InputError(f"need n_repeats >= 1 and top_k >= 1, got {n_repeats}, {top_k}")
    x = feature_matrix(df, cv.columns)
    y = df["cause"].to_numpy(np.int64)
    drops: list[npt.NDArray[np.float64]] = []
    with threadpool_limits(limits=n_threads):
        for fold, (model, te) in enumerate(cv.folds):
            rs = int(np.random.default_rng([seed, fold]).integers(0, 2**31 - 1))
            res = permutation_importance(
                model, x[te], y[te], scoring=_macro_f1, n_repeats=n_repeats, random_state=rs
            )
            drops.append(np.asarray(res.importances, dtype=np.float64))
    allv = np.hstack(drops)  # (d, n_folds * n_repeats)
    mean, std = allv.mean(axis=1), allv.std(axis=1)
    order = np.argsort(-mean, kind="mergesort")[:top_k]
    cyber = np.array([spec.is_cyber(c) for c in cv.columns], dtype=bool)
    top = tuple(FeatureImportance(cv.columns[j], float(mean[j]), float(std[j])) for j in order)
    logger.info("permutation importance: top feature %s (%.3f)", top[0].feature, top[0].mean)
    return ImportanceResult(
        top,
        float(mean[cyber].sum()),
        float(mean[~cyber].sum()),
        n_repeats,
        len(cv.folds),
    )
