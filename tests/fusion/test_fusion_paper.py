from __future__ import annotations

import dataclasses

import numpy as np
import pandas as pd
import pytest
from fusion_helpers import FAST_TSNE, blob_table

from gridresponder.errors import InputError
from gridresponder.fusion.features import FeatureSpec, feature_matrix
from gridresponder.fusion.paper import PaperConfig, majority_mapping, run_paper_mode


def test_majority_mapping_by_hand() -> None:
    clusters = [0, 0, 0, 1, 1, 1, 1, -1, -1]
    labels = [1, 1, 0, 0, 0, 0, 1, 1, 0]  # c0: 2/3 unstable; c1: 1/4; noise: tie -> 1
    mapping, pred = majority_mapping(clusters, labels)
    assert mapping == {0: 1, 1: 0, -1: 1}
    np.testing.assert_array_equal(pred, [1, 1, 1, 0, 0, 0, 0, 1, 1])


@pytest.mark.parametrize("mode", ["physical", "cyber_physical"])
def test_separable_blobs_are_found(spec24: FeatureSpec, mode: str) -> None:
    df = blob_table(spec24)
    res = run_paper_mode(df, spec24, mode, seed=7, config=FAST_TSNE)
    assert res.transductive is True
    assert res.to_dict()["transductive"] is True
    assert res.scores.f1 == pytest.approx(1.0)
    assert res.embedding.shape == (len(df), 2)
    assert 1 <= res.n_pca_components <= 50
    assert res.pca_variance >= 0.95 or res.n_pca_components == 50


def test_hdbscan_option(spec24: FeatureSpec) -> None:
    df = blob_table(spec24)
    cfg = dataclasses.replace(FAST_TSNE, clusterer="hdbscan", hdbscan_min_cluster_size=10)
    res = run_paper_mode(df, spec24, "physical", seed=7, config=cfg)
    assert res.clusterer == "hdbscan"
    assert res.scores.recall == pytest.approx(1.0)
    assert res.scores.f1 > 0.9


def test_seeded_and_reproducible(table: pd.DataFrame, spec24: FeatureSpec) -> None:
    a = run_paper_mode(table, spec24, "cyber_physical", seed=11, config=FAST_TSNE)
    b = run_paper_mode(table, spec24, "cyber_physical", seed=11, config=FAST_TSNE)
    np.testing.assert_array_equal(a.embedding, b.embedding)
    np.testing.assert_array_equal(a.clusters, b.clusters)
    assert a.scores == b.scores


def test_transform_places_new_points_near_their_class(spec24: FeatureSpec) -> None:
    df = blob_table(spec24, seed=1)
    res = run_paper_mode(df, spec24, "physical", seed=3, config=FAST_TSNE)
    new = blob_table(spec24, n_groups=2, rows_per_group=5, seed=99)
    xy = res.map.transform(feature_matrix(new, spec24.physical_columns))
    assert xy.shape == (10, 2)
    centres = {k: res.embedding[res.labels == k].mean(axis=0) for k in (0, 1)}
    for point, lab in zip(xy, new["label"], strict=True):
        d0 = np.linalg.norm(point - centres[0])
        d1 = np.linalg.norm(point - centres[1])
        assert (d1 < d0) == bool(lab)


def test_small_tables_and_bad_config(spec24: FeatureSpec) -> None:
    df = blob_table(spec24, n_groups=2, rows_per_group=4)
    with pytest.raises(InputError):
        run_paper_mode(df, spec24, "physical", seed=0, config=FAST_TSNE)
    with pytest.raises(InputError):
        PaperConfig(clusterer="spectral")  # type: ignore[arg-type]
    small = blob_table(spec24, n_groups=2, rows_per_group=15)
    res = run_paper_mode(small, spec24, "physical", seed=0, config=FAST_TSNE)
    assert res.perplexity == pytest.approx((30 - 1) / 3)
