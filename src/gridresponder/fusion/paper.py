"""The paper's data-fusion method ("paper mode"; DNP3.md §D.3).

Pipeline, run once with the physical features and once with the cyber-physical ones:

1. log1p(``rtt_ms``, and non-negative ``cy_*`` columns), then standardise every column;
2. PCA keeping 95 % of the variance, at most 50 components, over |V|, angle and |I| (every
   other column, the RTT among them, is standardised and appended unrotated, as in the
   detectors: otherwise the 95 % rule drops its ~1 % share of the variance and both
   feature sets give the same map);
3. t-SNE to 2-D with openTSNE (``perplexity`` 30, PCA initialisation, seeded), so that new
   states can be placed on the fitted map (:meth:`PaperMap.transform`);
4. cluster the 2-D map, k-means with k = 2 (or sklearn's HDBSCAN as an option);
5. map each cluster to stable/unstable by the majority of its true labels (a tie, or the
   HDBSCAN noise group's tie, goes to *unstable*);
6. precision, recall and F1 of the unstable class (eq. 1).

**These scores are transductive.** The map and the clusters are fitted on the very points
they are scored on, and the true labels choose the cluster → class mapping, so the numbers
are optimistic: they describe how well the classes separate on the map, not how a deployed
detector would do on unseen data (see :mod:`gridresponder.fusion.detectors` for that).
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from typing import Literal

import numpy as np
import numpy.typing as npt
import openTSNE
import pandas as pd
from sklearn.cluster import HDBSCAN, KMeans
from threadpoolctl import threadpool_limits

from gridresponder.errors import InputError
from gridresponder.fusion.features import FeatureSpec, feature_matrix
from gridresponder.fusion.metrics import Scores, precision_recall_f1
from gridresponder.fusion.preprocess import Preprocessor, fit_preprocessor

logger = logging.getLogger(__name__)

Clusterer = Literal["kmeans", "hdbscan"]
MIN_ROWS = 10


@dataclass(frozen=True, slots=True)
class PaperConfig:
    """Settings of paper mode.

    Attributes:
        perplexity: t-SNE perplexity; lowered to (n-1)/3 (logged, recorded) on small data.
        n_iter: t-SNE optimisation iterations after early exaggeration.
        early_exaggeration_iter: t-SNE early-exaggeration iterations.
        variance: PCA cumulative variance to keep.
        max_components: PCA component cap.
        clusterer: ``"kmeans"`` (k = 2) or ``"hdbscan"``.
        hdbscan_min_cluster_size: HDBSCAN ``min_cluster_size``.
        n_jobs: openTSNE threads, and the OpenMP/BLAS thread limit for PCA and k-means.
        gradient: openTSNE ``negative_gradient_method``; ``"auto"`` = Barnes-Hut below
            20,000 rows, FFT above. Measured here (2 shared cores, numpy FFT): 5,000 x 87
            BH 15.4 s vs FFT 18.2 s; 1,728 x 87 BH 7.2 s vs FFT 19.4 s (FFT has a large
            fixed cost at these sizes; openTSNE's own "auto" picks FFT).
    """

    perplexity: float = 30.0
    n_iter: int = 500
    early_exaggeration_iter: int = 250
    variance: float = 0.95
    max_components: int = 50
    clusterer: Clusterer = "kmeans"
    hdbscan_min_cluster_size: int = 15
    n_jobs: int = 1
    gradient: Literal["auto", "bh", "fft"] = "auto"

    def __post_init__(self) -> None:
        if self.perplexity <= 0 or self.n_iter < 1 or self.early_exaggeration_iter < 0:
            raise InputError("t-SNE needs perplexity > 0, n_iter >= 1, early_exaggeration >= 0")
        if self.gradient not in ("auto", "bh", "fft"):
            msg = f"unknown t-SNE gradient method {self.gradient!r} (auto, bh, fft)"
            raise InputError(msg)
        if self.clusterer not in ("kmeans", "hdbscan"):
            msg = f"unknown clusterer {self.clusterer!r} (kmeans, hdbscan)"
            raise InputError(msg)


@dataclass(frozen=True, slots=True, eq=False)
class PaperMap:
    """A fitted preprocessing + t-SNE map that can place new states.

    Attributes:
        preprocessor: the fitted log1p/scaler/PCA.
        embedding: the openTSNE embedding object of the training points.
    """

    preprocessor: Preprocessor
    embedding: openTSNE.TSNEEmbedding

    def transform(self, x: npt.ArrayLike) -> npt.NDArray[np.float64]:
        """Place new states on the fitted 2-D map.

        Args:
            x: (n, d) raw features in ``preprocessor.columns`` order.

        Returns:
            (n, 2) map coordinates.
        """
        z = self.preprocessor.transform(x)
        with threadpool_limits(limits=1):
            return np.asarray(self.embedding.transform(z), dtype=np.float64)


@dataclass(frozen=True, slots=True, eq=False)
class PaperResult:
    """Paper mode on one feature set.

    Attributes:
        mode: ``"physical"`` or ``"cyber_physical"``.
        scores: precision/recall/F1 of the unstable class (transductive).
        transductive: always True: the scores are in-sample (see the module docstring).
        n_rows: number of states embedded.
        n_pca_components: components kept by PCA.
        pca_variance: cumulative explained variance of the kept components.
        perplexity: the perplexity actually used.
        clusterer: clustering algorithm.
        embedding: (n, 2) t-SNE coordinates.
        clusters: (n,) cluster ids (-1 = HDBSCAN noise).
        predicted: (n,) predicted labels after the majority mapping.
        labels: (n,) the true labels.
        map: the fitted map (for :meth:`PaperMap.transform`).
    """

    mode: str
    scores: Scores
    transductive: bool
    n_rows: int
    n_pca_components: int
    pca_variance: float
    perplexity: float
    clusterer: str
    embedding: npt.NDArray[np.float64]
    clusters: npt.NDArray[np.int64]
    predicted: npt.NDArray[np.int64]
    labels: npt.NDArray[np.int64]
    map: PaperMap

    def to_dict(self) -> dict[str, float | bool]:
        """``{"precision", "recall", "f1", "transductive"}``."""
        return {**self.scores.to_dict(), "transductive": self.transductive}


def majority_mapping(
    clusters: npt.ArrayLike, labels: npt.ArrayLike
) -> tuple[dict[int, int], npt.NDArray[np.int64]]:
    """Map each cluster to the majority true label (ties → 1, unstable).

    Args:
        clusters: (n,) integer cluster ids (noise -1 is treated as one more group).
        labels: (n,) true labels 0/1.

    Returns:
        ``{cluster: label}`` and the (n,) predicted labels.
    """
    c = np.asarray(clusters, dtype=np.int64).reshape(-1)
    y = np.asarray(labels, dtype=np.int64).reshape(-1)
    mapping: dict[int, int] = {}
    for cid in np.unique(c):
        members = y[c == cid]
        mapping[int(cid)] = int(2 * members.sum() >= members.size)
    predicted = np.array([mapping[int(k)] for k in c], dtype=np.int64)
    return mapping, predicted


def embed(
    x: npt.ArrayLike,
    columns: tuple[str, ...],
    *,
    seed: int,
    config: PaperConfig | None = None,
    passthrough: tuple[str, ...] = (),
) -> tuple[PaperMap, npt.NDArray[np.float64], float]:
    """Preprocess and embed states with openTSNE.

    Args:
        x: (n, d) raw features.
        columns: the d column names.
        seed: seeds PCA and t-SNE.
        config: paper-mode settings.
        passthrough: columns standardised but kept out of PCA (the RTT: one column of 87
            carries ~1 % of the variance, so the 95 % rule would drop it and the
            cyber-physical map would equal the physical one).

    Returns:
        The fitted map, the (n, 2) embedding and the perplexity used.
    """
    cfg = config or PaperConfig()
    arr = np.asarray(x, dtype=np.float64)
    n = arr.shape[0]
    if n < MIN_ROWS:
        msg = f"paper mode needs at least {MIN_ROWS} rows, got {n}"
        raise InputError(msg)
    with threadpool_limits(limits=cfg.n_jobs):
        pre = fit_preprocessor(
            arr,
            columns,
            variance=cfg.variance,
            max_components=cfg.max_components,
            passthrough=passthrough,
            seed=seed,
        )
    z = pre.transform(arr)
    perplexity = min(cfg.perplexity, (n - 1) / 3.0)
    if perplexity < cfg.perplexity:
        logger.warning(
            "t-SNE perplexity lowered from %g to %g (%d rows)", cfg.perplexity, perplexity, n
        )
    tsne = openTSNE.TSNE(
        n_components=2,
        perplexity=perplexity,
        initialization="pca",
        n_iter=cfg.n_iter,
        early_exaggeration_iter=cfg.early_exaggeration_iter,
        random_state=seed,
        n_jobs=cfg.n_jobs,
        neighbors="exact" if n < 1000 else "auto",
        negative_gradient_method=(
            ("bh" if n < 20_000 else "fft") if cfg.gradient == "auto" else cfg.gradient
        ),
        verbose=False,
    )
    with threadpool_limits(limits=cfg.n_jobs):
        emb = tsne.fit(z)
    return PaperMap(pre, emb), np.asarray(emb, dtype=np.float64).copy(), float(perplexity)


def cluster_map(
    embedding: npt.NDArray[np.float64], *, seed: int, config: PaperConfig | None = None
) -> npt.NDArray[np.int64]:
    """Cluster a (n, 2) map: k-means k = 2 or HDBSCAN; returns (n,) cluster ids."""
    cfg = config or PaperConfig()
    with threadpool_limits(limits=cfg.n_jobs):
        if cfg.clusterer == "kmeans":
            km = KMeans(n_clusters=2, n_init=10, random_state=seed).fit(embedding)
            return np.asarray(km.labels_, dtype=np.int64)
        size = max(2, min(cfg.hdbscan_min_cluster_size, embedding.shape[0] // 2))
        hd = HDBSCAN(min_cluster_size=size).fit(embedding)
        return np.asarray(hd.labels_, dtype=np.int64)


def run_paper_mode(
    df: pd.DataFrame,
    spec: FeatureSpec,
    mode: str,
    *,
    seed: int,
    config: PaperConfig | None = None,
) -> PaperResult:
    """Run the paper's PCA → t-SNE → clustering method on one feature set.

    The returned scores are **transductive** (in-sample; labels pick the cluster mapping).

    Args:
        df: a validated feature table.
        spec: its feature spec.
        mode: ``"physical"`` or ``"cyber_physical"`` (the paper's 86 or 87 features on a v1
            RTS-24 table; every physical / every feature column on a v2 table).
        seed: seeds PCA, t-SNE and k-means; the same seed gives the same result.
        config: paper-mode settings.
    """
    cfg = config or PaperConfig()
    columns = spec.columns_for(mode)
    labels = df["label"].to_numpy(np.int64)
    x = feature_matrix(df, columns)
    paper_map, emb, perplexity = embed(
        x, columns, seed=seed, config=cfg, passthrough=spec.passthrough(columns)
    )
    clusters = cluster_map(emb, seed=seed, config=cfg)
    _, predicted = majority_mapping(clusters, labels)
    scores = precision_recall_f1(labels, predicted)
    pre = paper_map.preprocessor
    logger.info(
        "paper mode %s: %d rows, %d PCs, F1 %.3f (transductive)",
        mode,
        len(df),
        pre.n_components,
        scores.f1,
    )
    return PaperResult(
        mode=mode,
        scores=scores,
        transductive=True,
        n_rows=len(df),
        n_pca_components=pre.n_components,
        pca_variance=float(pre.explained_variance_ratio.sum()),
        perplexity=perplexity,
        clusterer=cfg.clusterer,
        embedding=emb,
        clusters=clusters,
        predicted=predicted,
        labels=labels,
        map=paper_map,
    )
