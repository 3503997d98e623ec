"""Engine-mode detectors evaluated with grouped cross-validation (DNP3.md §D.4).

* ``hgb``: a supervised :class:`~sklearn.ensemble.HistGradientBoostingClassifier`,
  probability of *unstable*, threshold 0.5 by default. ``class_weight="balanced"`` is an
  option (``hgb_balanced``), off by default: any sample weight makes sklearn 1.9's feature
  binning ~100x slower (measured: 2.4 s vs 0.02 s for 5,000 x 60), and PR-AUC does not
  depend on it.
* ``isolation_forest``: an :class:`~sklearn.ensemble.IsolationForest` novelty detector fitted
  on the stable (label 0) training rows only; anomaly score = ``-score_samples``; a state is
  flagged when its score exceeds the ``if_quantile`` quantile of the training stable scores.

Both see the same preprocessing, fitted on each training fold only: log1p(RTT), standardise,
PCA (95 %, cap 50) over |V|, angle and |I|, every other column (the cyber columns, and a v2
table's breaker statuses and estimator outputs) passed through unrotated (a one-column RTT
carries little variance and the 95 % rule could otherwise drop it).

Splits come from :class:`~sklearn.model_selection.StratifiedGroupKFold` over ``group`` (the
scenario-day), so no scenario-day ever sits in both a training and a test fold; the scores
are computed once on the pooled out-of-fold predictions.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
import pandas as pd
from sklearn.ensemble import HistGradientBoostingClassifier, IsolationForest
from sklearn.model_selection import StratifiedGroupKFold
from threadpoolctl import threadpool_limits

from gridresponder.errors import InputError
from gridresponder.fusion.features import FeatureSpec, feature_matrix
from gridresponder.fusion.metrics import average_precision, precision_recall_f1
from gridresponder.fusion.preprocess import Preprocessor, fit_preprocessor

logger = logging.getLogger(__name__)

DETECTORS: tuple[str, ...] = ("hgb", "isolation_forest")


@dataclass(frozen=True, slots=True)
class DetectorConfig:
    """Settings of the engine-mode detectors.

    Attributes:
        n_splits: grouped CV folds (lowered to the number of groups).
        threshold: HGB probability at or above which a state is called unstable.
        use_pca: PCA over the physical columns before the model.
        with_timeout_flag: the cyber-physical set also gets ``rtt_timed_out``.
        hgb_max_iter: boosting iterations.
        hgb_learning_rate: boosting learning rate.
        hgb_balanced: ``class_weight="balanced"`` (slow, see the module docstring).
        n_threads: OpenMP/BLAS threads while fitting (``threadpool_limits``). 1 by default:
            on a shared 2-core machine a 200-iteration HGB fit on 5,000 x 52 took 7.5 s
            with 2 OpenMP threads and 0.6 s with 1 (measured); None leaves the default.
        if_n_estimators: isolation trees.
        if_quantile: training-stable score quantile used as the novelty threshold.
    """

    n_splits: int = 5
    threshold: float = 0.5
    use_pca: bool = True
    with_timeout_flag: bool = True
    hgb_max_iter: int = 200
    hgb_learning_rate: float = 0.1
    hgb_balanced: bool = False
    n_threads: int | None = 1
    if_n_estimators: int = 200
    if_quantile: float = 0.99

    def __post_init__(self) -> None:
        if self.n_splits < 2:
            raise InputError(f"grouped CV needs n_splits >= 2, got {self.n_splits}")
        if not 0.0 < self.threshold < 1.0 or not 0.0 < self.if_quantile < 1.0:
            raise InputError("threshold and if_quantile must lie in (0, 1)")


@dataclass(frozen=True, slots=True)
class DetectorScores:
    """Out-of-fold scores of one detector on one feature set (unstable class).

    Attributes:
        precision: eq. (1) precision.
        recall: eq. (1) recall.
        f1: eq. (1) F1.
        pr_auc: average precision of the continuous score.
        n_splits: folds used.
    """

    precision: float
    recall: float
    f1: float
    pr_auc: float
    n_splits: int

    def to_dict(self) -> dict[str, float]:
        """``{"precision", "recall", "f1", "pr_auc"}``."""
        return {
            "precision": self.precision,
            "recall": self.recall,
            "f1": self.f1,
            "pr_auc": self.pr_auc,
        }


def grouped_splits(
    groups: npt.ArrayLike, labels: npt.ArrayLike, *, n_splits: int, seed: int
) -> tuple[tuple[npt.NDArray[np.intp], npt.NDArray[np.intp]], ...]:
    """Grouped, stratified folds: no group in both train and test of a fold.

    Args:
        groups: (n,) group ids (scenario-days).
        labels: (n,) integer class labels, the stratification target (0/1, or the
            four-way cause).
        n_splits: wanted folds; lowered to the number of groups.
        seed: shuffles the groups.

    Returns:
        One ``(train_index, test_index)`` pair per fold.
    """
    g = np.asarray(groups).reshape(-1)
    y = np.asarray(labels).reshape(-1)
    n_groups = np.unique(g).size
    if n_groups < 2:
        raise InputError(f"grouped CV needs at least 2 groups, got {n_groups}")
    k = min(n_splits, n_groups)
    cv = StratifiedGroupKFold(n_splits=k, shuffle=True, random_state=seed)
    return tuple((tr, te) for tr, te in cv.split(np.zeros(y.size), y, g))


@dataclass(frozen=True, slots=True, eq=False)
class OutOfFold:
    """Pooled out-of-fold output of one detector on one feature set.

    Attributes:
        score: (n,) each row's score from the fold that held it out (HGB: probability of
            abnormal; isolation forest: anomaly score).
        flagged: (n,) 1 where that fold's detector called the row abnormal.
        n_splits: folds used.
    """

    score: npt.NDArray[np.float64]
    flagged: npt.NDArray[np.int64]
    n_splits: int


def fit_detector_preprocessor(
    x: npt.NDArray[np.float64],
    spec: FeatureSpec,
    cols: tuple[str, ...],
    cfg: DetectorConfig,
    seed: int,
) -> Preprocessor:
    """The detectors' preprocessing on training rows: PCA over |V|/angle/|I| only."""
    return fit_preprocessor(
        x, cols, use_pca=cfg.use_pca, passthrough=spec.passthrough(cols), seed=seed
    )


def fit_hgb(
    z: npt.NDArray[np.float64], y: npt.NDArray[np.int64], *, cfg: DetectorConfig, seed: int
) -> HistGradientBoostingClassifier | float:
    """Fit the HGB model; a single-class training set gives that class's constant probability."""
    if np.unique(y).size < 2:
        logger.warning("HGB training fold has one class only; predicting it constantly")
        return float(y[0])
    model = HistGradientBoostingClassifier(
        max_iter=cfg.hgb_max_iter,
        learning_rate=cfg.hgb_learning_rate,
        class_weight="balanced" if cfg.hgb_balanced else None,
        early_stopping=False,
        random_state=seed,
    )
    return model.fit(z, y)


def hgb_probability(
    model: HistGradientBoostingClassifier | float, z: npt.NDArray[np.float64]
) -> npt.NDArray[np.float64]:
    """(n,) probability of unstable from :func:`fit_hgb`'s model."""
    if isinstance(model, float):
        return np.full(z.shape[0], model)
    return np.asarray(model.predict_proba(z)[:, 1], dtype=np.float64)


def fold_seed(seed: int, fold: int) -> int:
    """The seed of one fold's models, derived from the run's seed."""
    return int(np.random.default_rng([seed, fold]).integers(0, 2**31 - 1))


def _run_fold(
    detector: str,
    fold: int,
    tr: npt.NDArray[np.intp],
    te: npt.NDArray[np.intp],
    x: npt.NDArray[np.float64],
    y: npt.NDArray[np.int64],
    spec: FeatureSpec,
    cols: tuple[str, ...],
    cfg: DetectorConfig,
    seed: int,
    score: npt.NDArray[np.float64],
    flagged: npt.NDArray[np.int64],
) -> None:
    """Fit one fold's detector on ``tr`` and write its test scores/flags at ``te``."""
    fseed = fold_seed(seed, fold)
    if detector == "hgb":
        pre = fit_detector_preprocessor(x[tr], spec, cols, cfg, fseed)
        model = fit_hgb(pre.transform(x[tr]), y[tr], cfg=cfg, seed=fseed)
        prob = hgb_probability(model, pre.transform(x[te]))
        score[te] = prob
        flagged[te] = (prob >= cfg.threshold).astype(np.int64)
        return
    normal = tr[y[tr] == 0]
    if normal.size < 2:
        raise InputError(f"fold {fold} has fewer than 2 stable training rows")
    pre = fit_detector_preprocessor(x[normal], spec, cols, cfg, fseed)
    forest = IsolationForest(n_estimators=cfg.if_n_estimators, random_state=fseed)
    forest.fit(pre.transform(x[normal]))
    train_score = -forest.score_samples(pre.transform(x[normal]))
    cut = float(np.quantile(train_score, cfg.if_quantile))
    test_score = -forest.score_samples(pre.transform(x[te]))
    score[te] = test_score
    flagged[te] = (test_score > cut).astype(np.int64)


def detector_oof(
    df: pd.DataFrame,
    spec: FeatureSpec,
    detector: str,
    mode: str,
    *,
    seed: int,
    config: DetectorConfig | None = None,
) -> OutOfFold:
    """Grouped-CV out-of-fold scores and flags of one detector on one feature set.

    Args:
        df: a validated feature table.
        spec: its feature spec.
        detector: ``"hgb"`` or ``"isolation_forest"``.
        mode: ``"physical"`` (no cyber columns) or ``"cyber_physical"``.
        seed: seeds the folds and the models.
        config: detector settings.
    """
    cfg = config or DetectorConfig()
    if detector not in DETECTORS:
        msg = f"unknown detector {detector!r} ({', '.join(DETECTORS)})"
        raise InputError(msg)
    cols = spec.columns_for(mode, with_timeout_flag=cfg.with_timeout_flag)
    x = feature_matrix(df, cols)
    y = df["label"].to_numpy(np.int64)
    splits = grouped_splits(df["group"].to_numpy(), y, n_splits=cfg.n_splits, seed=seed)
    score = np.zeros(y.size)
    flagged = np.zeros(y.size, dtype=np.int64)
    with threadpool_limits(limits=cfg.n_threads):
        for fold, (tr, te) in enumerate(splits):
            _run_fold(detector, fold, tr, te, x, y, spec, cols, cfg, seed, score, flagged)
    return OutOfFold(score, flagged, len(splits))


def scores_of(labels: npt.ArrayLike, oof: OutOfFold) -> DetectorScores:
    """Eq. (1) scores and PR-AUC of pooled out-of-fold output against (n,) 0/1 labels."""
    s = precision_recall_f1(labels, oof.flagged)
    return DetectorScores(
        s.precision, s.recall, s.f1, average_precision(labels, oof.score), oof.n_splits
    )


def evaluate_detector(
    df: pd.DataFrame,
    spec: FeatureSpec,
    detector: str,
    mode: str,
    *,
    seed: int,
    config: DetectorConfig | None = None,
) -> DetectorScores:
    """Grouped-CV scores of one detector on one feature set (see :func:`detector_oof`)."""
    oof = detector_oof(df, spec, detector, mode, seed=seed, config=config)
    out = scores_of(df["label"].to_numpy(np.int64), oof)
    logger.info(
        "%s/%s: F1 %.3f, PR-AUC %.3f over %d grouped folds",
        detector,
        mode,
        out.f1,
        out.pr_auc,
        out.n_splits,
    )
    return out
