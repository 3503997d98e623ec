"""The online detector: fitted once, then scores one state at a time (no t-SNE here).

The fitted path is log1p(RTT) → standardise → PCA over the physical columns (cyber columns
passed through) → HistGradientBoosting probability of *unstable*. sklearn's
``predict_proba`` costs about 1 ms for a single row (per-call validation and an OpenMP
region per tree), so :class:`OnlineDetector` compiles the fitted trees into flat numpy
arrays and walks all trees at once, level by level. The result equals ``predict_proba`` to
floating-point rounding (checked in the tests); when the model's internals ever change
shape, the detector falls back to ``predict_proba``.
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
from gridresponder.fusion.detectors import DetectorConfig, fit_hgb, hgb_probability
from gridresponder.fusion.features import FeatureSpec, feature_matrix, validate_table
from gridresponder.fusion.preprocess import Preprocessor, fit_preprocessor

logger = logging.getLogger(__name__)


@dataclass(frozen=True, slots=True, eq=False)
class CompiledTrees:
    """All trees of a binary HGB model as flat arrays (node ids are global).

    Attributes:
        roots: (n_trees,) root node of each tree.
        feature: (n_nodes,) split feature.
        threshold: (n_nodes,) go left when ``x[feature] <= threshold``.
        missing_left: (n_nodes,) go left when ``x[feature]`` is NaN.
        left: (n_nodes,) left child (self for a leaf).
        right: (n_nodes,) right child (self for a leaf).
        value: (n_nodes,) leaf values (raw log-odds contributions).
        baseline: raw log-odds of the initial prediction.
        depth: maximum tree depth (number of levels to walk).
    """

    roots: npt.NDArray[np.int64]
    feature: npt.NDArray[np.int64]
    threshold: npt.NDArray[np.float64]
    missing_left: npt.NDArray[np.bool_]
    left: npt.NDArray[np.int64]
    right: npt.NDArray[np.int64]
    value: npt.NDArray[np.float64]
    baseline: float
    depth: int

    def probability(self, z: npt.NDArray[np.float64]) -> float:
        """Probability of class 1 for one (d,) preprocessed row."""
        node = self.roots
        for _ in range(self.depth):
            xv = z[self.feature[node]]
            go_left = np.where(np.isnan(xv), self.missing_left[node], xv <= self.threshold[node])
            node = np.where(go_left, self.left[node], self.right[node])
        raw = self.baseline + float(self.value[node].sum())
        return float(1.0 / (1.0 + np.exp(-raw)))


def compile_trees(model: HistGradientBoostingClassifier) -> CompiledTrees | None:
    """Flatten a fitted binary HGB model; None when its internals are not as expected."""
    try:
        # sklearn has no public API for the fitted trees (the fallback covers a change)
        predictors = [p[0] for p in model._predictors]  # noqa: SLF001
        baseline = float(np.asarray(model._baseline_prediction).reshape(-1)[0])  # noqa: SLF001
        roots, feats, thr, miss, lefts, rights, vals = [], [], [], [], [], [], []
        offset, depth = 0, 0
        for pred in predictors:
            nodes = pred.nodes
            if np.any(nodes["is_categorical"]):
                return None
            n = nodes.shape[0]
            leaf = nodes["is_leaf"].astype(bool)
            own = np.arange(n, dtype=np.int64) + offset
            roots.append(offset)
            feats.append(np.where(leaf, 0, nodes["feature_idx"]).astype(np.int64))
            thr.append(nodes["num_threshold"].astype(np.float64))
            miss.append(nodes["missing_go_to_left"].astype(bool))
            lefts.append(np.where(leaf, own, nodes["left"].astype(np.int64) + offset))
            rights.append(np.where(leaf, own, nodes["right"].astype(np.int64) + offset))
            vals.append(np.where(leaf, nodes["value"], 0.0).astype(np.float64))
            depth = max(depth, int(nodes["depth"].max()))
            offset += n
    except (AttributeError, KeyError, IndexError, ValueError, TypeError):
        logger.warning("HGB internals not recognised; online scoring uses predict_proba")
        return None
    return CompiledTrees(
        np.asarray(roots, dtype=np.int64),
        np.concatenate(feats),
        np.concatenate(thr),
        np.concatenate(miss),
        np.concatenate(lefts),
        np.concatenate(rights),
        np.concatenate(vals),
        baseline,
        depth,
    )


@dataclass(frozen=True, slots=True, eq=False)
class OnlineDetector:
    """A fitted scaler + PCA + HGB scoring one state at a time.

    Attributes:
        columns: the feature columns a row must provide, in order.
        preprocessor: fitted log1p/scaler/PCA.
        model: the fitted HGB (or a constant probability if training had one class).
        threshold: probability at or above which a state is abnormal.
        trees: the compiled fast path (None: use ``predict_proba``).
    """

    columns: tuple[str, ...]
    preprocessor: Preprocessor
    model: HistGradientBoostingClassifier | float
    threshold: float
    trees: CompiledTrees | None

    @classmethod
    def fit(
        cls,
        df: pd.DataFrame,
        *,
        seed: int,
        mode: str = "cyber_physical",
        config: DetectorConfig | None = None,
    ) -> OnlineDetector:
        """Fit on every row of a feature table.

        Args:
            df: a feature table (validated here).
            seed: seeds PCA and the boosting.
            mode: ``"physical"`` or ``"cyber_physical"``.
            config: detector settings (threshold, PCA, timeout flag, boosting).
        """
        cfg = config or DetectorConfig()
        spec: FeatureSpec = validate_table(df)
        cols = spec.columns_for(mode, with_timeout_flag=cfg.with_timeout_flag)
        x = feature_matrix(df, cols)
        y = df["label"].to_numpy(np.int64)
        passthrough = tuple(c for c in cols if c in spec.cyber_columns + spec.flag_columns)
        pre = fit_preprocessor(x, cols, use_pca=cfg.use_pca, passthrough=passthrough, seed=seed)
        with threadpool_limits(limits=cfg.n_threads):
            model = fit_hgb(pre.transform(x), y, cfg=cfg, seed=seed)
        trees = None if isinstance(model, float) else compile_trees(model)
        logger.info("online detector fitted on %d rows, %d inputs", len(df), pre.n_outputs)
        return cls(cols, pre, model, cfg.threshold, trees)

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
