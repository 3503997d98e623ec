r"""Step 0 and the rank-revealing LU of RID.md §4.1 (shared by the P–W roles and §5).

Tolerance presets (exact / practical), the step-0 preprocessing (zero rows, row scaling,
entry dropping) and Gaussian elimination with complete or partial pivoting and the
normative tie rule (lowest original controller index, then lowest state index).
"""

import logging
from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.typing import NDArray

logger = logging.getLogger(__name__)

Mode = Literal["exact", "practical"]
Pivoting = Literal["complete", "partial"]
Scaling = Literal["none", "rows"]

#: Tolerances per mode: (rtol, ztol, drop_rtol), RID.md §4.2.
MODE_TOLERANCES: dict[str, tuple[float, float, float]] = {
    "exact": (1e-9, 1e-8, 0.0),
    "practical": (1e-9, 1e-3, 1e-3),
}

_TIE_RTOL = 1e-12


@dataclass(frozen=True)
class Tolerances:
    """Numerical tolerances of one RID run.

    Attributes:
        mode: ``"exact"`` or ``"practical"`` (the preset the values came from).
        rtol: relative pivot / zero-row tolerance (of ``max|A|``).
        ztol: zero test on the scale-free coefficients ``C_R_normalised``.
        drop_rtol: entries ``<= max(rtol, drop_rtol) * max|A|`` are set to 0 (step 0).
    """

    mode: str
    rtol: float
    ztol: float
    drop_rtol: float


def resolve_tolerances(
    mode: str = "exact",
    rtol: float | None = None,
    ztol: float | None = None,
    drop_rtol: float | None = None,
) -> Tolerances:
    """Return the tolerances of ``mode``, with any explicit value overriding the preset.

    Raises:
        ValueError: on an unknown mode or a negative tolerance.
    """
    if mode not in MODE_TOLERANCES:
        raise ValueError(f"unknown RID mode {mode!r}; expected 'exact' or 'practical'")
    r0, z0, d0 = MODE_TOLERANCES[mode]
    tol = Tolerances(
        mode=mode,
        rtol=r0 if rtol is None else float(rtol),
        ztol=z0 if ztol is None else float(ztol),
        drop_rtol=d0 if drop_rtol is None else float(drop_rtol),
    )
    if min(tol.rtol, tol.ztol, tol.drop_rtol) < 0:
        raise ValueError("RID tolerances must be non-negative")
    return tol


@dataclass(frozen=True)
class Preprocessed:
    """Result of step 0 (shared by §4 and §5).

    Attributes:
        A: processed matrix, shape (n_controllers, n_states), in the units of the input
            (or row-normalised when ``scaling='rows'``).
        ineffective: indices of the zero rows (controllers), ascending.
    """

    A: NDArray[np.float64]
    ineffective: tuple[int, ...]


def preprocess(
    A: NDArray[np.float64], rtol: float, drop_rtol: float, scaling: str = "none"
) -> Preprocessed:
    r"""Step 0 of RID.md §4.1: zero rows, optional row scaling, entry dropping.

    Args:
        A: matrix :math:`\Psi^T`, shape (n, m), controllers as rows.
        rtol: relative zero-row tolerance.
        drop_rtol: relative entry-drop tolerance (practical mode).
        scaling: ``"none"`` or ``"rows"`` (divide each nonzero row by its 2-norm).

    Returns:
        The processed copy and the ineffective (zero) rows.
    """
    if scaling not in ("none", "rows"):
        raise ValueError(f"unknown scaling {scaling!r}; expected 'none' or 'rows'")
    W = np.array(A, dtype=np.float64, copy=True)
    if W.ndim != 2:
        raise ValueError("A must be 2-D")
    if not np.all(np.isfinite(W)):
        raise ValueError("A contains NaN or infinite entries")
    if W.size == 0:
        return Preprocessed(W, tuple(range(W.shape[0])))
    s = float(np.max(np.abs(W)))
    row_max = np.max(np.abs(W), axis=1) if W.shape[1] else np.zeros(W.shape[0])
    zero_rows = row_max <= rtol * s
    W[zero_rows] = 0.0
    if scaling == "rows":
        norms = np.linalg.norm(W, axis=1)
        nz = ~zero_rows
        W[nz] /= norms[nz, None]
    smax = float(np.max(np.abs(W))) if W.size else 0.0
    W[np.abs(W) <= max(rtol, drop_rtol) * smax] = 0.0
    zero_rows = ~np.any(W != 0.0, axis=1)
    return Preprocessed(W, tuple(int(i) for i in np.flatnonzero(zero_rows)))


@dataclass(frozen=True)
class LUFactors:
    """Rank-revealing LU ``A[rp][:, cp] = L_F @ U_F`` (up to the discarded Schur block).

    Attributes:
        rank: number of pivots r.
        rp: row (controller) permutation, shape (n,).
        cp: column (state) permutation, shape (m,).
        L_F: unit lower-trapezoidal factor, shape (n, r).
        U_F: upper (row-echelon) factor, shape (r, m), columns in ``cp`` order.
        pivot_cols: column position (in ``cp`` order) of each pivot, shape (r,).
    """

    rank: int
    rp: NDArray[np.int64]
    cp: NDArray[np.int64]
    L_F: NDArray[np.float64]
    U_F: NDArray[np.float64]
    pivot_cols: NDArray[np.int64]


def lu_rank_revealing(A: NDArray[np.float64], rtol: float, pivoting: str = "complete") -> LUFactors:
    r"""Gaussian elimination with complete or partial pivoting (Peters & Wilkinson 1970).

    Ties (``|W| >= max * (1 - 1e-12)``) go to the smallest original row id, then the
    smallest original column id. Pivots ``<= rtol * max|A|`` stop the elimination
    (complete) or skip the column (partial, row-echelon form).

    Args:
        A: processed matrix, shape (n, m).
        rtol: relative pivot tolerance.
        pivoting: ``"complete"`` or ``"partial"``.

    Returns:
        The factors; vectorised over entries (one Python iteration per pivot).
    """
    if pivoting not in ("complete", "partial"):
        raise ValueError(f"unknown pivoting {pivoting!r}")
    nz = np.any(A != 0.0, axis=1) if A.shape[1] else np.zeros(A.shape[0], dtype=bool)
    if not nz.all():
        # zero rows never pivot and get zero multipliers: eliminate the rest, append them
        sub = _lu(A[nz], rtol * (float(np.max(np.abs(A))) if A.size else 0.0), pivoting)
        rows = np.flatnonzero(nz)
        rp = np.concatenate([rows[sub.rp], np.flatnonzero(~nz)]).astype(np.int64)
        L = np.vstack([sub.L_F, np.zeros((int((~nz).sum()), sub.rank))])
        return LUFactors(sub.rank, rp, sub.cp, L, sub.U_F, sub.pivot_cols)
    return _lu(A, rtol * (float(np.max(np.abs(A))) if A.size else 0.0), pivoting)


def _lu(A: NDArray[np.float64], tol: float, pivoting: str) -> LUFactors:
    """Elimination on A (no zero rows needed) with absolute pivot tolerance ``tol``."""
    n, m = A.shape
    W = np.array(A, dtype=np.float64, copy=True)
    rp = np.arange(n, dtype=np.int64)
    cp = np.arange(m, dtype=np.int64)
    kmax = min(n, m)
    L = np.zeros((n, kmax))
    pivot_cols: list[int] = []
    r = 0
    col = 0
    while r < kmax and col < m:
        if pivoting == "complete":
            sub = np.abs(W[r:, r:])
            rmax = sub.max(axis=1)
            mx = float(rmax.max())
            if mx <= tol or mx == 0.0:
                break
            thr = mx * (1.0 - _TIE_RTOL)
            rows = np.flatnonzero(rmax >= thr)
            i_rel = int(rows[np.argmin(rp[r + rows])])
            cols = np.flatnonzero(sub[i_rel] >= thr)
            j_rel = int(cols[np.argmin(cp[r + cols])])
            i, j = r + i_rel, r + j_rel
            if j != r:
                W[:, [r, j]] = W[:, [j, r]]
                cp[[r, j]] = cp[[j, r]]
            pc = r
        else:
            colv = np.abs(W[r:, col])
            mx = float(colv.max())
            if mx <= tol or mx == 0.0:
                col += 1
                continue
            cidx = np.flatnonzero(colv >= mx * (1.0 - _TIE_RTOL))
            i = r + int(cidx[np.argmin(rp[r + cidx])])
            pc = col
        if i != r:
            W[[r, i]] = W[[i, r]]
            L[[r, i]] = L[[i, r]]
            rp[[r, i]] = rp[[i, r]]
        L[r, r] = 1.0
        mult = W[r + 1 :, pc] / W[r, pc]
        L[r + 1 :, r] = mult
        W[r + 1 :, pc:] -= np.outer(mult, W[r, pc:])
        W[r + 1 :, pc] = 0.0
        pivot_cols.append(pc)
        r += 1
        col = pc + 1
    U = W[:r, :].copy()
    if pivoting == "complete":
        U = np.triu(U)
    return LUFactors(r, rp, cp, L[:, :r].copy(), U, np.array(pivot_cols, dtype=np.int64))
