"""diag(H G⁻¹ Hᵀ) of a WLS estimate: what the normalized residuals' variances need.

With G = Hᵀ W H the gain, a residual's variance is Ω_ii = σ_i² − h_i G⁻¹ h_iᵀ (the state
estimator's bad-data test divides by its root). h_i G⁻¹ h_iᵀ needs G⁻¹ only at the pairs of
states that share a measurement row, which is the pattern of G itself. Two ways to get it:

* **dense** (small grids): G's Cholesky factor and LAPACK's ``potri`` give all of G⁻¹
  (n³ flops together).
* **sparse** (large grids): SuperLU's factor of G in a fill-reducing symmetric order, then
  Takahashi's recursion computes G⁻¹ on the factor's pattern only, column by column from the
  last: for column c with below-diagonal rows S and factor entries l,
  ``Z[S, c] = −Z[S, S] l`` and ``Z[c, c] = 1/d_c − lᵀ Z[S, c]``. Z[S, S] lies in the pattern
  because S is a clique of the filled graph. The pattern is the symbolic factor (elimination
  tree unions), not the entries SuperLU reports: those leave out entries that cancelled to 0,
  and the recursion needs them.

On case1354pegase (2,707 states, 7,532 measurements, one BLAS thread) the dense path takes
0.62 s, the sparse 0.17 s and the triangular solve of L⁻¹ Hᵀ that was here before 1.46 s
(after a 0.23 s Cholesky). Both paths agree with numpy's dense inverse (tests).
"""

from __future__ import annotations

from typing import Literal

import numpy as np
import numpy.typing as npt
from scipy.linalg import cholesky
from scipy.linalg.lapack import dpotri
from scipy.sparse import coo_matrix, csr_matrix
from scipy.sparse.linalg import splu

_F64 = npt.NDArray[np.float64]
_I64 = npt.NDArray[np.int64]

#: Above this many states the sparse path is the faster (illinois200's 399: dense 2 ms,
#: sparse 20 ms; case1354pegase's 2,707: dense 0.62 s, sparse 0.17 s).
SPARSE_ABOVE_STATES = 1000

Method = Literal["auto", "dense", "sparse"]


def hat_diagonal(h: csr_matrix, w: _F64, method: Method = "auto") -> _F64:
    """diag(H G⁻¹ Hᵀ) with G = Hᵀ diag(w) H.

    Args:
        h: (m, n) measurement Jacobian.
        w: (m,) weights 1/σ².
        method: ``dense``, ``sparse`` or ``auto`` (sparse above :data:`SPARSE_ABOVE_STATES`).

    Returns:
        (m,) the diagonal.

    Raises:
        numpy.linalg.LinAlgError: G is not positive definite.
    """
    h = csr_matrix(h, dtype=float)
    row, j, k, hh = _row_pairs(h)
    n = h.shape[1]
    sparse = method == "sparse" or (method == "auto" and n > SPARSE_ABOVE_STATES)
    g_inv = _selected_inverse(row, j, k, hh, w, n) if sparse else _dense_inverse(h, w)
    return np.bincount(row, weights=hh * g_inv(j, k), minlength=h.shape[0]).astype(float)


def _row_pairs(h: csr_matrix) -> tuple[_I64, _I64, _I64, _F64]:
    """Every ordered pair of stored entries within a row: (row, col a, col b, h_a · h_b)."""
    ptr, col, val = h.indptr, h.indices, h.data
    count = np.diff(ptr)
    row = np.repeat(np.arange(h.shape[0]), count)  # the row of each stored entry
    rep = count[row]
    a = np.repeat(np.arange(len(col)), rep)  # entry a, once per entry b of its row
    b = np.repeat(ptr[row], rep) + np.arange(len(a)) - np.repeat(np.cumsum(rep) - rep, rep)
    return row[a], col[a].astype(np.int64), col[b].astype(np.int64), val[a] * val[b]


class _Lookup:
    """G⁻¹ at index pairs, from a dense array and an index map."""

    def __init__(self, z: _F64, perm: _I64) -> None:
        self._z, self._perm = z, perm

    def __call__(self, j: _I64, k: _I64) -> _F64:
        pj, pk = self._perm[j], self._perm[k]
        out: _F64 = self._z[np.maximum(pj, pk), np.minimum(pj, pk)]
        return out


def _dense_inverse(h: csr_matrix, w: _F64) -> _Lookup:
    gain = (h.T @ h.multiply(w[:, None])).toarray()
    inv, info = dpotri(cholesky(gain, lower=True), lower=1)  # G⁻¹ in its lower triangle
    if info != 0:
        raise np.linalg.LinAlgError(f"potri: info {info}")
    return _Lookup(inv, np.arange(gain.shape[0]))


def _selected_inverse(row: _I64, j: _I64, k: _I64, hh: _F64, w: _F64, n: int) -> _Lookup:
    # G from the pairs, every pair stored even where its sum cancels to 0
    gain = coo_matrix((w[row] * hh, (j, k)), shape=(n, n)).tocsc()
    try:
        lu = splu(
            gain, permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.0,
            options={"SymmetricMode": True},
        )  # fmt: skip
    except RuntimeError as exc:  # SuperLU: "Factor is exactly singular"
        raise np.linalg.LinAlgError(str(exc)) from exc
    perm = np.asarray(lu.perm_c, dtype=np.int64)  # original index -> factor's index
    d = lu.U.diagonal()
    if not np.array_equal(lu.perm_r, perm) or not np.all(d > 0):
        raise np.linalg.LinAlgError("the gain matrix is not positive definite")
    struct = _symbolic_columns(perm[j], perm[k], n)
    factor = lu.L.tocsc()  # unit lower triangular, entries that cancelled to 0 left out
    fptr, find, fval = factor.indptr, factor.indices, factor.data
    work = np.zeros(n)
    z = np.zeros((n, n))
    for c in range(n - 1, -1, -1):
        s = struct[c]
        if len(s):
            rows = find[fptr[c] : fptr[c + 1]]
            work[rows] = fval[fptr[c] : fptr[c + 1]]
            lc = work[s]
            work[rows] = 0.0
            zc = -(z[np.ix_(s, s)] @ lc)
            z[s, c] = zc
            z[c, s] = zc
            z[c, c] = 1.0 / d[c] - lc @ zc
        else:
            z[c, c] = 1.0 / d[c]
    return _Lookup(z, perm)


def _symbolic_columns(pj: _I64, pk: _I64, n: int) -> list[_I64]:
    """Below-diagonal rows of each column of the Cholesky factor of a pattern (factor order).

    Column c's rows are its own below-diagonal entries and its children's rows other than c;
    its parent in the elimination tree is its first row.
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
