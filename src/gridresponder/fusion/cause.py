"""The four-way cause classifier (none / cyber / physical / cyber-physical), grouped CV.

The model is the detectors' preprocessing (log1p of the RTT and non-negative ``cy_*``
columns, standardise, PCA over |V|/angle/|I| with every other column passed through) and a
multi-class :class:`~sklearn.ensemble.HistGradientBoostingClassifier` over the four
:data:`~gridresponder.fusion.features.CAUSES`. :func:`cause_cv` scores it on pooled
out-of-fold predictions, folds from
:func:`~gridresponder.fusion.detectors.grouped_splits` over ``group`` (scenario-days)
stratified by cause, so no scenario-day is ever in both the training and the test side.

Per-class precision/recall/F1 are eq. (1) one-vs-rest (:mod:`gridresponder.fusion.metrics`);
``macro_f1`` is their mean over the causes that occur in the truth or the predictions
(sklearn's ``f1_score(average="macro")``): a cause absent from a table neither helps nor
hurts.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
import pandas as pd
from sklearn.ensemble import HistGradientBoostingClassifier
from threadpoolctl import threadpool_limits

from gridresponder.errors import InputError
from gridresponder.fusion.detectors import (
    DetectorConfig,
    fit_detector_preprocessor,
    fold_seed,
    grouped_splits,
)
from gridresponder.fusion.features import CAUSES, FeatureSpec, feature_matrix
from gridresponder.fusion.metrics import Scores, precision_recall_f1
from gridresponder.fusion.preprocess import Preprocessor

logger = logging.getLogger(__name__)

N_CAUSES = len(CAUSES)


@dataclass(frozen=True, slots=True, eq=False)
class CauseModel:
    """A fitted preprocessing + four-way HGB (sklearn-style ``predict``/``predict_proba``).

    Attributes:
        columns: the raw feature columns a row must provide, in order.
        preprocessor: fitted log1p/scaler/PCA.
        model: the fitted HGB, or the one cause index a single-cause training set had.
    """

    columns: tuple[str, ...]
    preprocessor: Preprocessor
    model: HistGradientBoostingClassifier | int

    @classmethod
    def fit(
        cls,
        x: npt.ArrayLike,
        y: npt.ArrayLike,
        *,
        spec: FeatureSpec,
        columns: tuple[str, ...],
        config: DetectorConfig,
        seed: int,
    ) -> CauseModel:
        """Fit on (n, d) raw rows ``x`` in ``columns`` order and (n,) cause indices ``y``."""
        arr = np.asarray(x, dtype=np.float64)
        target = np.asarray(y, dtype=np.int64).reshape(-1)
        if target.size and (target.min() < 0 or target.max() >= N_CAUSES):
            raise InputError(f"cause indices must lie in 0..{N_CAUSES - 1}")
        pre = fit_detector_preprocessor(arr, spec, columns, config, seed)
        if np.unique(target).size < 2:
            logger.warning("cause training set has one cause only; predicting it constantly")
            return cls(columns, pre, int(target[0]))
        model = HistGradientBoostingClassifier(
            max_iter=config.hgb_max_iter,
            learning_rate=config.hgb_learning_rate,
            early_stopping=False,
            random_state=seed,
        )
        with threadpool_limits(limits=config.n_threads):
            model.fit(pre.transform(arr), target)
        return cls(columns, pre, model)

    def probabilities_of(self, z: npt.NDArray[np.float64]) -> npt.NDArray[np.float64]:
        """(n, 4) cause probabilities of (n, k) *preprocessed* rows (absent causes: 0)."""
        out = np.zeros((z.shape[0], N_CAUSES))
        if isinstance(self.model, int):
            out[:, self.model] = 1.0
            return out
        out[:, np.asarray(self.model.classes_, dtype=np.int64)] = self.model.predict_proba(z)
        return out

    def predict_proba(self, x: npt.ArrayLike) -> npt.NDArray[np.float64]:
        """(n, 4) cause probabilities, columns in :data:`CAUSES` order, of (n, d) raw rows."""
        return self.probabilities_of(self.preprocessor.transform(x))

    def predict(self, x: npt.ArrayLike) -> npt.NDArray[np.int64]:
        """(n,) most probable cause index of (n, d) raw rows."""
        return np.asarray(np.argmax(self.predict_proba(x), axis=1), dtype=np.int64)


@dataclass(frozen=True, slots=True)
class CauseScores:
    """Out-of-fold scores of the cause classifier on one feature set.

    Attributes:
        per_class: eq. (1) one-vs-rest scores, one per cause in :data:`CAUSES` order.
        macro_f1: mean F1 over the causes present in the truth or the predictions.
        confusion: (4, 4) counts, row = true cause, column = predicted cause.
        n_splits: folds used.
    """

    per_class: tuple[Scores, ...]
    macro_f1: float
    confusion: tuple[tuple[int, ...], ...]
    n_splits: int

    def to_dict(self) -> dict[str, dict[str, float] | float]:
        """``{"none": {"precision", "recall", "f1"}, ..., "macro_f1": x}``."""
        out: dict[str, dict[str, float] | float] = {
            name: s.to_dict() for name, s in zip(CAUSES, self.per_class, strict=True)
        }
        out["macro_f1"] = self.macro_f1
        return out


def cause_scores(y_true: npt.ArrayLike, y_pred: npt.ArrayLike, *, n_splits: int = 0) -> CauseScores:
    """Per-cause scores and macro-F1 of (n,) true vs (n,) predicted cause indices."""
    t = np.asarray(y_true, dtype=np.int64).reshape(-1)
    p = np.asarray(y_pred, dtype=np.int64).reshape(-1)
    if t.shape != p.shape:
        raise InputError(f"true and predicted causes differ in length ({t.size} vs {p.size})")
    per = tuple(precision_recall_f1(t == k, p == k) for k in range(N_CAUSES))
    present = [k for k in range(N_CAUSES) if np.any(t == k) or np.any(p == k)]
    macro = float(np.mean([per[k].f1 for k in present])) if present else 0.0
    conf = np.zeros((N_CAUSES, N_CAUSES), dtype=np.int64)
    np.add.at(conf, (t, p), 1)
    return CauseScores(per, macro, tuple(tuple(int(v) for v in r) for r in conf), n_splits)


@dataclass(frozen=True, slots=True, eq=False)
class CauseCV:
    """The cause classifier's grouped cross-validation on one feature set.

    Attributes:
        mode: ``"physical"`` or ``"cyber_physical"``.
        columns: the raw feature columns.
        predicted: (n,) out-of-fold predicted cause per row.
        probability: (n, 4) out-of-fold cause probabilities.
        scores: the pooled out-of-fold scores.
        folds: ``(model, test_index)`` per fold (the held-out rows of each fitted model).
    """

    mode: str
    columns: tuple[str, ...]
    predicted: npt.NDArray[np.int64]
    probability: npt.NDArray[np.float64]
    scores: CauseScores
    folds: tuple[tuple[CauseModel, npt.NDArray[np.intp]], ...]


def cause_cv(
    df: pd.DataFrame,
    spec: FeatureSpec,
    mode: str,
    *,
    seed: int,
    config: DetectorConfig | None = None,
) -> CauseCV:
    """Grouped-CV four-way cause classification on one feature set.

    Args:
        df: a validated v2 feature table (needs ``cause``).
        spec: its feature spec.
        mode: ``"physical"`` or ``"cyber_physical"`` (with ``rtt_timed_out`` when
            ``config.with_timeout_flag``).
        seed: seeds the folds and the models.
        config: fold count, PCA and boosting settings (shared with the detectors).
    """
    cfg = config or DetectorConfig()
    if "cause" not in df.columns:
        raise InputError("cause classification needs a v2 table with a 'cause' column")
    cols = spec.columns_for(mode, with_timeout_flag=cfg.with_timeout_flag)
    x = feature_matrix(df, cols)
    y = df["cause"].to_numpy(np.int64)
    splits = grouped_splits(df["group"].to_numpy(), y, n_splits=cfg.n_splits, seed=seed)
    prob = np.zeros((y.size, N_CAUSES))
    folds: list[tuple[CauseModel, npt.NDArray[np.intp]]] = []
    for fold, (tr, te) in enumerate(splits):
        model = CauseModel.fit(
            x[tr], y[tr], spec=spec, columns=cols, config=cfg, seed=fold_seed(seed, fold)
        )
        with threadpool_limits(limits=cfg.n_threads):
            prob[te] = model.predict_proba(x[te])
        folds.append((model, te))
    predicted = np.asarray(np.argmax(prob, axis=1), dtype=np.int64)
    scores = cause_scores(y, predicted, n_splits=len(splits))
    logger.info("cause/%s: macro-F1 %.3f over %d grouped folds", mode, scores.macro_f1, len(splits))
    return CauseCV(mode, cols, predicted, prob, scores, tuple(folds))
