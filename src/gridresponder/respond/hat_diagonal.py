"""diag(H G⁻¹ Hᵀ) of a WLS estimate: what the normalized residuals' variances need.

With G = Hᵀ W H the gain, a residual's variance is Ω_ii = σ_i² − h_i G⁻¹ h_iᵀ (the state
estimator's bad-data test divides by its root). h_i G⁻¹ h_iᵀ needs G⁻¹ only at the pairs of
states that share a measurement row, which is the pattern of G itself. Two ways to get it:

* **dense** (small grids): G's Cholesky factor and LAPACK's ``potri`` give all of G⁻¹
  (n³ flops together, n² memory).
* **sparse** (large grids): SuperLU's factor G = L D Lᵀ in a fill-reducing symmetric order,
  then Takahashi's recursion computes G⁻¹ on the factor's pattern only, column by column from
  the last: for column c with below-diagonal rows S and factor entries l,
  ``Z[S, c] = −Z[S, S] l`` and ``Z[c, c] = 1/d_c − lᵀ Z[S, c]``. Z[S, S] lies in the pattern
  because S is a clique of the filled graph. Memory is the factor's pattern, not n². The
  pattern is the symbolic factor (elimination-tree unions), not the entries SuperLU reports:
  those leave out entries that cancelled to 0, and the recursion needs them.

A gain that is not positive definite, or so close to singular that a pivot keeps fewer than
about 3 of its digits (a pivot below ``n · eps`` of its diagonal entry), raises
:class:`numpy.linalg.LinAlgError`, as do non-finite inputs: the estimator then reports no
statistics rather than wrong ones.

On case1354pegase (2,707 states, 7,532 measurements, one BLAS thread) the dense path takes
0.62–0.83 s, the sparse 0.15 s and the triangular solve of L⁻¹ Hᵀ that was here before 1.46 s
(after a 0.23 s Cholesky). Both paths agree with numpy's dense inverse (tests).
"""

from __future__ import annotations

import functools
from typing import Literal

import numpy as np
import numpy.typing as npt
from scipy.linalg import cholesky
from scipy.linalg.lapack import dpotri
from scipy.sparse import coo_matrix, csc_matrix, csr_matrix
from scipy.sparse.linalg import splu

_F64 = npt.NDArray[np.float64]
_I64 = npt.NDArray[np.int64]

#: Above this many states the sparse path is the faster (illinois200's 399: dense 2 ms,
#: sparse 20 ms; case1354pegase's 2,707: dense 0.62–0.83 s, sparse 0.15 s).
SPARSE_ABOVE_STATES = 1000

Method = Literal["auto", "dense", "sparse"]


def hat_diagonal(h: csr_matrix, w: _F64, method: Method = "auto") -> _F64:
    """diag(H G⁻¹ Hᵀ) with G = Hᵀ diag(w) H.

    Args:
        h: (m, n) measurement Jacobian.
        w: (m,) weights 1/σ² (> 0).
        method: ``dense``, ``sparse`` or ``auto`` (sparse above :data:`SPARSE_ABOVE_STATES`).

    Returns:
        (m,) the diagonal.

    Raises:
        numpy.linalg.LinAlgError: G is not positive definite, or numerically singular, or
            an input is not finite.
    """
    h = csr_matrix(h, dtype=float)
    w = np.asarray(w, dtype=float)
    if not (np.all(np.isfinite(h.data)) and np.all(np.isfinite(w))):
        raise np.linalg.LinAlgError("non-finite Jacobian or weights")
    m, n = h.shape
    pairs = _RowPairs.of(h)
    gain = pairs.gain(w, n)
    sparse = method == "sparse" or (method == "auto" and n > SPARSE_ABOVE_STATES)
    g_inv = _selected_inverse(gain, pairs) if sparse else _dense_inverse(gain, pairs)
    return np.bincount(pairs.row, weights=pairs.hh * g_inv, minlength=m).astype(float)


class _RowPairs:
    """Every ordered pair (a, b) of stored entries within a row of H.

    Attributes (each of length p, the number of pairs): ``row`` the row, ``j`` and ``k`` the
    columns of a and b, ``hh`` the product of their values.
    """

    def __init__(self, row: _I64, j: _I64, k: _I64, hh: _F64) -> None:
        self.row, self.j, self.k, self.hh = row, j, k, hh

    @classmethod
    def of(cls, h: csr_matrix) -> _RowPairs:
        ptr, col, val = h.indptr, h.indices.astype(np.int64), h.data
        count = np.diff(ptr)
        row = np.repeat(np.arange(h.shape[0]), count)  # the row of each stored entry
        rep = count[row]
        a = np.repeat(np.arange(len(col)), rep)  # entry a, once per entry b of its row
        b = np.repeat(ptr[row], rep) + np.arange(len(a)) - np.repeat(np.cumsum(rep) - rep, rep)
        return cls(row[a], col[a], col[b], val[a] * val[b])

    def gain(self, w: _F64, n: int) -> csc_matrix:
        """(n, n) G = Hᵀ diag(w) H, every pair stored, also where its sum cancels to 0."""
        return coo_matrix((w[self.row] * self.hh, (self.j, self.k)), shape=(n, n)).tocsc()


def _too_small(pivot: _F64, diagonal: _F64) -> bool:
    """Some pivot is ≤ 0 or below ``n · eps`` of its diagonal entry (numerically singular).

    Args:
        pivot: (n,) the factor's pivots (d, or diag(L)² of a Cholesky factor).
        diagonal: (n,) G's diagonal, in the same order.
    """
    return bool(np.any(pivot <= len(pivot) * np.finfo(float).eps * np.abs(diagonal)))


def _dense_inverse(gain: csc_matrix, pairs: _RowPairs) -> _F64:
    """(p,) G⁻¹ at the pairs' (j, k), from all of G⁻¹ (Cholesky, then ``potri``)."""
    g = gain.toarray()
    low = cholesky(g, lower=True)  # raises LinAlgError where not positive definite
    if _too_small(np.diag(low) ** 2, np.diag(g)):
        raise np.linalg.LinAlgError("the gain matrix is not positive definite (numerically)")
    inv, info = dpotri(low, lower=1)  # G⁻¹ in its lower triangle
    if info != 0:
        raise np.linalg.LinAlgError(f"potri: info {info}")
    j, k = pairs.j, pairs.k
    out: _F64 = inv[np.maximum(j, k), np.minimum(j, k)]
    return out


def _selected_inverse(gain: csc_matrix, pairs: _RowPairs) -> _F64:
    """(p,) G⁻¹ at the pairs' (j, k), by Takahashi's recursion (module docstring)."""
    n = gain.shape[0]
    try:
        lu = splu(
            gain, permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.0,
            options={"SymmetricMode": True},
        )  # fmt: skip
    except RuntimeError as exc:  # SuperLU: "Factor is exactly singular"
        raise np.linalg.LinAlgError(str(exc)) from exc
    perm = np.asarray(lu.perm_c, dtype=np.int64)  # original index -> factor's index
    if not np.array_equal(lu.perm_r, perm):  # the recursion needs G = L D Lᵀ, one order
        raise np.linalg.LinAlgError("SuperLU left the symmetric order")
    d = lu.U.diagonal()
    diag_g = np.empty(n)
    diag_g[perm] = gain.diagonal()
    if _too_small(d, diag_g):  # a pivot ≤ 0 included
        raise np.linalg.LinAlgError("the gain matrix is not positive definite (numerically)")
    pj, pk = perm[pairs.j], perm[pairs.k]
    struct = _symbolic_columns(pj, pk, n)
    # Z below the diagonal, column after column on the symbolic pattern: column c's entries
    # sit at start[c]:start[c+1], keyed c·n + row (ascending, for searchsorted)
    start = np.concatenate([[0], np.cumsum([len(s) for s in struct])])
    key = np.concatenate([c * n + s for c, s in enumerate(struct)] or [np.zeros(0, np.int64)])
    z_low, z_diag = np.zeros(len(key)), np.zeros(n)
    factor = lu.L.tocsc()  # unit lower triangular, entries that cancelled to 0 left out
    fptr, find, fval = factor.indptr, factor.indices, factor.data
    work = np.zeros(n)
    for c in range(n - 1, -1, -1):
        s = struct[c]
        if not len(s):
            z_diag[c] = 1.0 / d[c]
            continue
        rows = find[fptr[c] : fptr[c + 1]]
        work[rows] = fval[fptr[c] : fptr[c + 1]]
        lc = work[s]
        work[rows] = 0.0
        zss = np.diag(z_diag[s])  # Z[S, S], from the columns after c
        iu, ju = _upper(len(s))
        if len(iu):
            zss[iu, ju] = zss[ju, iu] = z_low[np.searchsorted(key, s[iu] * n + s[ju])]
        zc = -(zss @ lc)
        z_low[start[c] : start[c + 1]] = zc
        z_diag[c] = 1.0 / d[c] - lc @ zc
    lo, hi = np.minimum(pj, pk), np.maximum(pj, pk)
    off = lo != hi
    out = z_diag[lo]
    out[off] = z_low[np.searchsorted(key, lo[off] * n + hi[off])]
    return out


@functools.lru_cache(maxsize=64)
def _upper(size: int) -> tuple[_I64, _I64]:
    """``np.triu_indices(size, 1)``, the last 64 sizes kept (the recursion asks once a column)."""
    iu, ju = np.triu_indices(size, 1)
    return iu.astype(np.int64), ju.astype(np.int64)


def _symbolic_columns(pj: _I64, pk: _I64, n: int) -> list[_I64]:
    """Below-diagonal rows (sorted) of each column of the Cholesky factor of a pattern.

    Args:
        pj: (p,) the pattern's entries' rows, in the factor's order.
        pk: (p,) their columns (either triangle: each entry is folded below the diagonal).
        n: the pattern's size.

    Returns:
        n arrays: column c's rows are its own below-diagonal entries and its children's rows
        other than c; its parent in the elimination tree is its first row.
    """
    lower = coo_matrix(
        (np.ones(len(pj)), (np.maximum(pj, pk), np.minimum(pj, pk))), shape=(n, n)
    ).tocsc()
    lower.sum_duplicates()
    ptr, ind = lower.indptr, lower.indices.astype(np.int64)
    struct: list[_I64] = []
    children: list[list[int]] = [[] for _ in range(n)]
    for c in range(n):
        own = ind[ptr[c] : ptr[c + 1]]
        own = own[own > c]
        if children[c]:
            s = np.unique(np.concatenate([own, *(struct[ch][1:] for ch in children[c])]))
        else:
            s = own
        struct.append(s)
        if len(s):
            children[int(s[0])].append(c)
    return struct
