r"""Controller roles by Peters–Wilkinson LU factorisation (RID.md §4).

The sensitivity matrix :math:`\Psi \in \mathbb{R}^{m\times n}` (rows = states, columns =
controllers) is factorised in its transposed orientation :math:`A = \Psi^T` (one row per
controller). Rank-revealing Gaussian elimination with complete (or partial) pivoting gives
:math:`A[rp][:, cp] = L_F U_F`; the Peters–Wilkinson basis change
:math:`C_R = M L_b^{-1}` expresses every redundant row in the basis of the essential rows, and
an essential controller is critical (a matroid coloop) iff its column of :math:`C_R` is zero.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field
from itertools import combinations
from typing import Literal

import numpy as np
from numpy.typing import NDArray
from scipy.linalg import solve_triangular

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
    n, m = A.shape
    W = np.array(A, dtype=np.float64, copy=True)
    rp = np.arange(n, dtype=np.int64)
    cp = np.arange(m, dtype=np.int64)
    kmax = min(n, m)
    L = np.zeros((n, kmax))
    tol = rtol * (float(np.max(np.abs(W))) if W.size else 0.0)
    pivot_cols: list[int] = []
    r = 0
    col = 0
    while r < kmax and col < m:
        if pivoting == "complete":
            sub = np.abs(W[r:, r:])
            mx = float(sub.max())
            if mx <= tol or mx == 0.0:
                break
            cand = sub >= mx * (1.0 - _TIE_RTOL)
            rows = np.flatnonzero(cand.any(axis=1))
            i_rel = int(rows[np.argmin(rp[r + rows])])
            cols = np.flatnonzero(cand[i_rel])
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


@dataclass(frozen=True)
class RoleResult:
    r"""Controller roles of one Ψ (indices refer to the columns of Ψ / rows of A = Ψᵀ).

    Attributes:
        rank: numerical rank r of Ψ.
        n_controllers: n (columns of Ψ).
        n_states: m (rows of Ψ).
        fully_controllable: ``rank == n_states``.
        essential: the canonical basis E in pivot order, length r.
        redundant: U \ E, ascending (includes the ineffective controllers).
        critical: essential controllers in every basis (coloops), ascending.
        ineffective: zero rows after step 0 (matroid loops), ascending.
        substitutes: essential i -> redundant j with E - i + j a basis (ascending).
        pivot_states: state (row of Ψ) paired with each essential controller, length r.
        L_CER: ``[I_r; C_R]``, shape (n, r); rows ordered ``essential + redundant``.
        C_R: redundant rows in the essential basis, shape (n - r, r); rows follow
            ``redundant``, columns follow ``essential``.
        C_R_normalised: scale-free ``C_R[j, i] * |a_Ei| / |a_Rj|``, shape (n - r, r).
        mode: tolerance preset name (``exact`` / ``practical``).
        tolerances: the tolerances used.
        pivoting: ``complete`` or ``partial``.
        scaling: ``none`` or ``rows``.
        A: processed A after step 0, shape (n, m).
        lu: the rank-revealing factors.
    """

    rank: int
    n_controllers: int
    n_states: int
    fully_controllable: bool
    essential: tuple[int, ...]
    redundant: tuple[int, ...]
    critical: tuple[int, ...]
    ineffective: tuple[int, ...]
    substitutes: dict[int, tuple[int, ...]]
    pivot_states: tuple[int, ...]
    L_CER: NDArray[np.float64] = field(repr=False)
    C_R: NDArray[np.float64] = field(repr=False)
    C_R_normalised: NDArray[np.float64] = field(repr=False)
    mode: str = "exact"
    tolerances: Tolerances = field(default_factory=lambda: resolve_tolerances("exact"))
    pivoting: str = "complete"
    scaling: str = "none"
    A: NDArray[np.float64] = field(default_factory=lambda: np.zeros((0, 0)), repr=False)
    lu: LUFactors | None = field(default=None, repr=False)


def _as_matrix(psi: NDArray[np.float64] | list[list[float]]) -> NDArray[np.float64]:
    arr = np.asarray(psi, dtype=np.float64)
    if arr.ndim != 2:
        raise ValueError(f"Ψ must be 2-D, got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError("Ψ contains NaN or infinite entries")
    return arr


def roles(
    psi: NDArray[np.float64] | list[list[float]],
    *,
    mode: str = "exact",
    rtol: float | None = None,
    ztol: float | None = None,
    drop_rtol: float | None = None,
    pivoting: str = "complete",
    scaling: str = "none",
) -> RoleResult:
    r"""Essential / redundant / critical / ineffective controllers of Ψ (RID.md §4.1).

    Args:
        psi: sensitivity matrix Ψ, shape (m states, n controllers), Δx = Ψ Δu.
        mode: ``"exact"`` (rtol 1e-9, ztol 1e-8, drop 0) or ``"practical"`` (ztol = drop =
            1e-3); explicit tolerances override the preset.
        rtol: relative rank / zero-row tolerance.
        ztol: zero test on ``C_R_normalised``.
        drop_rtol: relative entry-drop tolerance.
        pivoting: ``"complete"`` (canonical) or ``"partial"`` (LAPACK getrf order).
        scaling: ``"none"`` or ``"rows"``.

    Returns:
        The roles; indices are controller (column of Ψ) and state (row of Ψ) indices.
    """
    A_raw = _as_matrix(psi).T
    tol = resolve_tolerances(mode, rtol, ztol, drop_rtol)
    pre = preprocess(A_raw, tol.rtol, tol.drop_rtol, scaling)
    A = pre.A
    n, m = A.shape
    lu = lu_rank_revealing(A, tol.rtol, pivoting)
    r = lu.rank
    L_b = lu.L_F[:r, :r]
    M = lu.L_F[r:, :r]
    if r > 0 and n > r:
        C_R_piv = solve_triangular(L_b.T, M.T, lower=False, unit_diagonal=True).T
    else:
        C_R_piv = np.zeros((n - r, r))
    essential = tuple(int(i) for i in lu.rp[:r])
    red_piv = lu.rp[r:]
    order = np.argsort(red_piv, kind="stable")
    redundant = tuple(int(i) for i in red_piv[order])
    C_R = C_R_piv[order]
    norms = np.linalg.norm(A, axis=1)
    nE = norms[list(essential)] if r else np.zeros(0)
    nR = norms[list(redundant)] if redundant else np.zeros(0)
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = np.where(nR[:, None] > 0, nE[None, :] / np.where(nR > 0, nR, 1.0)[:, None], 0.0)
    C_hat = C_R * ratio
    big = np.abs(C_hat) > tol.ztol
    crit = [essential[i] for i in range(r) if not big[:, i].any()]
    subs = {essential[i]: tuple(redundant[j] for j in np.flatnonzero(big[:, i])) for i in range(r)}
    L_CER = np.vstack([np.eye(r), C_R]) if r else np.zeros((n, 0))
    pivot_states = tuple(int(lu.cp[c]) for c in lu.pivot_cols)
    logger.debug("RID roles: n=%d m=%d rank=%d critical=%s", n, m, r, crit)
    return RoleResult(
        rank=r,
        n_controllers=n,
        n_states=m,
        fully_controllable=(r == m),
        essential=essential,
        redundant=redundant,
        critical=tuple(sorted(crit)),
        ineffective=pre.ineffective,
        substitutes=subs,
        pivot_states=pivot_states,
        L_CER=L_CER,
        C_R=C_R,
        C_R_normalised=C_hat,
        mode=tol.mode,
        tolerances=tol,
        pivoting=pivoting,
        scaling=scaling,
        A=A,
        lu=lu,
    )


def _rank(A: NDArray[np.float64], thresh: float) -> int:
    if A.shape[0] == 0 or A.shape[1] == 0:
        return 0
    s = np.linalg.svd(A, compute_uv=False)
    return int(np.sum(s > thresh))


def minimal_cut_sets(
    psi: NDArray[np.float64] | list[list[float]],
    kmax: int = 2,
    *,
    mode: str = "exact",
    rtol: float | None = None,
    drop_rtol: float | None = None,
) -> list[tuple[int, ...]]:
    r"""Minimal cut sets (cocircuits) of size <= ``kmax`` by enumeration.

    A cut set S is minimal with ``rank(A_{U\S}) < r``; size-1 cuts are the critical
    controllers, size-2 cuts the critical pairs (N-2 DoS). Uses the SVD rank with threshold
    ``rtol * sigma_1(A)`` (RID.md §5). Intended for small n (enumeration is O(n^kmax)).

    Args:
        psi: Ψ, shape (m, n).
        kmax: largest cut size enumerated.
        mode: tolerance preset.
        rtol: rank tolerance override.
        drop_rtol: entry-drop tolerance override.

    Returns:
        Cuts sorted by size, then lexicographically.
    """
    tol = resolve_tolerances(mode, rtol, None, drop_rtol)
    A = preprocess(_as_matrix(psi).T, tol.rtol, tol.drop_rtol).A
    n = A.shape[0]
    s1 = float(np.linalg.norm(A, 2)) if A.size else 0.0
    thresh = tol.rtol * s1
    r = _rank(A, thresh)
    loops = set(np.flatnonzero(~np.any(A != 0, axis=1)).tolist())
    cuts: list[tuple[int, ...]] = []
    cand = [i for i in range(n) if i not in loops]
    for k in range(1, kmax + 1):
        for S in combinations(cand, k):
            if any(set(c) <= set(S) for c in cuts):
                continue
            keep = np.ones(n, dtype=bool)
            keep[list(S)] = False
            if _rank(A[keep], thresh) < r:
                cuts.append(tuple(int(i) for i in S))
    return cuts


def criticality_index(
    psi: NDArray[np.float64] | list[list[float]],
    *,
    rtol: float = 1e-9,
    drop_rtol: float = 0.0,
) -> NDArray[np.float64]:
    r"""Basis-free criticality κ_j = σ_r(Â_{−j}) / σ_r(Â) on the row-normalised Â (§4.2).

    κ = 0 means critical; a small κ means practically critical. Ineffective controllers get
    κ = 1 (their loss changes nothing).

    Args:
        psi: Ψ, shape (m, n).
        rtol: rank tolerance (of σ₁).
        drop_rtol: entry-drop tolerance.

    Returns:
        κ, shape (n,).
    """
    A = preprocess(_as_matrix(psi).T, rtol, drop_rtol, "rows").A
    n = A.shape[0]
    kappa = np.ones(n)
    if A.size == 0:
        return kappa
    s = np.linalg.svd(A, compute_uv=False)
    r = int(np.sum(s > rtol * s[0])) if s.size and s[0] > 0 else 0
    if r == 0:
        return kappa
    sr = s[r - 1]
    for j in range(n):
        if not np.any(A[j]):
            continue
        keep = np.ones(n, dtype=bool)
        keep[j] = False
        sj = np.linalg.svd(A[keep], compute_uv=False)
        kappa[j] = (sj[r - 1] if sj.size >= r else 0.0) / sr
    return kappa
