"""diag(H G⁻¹ Hᵀ) on both paths against numpy's dense inverse and an exact identity."""

from __future__ import annotations

import numpy as np
import numpy.typing as npt
import pytest
from scipy.sparse import csr_matrix

from gridresponder.respond import hat_diagonal as mod
from gridresponder.respond.hat_diagonal import hat_diagonal

_F64 = npt.NDArray[np.float64]
METHODS = ["dense", "sparse"]


def _reference(h: csr_matrix, w: _F64) -> _F64:
    dense = h.toarray()
    gain = dense.T @ (w[:, None] * dense)
    out: _F64 = np.einsum("ij,jk,ik->i", dense, np.linalg.inv(gain), dense)
    return out


def _grid_like(rng: np.random.Generator, m: int, n: int) -> csr_matrix:
    """Rows touching a few neighbouring states each (like a flow or an injection), plus one
    reading of every state (observable), columns unsorted and one entry stored twice."""
    rows: list[npt.NDArray[np.int64]] = [np.arange(n)]
    cols: list[npt.NDArray[np.int64]] = [np.arange(n)]
    for i in range(m):
        centre = int(rng.integers(0, n))
        nbrs = np.unique((centre + rng.integers(-4, 5, size=4)) % n)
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


@pytest.mark.parametrize("method", METHODS)
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_both_paths_give_the_dense_inverse_s_diagonal(method: str, seed: int) -> None:
    rng = np.random.default_rng(seed)
    h = _grid_like(rng, 120, 60)
    w = 10.0 ** rng.uniform(-3, 3, h.shape[0])  # badly scaled, as σ's are
    got = hat_diagonal(h, w, method=method)  # type: ignore[arg-type]
    np.testing.assert_allclose(got, _reference(h, w), rtol=1e-8, atol=1e-12)


@pytest.mark.parametrize("method", METHODS)
def test_the_weighted_diagonal_sums_to_the_number_of_states(method: str) -> None:
    """trace(W H G⁻¹ Hᵀ) = trace(G⁻¹ Hᵀ W H) = n: an identity, no reference solver."""
    rng = np.random.default_rng(9)
    h = _grid_like(rng, 300, 150)
    w = rng.uniform(0.5, 20.0, h.shape[0])
    got = hat_diagonal(h, w, method=method)  # type: ignore[arg-type]
    assert float(w @ got) == pytest.approx(150.0, rel=1e-9)
    assert np.all(w * got <= 1.0 + 1e-9) and np.all(got >= -1e-12)  # leverages in [0, 1]


@pytest.mark.parametrize("method", METHODS)
def test_a_gain_entry_that_cancels_to_zero_is_still_in_the_sparse_pattern(method: str) -> None:
    """Rows [1, 1, 0, 0] and [1, -1, 0, 0] at equal weights cancel G[0, 1] exactly, while
    states 0 and 1 stay coupled through 2 and 3: the factor's fill at (0, 1) then cancels
    too, and a recursion on the entries SuperLU reports would miss pairs it needs."""
    h = csr_matrix(
        np.array(
            [
                [1.0, 1.0, 0.0, 0.0],
                [1.0, -1.0, 0.0, 0.0],
                [1.0, 0.0, 1.0, 0.0],
                [0.0, 0.0, 1.0, 1.0],
                [0.0, 1.0, 0.0, 1.0],
                [0.0, 0.0, 1.0, 0.0],
                [0.0, 0.0, 0.0, 1.0],
            ]
        )
    )
    w = np.array([2.0, 2.0, 1.0, 1.5, 1.0, 3.0, 1.0])
    got = hat_diagonal(h, w, method=method)  # type: ignore[arg-type]
    np.testing.assert_allclose(got, _reference(h, w), rtol=1e-12)


@pytest.mark.parametrize("method", METHODS)
@pytest.mark.parametrize(
    ("rows", "w"),
    [
        ([[1.0, 1.0, 0.0], [2.0, 2.0, 0.0], [0.0, 0.0, 1.0]], [1.0, 1.0, 1.0]),  # rank 2
        ([[1.0, 0.0], [0.0, 1.0], [1.0, 1.0]], [1.0, -5.0, 1.0]),  # indefinite
        ([[1.0, 1.0], [1.0, 1.0 + 1e-9]], [1.0, 1.0]),  # singular to 18 digits
        ([[1.0, 0.0], [0.0, np.nan]], [1.0, 1.0]),
        ([[1.0, 0.0], [0.0, 1.0]], [1.0, np.inf]),
    ],
    ids=["rank-deficient", "indefinite", "near-singular", "nan", "inf"],
)
def test_a_gain_without_a_sound_inverse_is_an_error(
    method: str, rows: list[list[float]], w: list[float]
) -> None:
    with pytest.raises(np.linalg.LinAlgError):
        hat_diagonal(csr_matrix(np.array(rows)), np.array(w), method=method)  # type: ignore[arg-type]


def test_auto_is_the_sparse_path_above_the_threshold(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(mod, "SPARSE_ABOVE_STATES", 59)
    rng = np.random.default_rng(5)
    for n, path in ((60, "sparse"), (59, "dense")):
        h = _grid_like(rng, 2 * n, n)
        w = rng.uniform(1.0, 10.0, h.shape[0])
        auto = hat_diagonal(h, w)
        np.testing.assert_array_equal(auto, hat_diagonal(h, w, method=path))  # type: ignore[arg-type]
        np.testing.assert_allclose(auto, _reference(h, w), rtol=1e-9, atol=1e-12)
