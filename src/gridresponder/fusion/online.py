"""The online detector: fitted once, then scores one state at a time (no t-SNE here).

The fitted path is log1p(RTT) → standardise → PCA over |V|/angle/|I| (every other column
passed through) → HistGradientBoosting probability of *abnormal*; on a v2 table (with a
``cause`` column) a four-way cause model (:class:`~gridresponder.fusion.cause.CauseModel`,
same preprocessing) is fitted beside it, and :meth:`OnlineDetector.score_cause` returns both.
sklearn's ``predict_proba`` costs about 1 ms for a single row, so both models' trees are
compiled into flat arrays (:mod:`gridresponder.fusion.trees`; multi-class: one tree per
class per iteration, softmax); the result equals ``predict_proba`` to floating-point
rounding (checked in the tests), and a model whose internals are not recognised falls
back to ``predict_proba``.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
import pandas as pd
from sklearn.ensemble import HistGradientBoostingClassifier
from threadpoolctl import threadpool_limits

from gridresponder.errors import InputError
from gridresponder.fusion.cause import N_CAUSES, CauseModel
from gridresponder.fusion.detectors import (
    DetectorConfig,
    fit_detector_preprocessor,
    fit_hgb,
    hgb_probability,
)
from gridresponder.fusion.features import FeatureSpec, feature_matrix, validate_table
from gridresponder.fusion.preprocess import Preprocessor
from gridresponder.fusion.trees import CompiledTrees, compile_trees

logger = logging.getLogger(__name__)


@dataclass(frozen=True, slots=True, eq=False)
class OnlineDetector:
    """A fitted scaler + PCA + HGB scoring one state at a time.

    Attributes:
        columns: the feature columns a row must provide, in order.
        preprocessor: fitted log1p/scaler/PCA.
        model: the fitted HGB (or a constant probability if training had one class).
        threshold: probability at or above which a state is abnormal.
        trees: the compiled fast path (None: use ``predict_proba``).
        cause_model: the four-way cause model (same columns and preprocessing); None when
            the training table had no ``cause`` column (v1).
        cause_trees: its compiled fast path (None: ``predict_proba``).
    """

    columns: tuple[str, ...]
    preprocessor: Preprocessor
    model: HistGradientBoostingClassifier | float
    threshold: float
    trees: CompiledTrees | None
    cause_model: CauseModel | None = None
    cause_trees: CompiledTrees | None = None

    @classmethod
    def fit(
        cls,
        df: pd.DataFrame,
        *,
        seed: int,
        mode: str = "cyber_physical",
        config: DetectorConfig | None = None,
    ) -> OnlineDetector:
        """Fit on every row of a feature table (and the cause model when it has ``cause``).

        Args:
            df: a feature table (validated here), v1 or v2.
            seed: seeds PCA and the boosting.
            mode: ``"physical"`` or ``"cyber_physical"``.
            config: detector settings (threshold, PCA, timeout flag, boosting).
        """
        cfg = config or DetectorConfig()
        spec: FeatureSpec = validate_table(df)
        cols = spec.columns_for(mode, with_timeout_flag=cfg.with_timeout_flag)
        x = feature_matrix(df, cols)
        y = df["label"].to_numpy(np.int64)
        pre = fit_detector_preprocessor(x, spec, cols, cfg, seed)
        with threadpool_limits(limits=cfg.n_threads):
            model = fit_hgb(pre.transform(x), y, cfg=cfg, seed=seed)
        trees = None if isinstance(model, float) else compile_trees(model)
        cause_model, cause_trees = None, None
        if "cause" in df.columns:
            cause_model = CauseModel.fit(
                x, df["cause"].to_numpy(np.int64), spec=spec, columns=cols, config=cfg, seed=seed
            )
            if not isinstance(cause_model.model, int):
                cause_trees = compile_trees(cause_model.model)
        logger.info(
            "online detector fitted on %d rows, %d inputs%s",
            len(df),
            pre.n_outputs,
            ", with the cause model" if cause_model is not None else "",
        )
        return cls(cols, pre, model, cfg.threshold, trees, cause_model, cause_trees)

    def _row(self, features_row: npt.ArrayLike | Mapping[str, float]) -> npt.NDArray[np.float64]:
        if isinstance(features_row, Mapping):
            try:
                return np.array([float(features_row[c]) for c in self.columns])
            except KeyError as exc:
                msg = f"feature row lacks column {exc.args[0]!r}"
                raise InputError(msg) from None
        row = np.asarray(features_row, dtype=np.float64).reshape(-1)
        if row.size != len(self.columns):
            msg = f"feature row needs {len(self.columns)} values, got {row.size}"
            raise InputError(msg)
        return row

    def score(self, features_row: npt.ArrayLike | Mapping[str, float]) -> tuple[float, bool]:
        """Score one state.

        Args:
            features_row: (d,) raw features in :attr:`columns` order, or column → value.

        Returns:
            ``(probability of unstable, is_abnormal)``.
        """
        z = self.preprocessor.transform(self._row(features_row))
        if self.trees is not None:
            p = self.trees.probability(z[0])
        else:
            p = float(hgb_probability(self.model, z)[0])
        return p, p >= self.threshold

    def cause_probabilities(
        self, features_row: npt.ArrayLike | Mapping[str, float]
    ) -> tuple[float, float, float, float]:
        """Probabilities of none, cyber, physical, cyber-physical for one state.

        Args:
            features_row: (d,) raw features in :attr:`columns` order, or column → value.
        """
        if self.cause_model is None:
            raise InputError("this detector has no cause model (fitted on a table without cause)")
        raw = self._row(features_row)
        cm = self.cause_model
        if self.cause_trees is None or isinstance(cm.model, int):
            p = cm.predict_proba(raw)[0]
        else:
            p = np.zeros(N_CAUSES)
            z = cm.preprocessor.transform(raw)[0]
            p[np.asarray(cm.model.classes_, dtype=np.int64)] = self.cause_trees.class_probabilities(
                z
            )
        return (float(p[0]), float(p[1]), float(p[2]), float(p[3]))

    def score_cause(
        self, features_row: npt.ArrayLike | Mapping[str, float]
    ) -> tuple[float, tuple[float, float, float, float]]:
        """``(probability of abnormal, cause probabilities in CAUSES order)`` of one state."""
        return self.score(features_row)[0], self.cause_probabilities(features_row)

    def score_batch(self, x: npt.ArrayLike) -> npt.NDArray[np.float64]:
        """(n,) probabilities for (n, d) raw rows (sklearn path, vectorised)."""
        return hgb_probability(self.model, self.preprocessor.transform(x))


def bench_online(detector: OnlineDetector, rows: npt.ArrayLike, *, repeats: int = 3) -> float:
    """Median µs per :meth:`OnlineDetector.score` call over ``rows`` (benchmark only).

    Args:
        detector: a fitted detector.
        rows: (n, d) raw rows to score one by one.
        repeats: passes over the rows; the median pass is reported.
    """
    x = np.asarray(rows, dtype=np.float64)
    detector.score(x[0])
    per_pass = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        for r in x:
            detector.score(r)
        per_pass.append((time.perf_counter() - t0) / x.shape[0] * 1e6)
    return float(np.median(per_pass))
