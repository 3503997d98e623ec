"""diag(H G⁻¹ Hᵀ) on both paths against numpy's dense inverse."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.sparse import csr_matrix

from gridresponder.respond.hat_diagonal import hat_diagonal


def _reference(h: csr_matrix, w: np.ndarray) -> np.ndarray:
    dense = h.toarray()
    gain = dense.T @ (w[:, None] * dense)
    return np.einsum("ij,jk,ik->i", dense, np.linalg.inv(gain), dense)


def _grid_like(rng: np.random.Generator, m: int, n: int) -> csr_matrix:
    """Rows touching a few neighbouring states each (like a flow or an injection), plus one
    reading of every state (observable), stored unsorted and with one entry twice."""
    rows, cols = [np.arange(n)], [np.arange(n)]
    for i in range(m):
        c = int(rng.integers(0, n))
        nbrs = np.unique((c + rng.integers(-4, 5, size=4)) % n)
        rows.append(np.full(len(nbrs), n + i))
        cols.append(nbrs)
    r, c = np.concatenate(rows), np.concatenate(cols)
    r, c = np.append(r, n), np.append(c, c[r == n][0])  # the first entry of row n, again
    order = rng.permutation(len(r))
    order = order[np.argsort(r[order], kind="stable")]  # rows in order, columns shuffled
    ptr = np.searchsorted(r[order], np.arange(n + m + 1))
    h = csr_matrix((rng.normal(size=len(r)), c[order], ptr), shape=(n + m, n))
    assert not h.has_canonical_format
    return h


@pytest.mark.parametrize("method", ["dense", "sparse"])
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_both_paths_give_the_dense_inverse_s_diagonal(method: str, seed: int) -> None:
    rng = np.random.default_rng(seed)
    h = _grid_like(rng, 120, 60)
    w = rng.uniform(0.5, 50.0, h.shape[0])
    got = hat_diagonal(h, w, method=method)  # type: ignore[arg-type]
    np.testing.assert_allclose(got, _reference(h, w), rtol=1e-9, atol=1e-12)


def test_a_gain_entry_that_cancels_to_zero_is_still_in_the_sparse_pattern() -> None:
    """Rows [1, 1, 0] and [1, -1, 0] at equal weights cancel G[0, 1] exactly; the factor's
    reported entries then miss pairs that the recursion needs."""
    h = csr_matrix(
        np.array(
            [[1.0, 1.0, 0.0], [1.0, -1.0, 0.0], [0.0, 1.0, 1.0], [0.0, 0.0, 1.0], [1.0, 0.0, 0.5]]
        )
    )
    w = np.array([2.0, 2.0, 1.0, 3.0, 1.5])
    for method in ("dense", "sparse"):
        got = hat_diagonal(h, w, method=method)  # type: ignore[arg-type]
        np.testing.assert_allclose(got, _reference(h, w), rtol=1e-12)


def test_an_unobservable_gain_is_an_error_on_both_paths() -> None:
    h = csr_matrix(np.array([[1.0, 1.0, 0.0], [2.0, 2.0, 0.0], [0.0, 0.0, 1.0]]))  # rank 2
    for method in ("dense", "sparse"):
        with pytest.raises(np.linalg.LinAlgError):
            hat_diagonal(h, np.ones(3), method=method)  # type: ignore[arg-type]


def test_auto_is_the_sparse_path_above_the_threshold_and_the_dense_below(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    from gridresponder.respond import hat_diagonal as mod

    monkeypatch.setattr(mod, "SPARSE_ABOVE_STATES", 59)
    rng = np.random.default_rng(5)
    for n, path in ((60, "sparse"), (59, "dense")):
        h = _grid_like(rng, 2 * n, n)
        w = rng.uniform(1.0, 10.0, h.shape[0])
        auto, other = hat_diagonal(h, w), hat_diagonal(h, w, method=path)  # type: ignore[arg-type]
        np.testing.assert_array_equal(auto, other)  # the same arithmetic, bit for bit
        assert not np.array_equal(
            auto, hat_diagonal(h, w, method=({"dense", "sparse"} - {path}).pop())
        )  # type: ignore[arg-type]
