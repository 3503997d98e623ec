"""Benchmarks of the fusion stage (wall-clock; reported, never asserted in tests).

:func:`bench_tsne` times paper mode's stages on a synthetic RTS-24-shaped table (87
features) and the online detector's per-row latency; a CLI command may print its dict.
"""

from __future__ import annotations

import logging
import time
from typing import Any

import numpy as np

from gridresponder.fusion.detectors import DetectorConfig
from gridresponder.fusion.features import feature_matrix, validate_table
from gridresponder.fusion.online import OnlineDetector, bench_online
from gridresponder.fusion.paper import PaperConfig, cluster_map, embed
from gridresponder.fusion.synthetic import make_synthetic_table

logger = logging.getLogger(__name__)


def bench_tsne(
    n_rows: int = 5000, *, seed: int = 0, n_jobs: int = 1, config: PaperConfig | None = None
) -> dict[str, Any]:
    """Time PCA + openTSNE + k-means and the online detector on ``n_rows`` × 87 features.

    Args:
        n_rows: rows of the synthetic table (rounded up to whole scenario-days).
        seed: seeds the table and the methods.
        n_jobs: openTSNE threads.
        config: paper-mode settings (default :class:`PaperConfig` with ``n_jobs``).

    Returns:
        ``{"n_rows", "n_features", "n_pca_components", "tsne_s", "transform_100_s",
        "kmeans_s", "online_fit_s", "online_us_per_row"}``.
    """
    n_days = max(1, int(np.ceil(n_rows / (3 * 24))))
    df = make_synthetic_table(n_days=n_days, physical_shift_pu=0.03, seed=seed).head(n_rows)
    spec = validate_table(df)
    cols = spec.cyber_physical_columns
    x = feature_matrix(df, cols)
    cfg = config or PaperConfig(n_jobs=n_jobs)
    t0 = time.perf_counter()
    paper_map, emb, _ = embed(x, cols, seed=seed, config=cfg)
    t1 = time.perf_counter()
    paper_map.transform(x[:100])
    t2 = time.perf_counter()
    cluster_map(emb, seed=seed, config=cfg)
    t3 = time.perf_counter()
    det = OnlineDetector.fit(df, seed=seed, config=DetectorConfig())
    t4 = time.perf_counter()
    us = bench_online(det, feature_matrix(df, det.columns)[:500], repeats=3)
    return {
        "n_rows": len(df),
        "n_features": len(cols),
        "n_pca_components": paper_map.preprocessor.n_components,
        "tsne_s": round(t1 - t0, 3),
        "transform_100_s": round(t2 - t1, 3),
        "kmeans_s": round(t3 - t2, 3),
        "online_fit_s": round(t4 - t3, 3),
        "online_us_per_row": round(us, 1),
    }
