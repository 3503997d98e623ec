"""Fitted HistGradientBoosting trees flattened into numpy arrays, walked all at once.

sklearn's ``predict_proba`` costs about 1 ms for a single row (per-call validation and an
OpenMP region per tree), so the online detector compiles the fitted trees into flat arrays
and walks every tree at once, level by level. A binary model has one tree per boosting
iteration (raw log-odds, sigmoid); a K-class model (K > 2) has K per iteration
(``_predictors[i][k]``, raw scores per class, softmax). The result equals
``predict_proba`` to floating-point rounding (checked in the tests); when the model's
internals ever change shape, :func:`compile_trees` returns None and callers fall back to
``predict_proba``.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
from sklearn.ensemble import HistGradientBoostingClassifier

logger = logging.getLogger(__name__)


@dataclass(frozen=True, slots=True, eq=False)
class CompiledTrees:
    """All trees of an HGB classifier as flat arrays (node ids are global).

    Attributes:
        roots: (n_trees,) root node of each tree.
        output: (n_trees,) the raw-score output each tree adds to (0 for a binary model,
            the class position k for a multi-class one).
        feature: (n_nodes,) split feature.
        threshold: (n_nodes,) go left when ``x[feature] <= threshold``.
        missing_left: (n_nodes,) go left when ``x[feature]`` is NaN.
        left: (n_nodes,) left child (self for a leaf).
        right: (n_nodes,) right child (self for a leaf).
        value: (n_nodes,) leaf values (raw-score contributions; 0 on split nodes).
        baseline: (n_outputs,) raw scores of the initial prediction.
        depth: maximum tree depth (number of levels to walk).
    """

    roots: npt.NDArray[np.int64]
    output: npt.NDArray[np.int64]
    feature: npt.NDArray[np.int64]
    threshold: npt.NDArray[np.float64]
    missing_left: npt.NDArray[np.bool_]
    left: npt.NDArray[np.int64]
    right: npt.NDArray[np.int64]
    value: npt.NDArray[np.float64]
    baseline: npt.NDArray[np.float64]
    depth: int

    @property
    def n_outputs(self) -> int:
        """1 for a binary model, K for a K-class one."""
        return int(self.baseline.size)

    def raw(self, z: npt.NDArray[np.float64]) -> npt.NDArray[np.float64]:
        """(n_outputs,) raw scores for one (d,) preprocessed row."""
        node = self.roots
        for _ in range(self.depth):
            xv = z[self.feature[node]]
            go_left = np.where(np.isnan(xv), self.missing_left[node], xv <= self.threshold[node])
            node = np.where(go_left, self.left[node], self.right[node])
        leaf = np.bincount(self.output, weights=self.value[node], minlength=self.n_outputs)
        return np.asarray(self.baseline + leaf, dtype=np.float64)

    def probability(self, z: npt.NDArray[np.float64]) -> float:
        """Probability of class 1 of a binary model for one (d,) preprocessed row."""
        return float(1.0 / (1.0 + np.exp(-self.raw(z)[0])))

    def class_probabilities(self, z: npt.NDArray[np.float64]) -> npt.NDArray[np.float64]:
        """(n_classes,) probabilities in ``model.classes_`` order for one (d,) row."""
        raw = self.raw(z)
        if raw.size == 1:
            p = float(1.0 / (1.0 + np.exp(-raw[0])))
            return np.array([1.0 - p, p])
        e = np.exp(raw - raw.max())
        return np.asarray(e / e.sum(), dtype=np.float64)


def compile_trees(model: HistGradientBoostingClassifier) -> CompiledTrees | None:
    """Flatten a fitted HGB classifier; None when its internals are not as expected."""
    try:
        # sklearn has no public API for the fitted trees (the fallback covers a change)
        iterations = model._predictors  # noqa: SLF001
        baseline = np.asarray(model._baseline_prediction, dtype=np.float64).reshape(-1)  # noqa: SLF001
        per_iter = len(iterations[0])
        if per_iter != baseline.size or any(len(it) != per_iter for it in iterations):
            raise ValueError("trees per iteration disagree with the baseline")
        roots, outs, feats, thr, miss, lefts, rights, vals = [], [], [], [], [], [], [], []
        offset, depth = 0, 0
        for it in iterations:
            for k, pred in enumerate(it):
                nodes = pred.nodes
                if np.any(nodes["is_categorical"]):
                    return None
                n = nodes.shape[0]
                leaf = nodes["is_leaf"].astype(bool)
                own = np.arange(n, dtype=np.int64) + offset
                roots.append(offset)
                outs.append(k)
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
        np.asarray(outs, dtype=np.int64),
        np.concatenate(feats),
        np.concatenate(thr),
        np.concatenate(miss),
        np.concatenate(lefts),
        np.concatenate(rights),
        np.concatenate(vals),
        baseline,
        depth,
    )
