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

import numpy as np
from numpy.typing import NDArray
from scipy.linalg import solve_triangular

from gridresponder.rid.lu import (
    MODE_TOLERANCES,
    LUFactors,
    Mode,
    Pivoting,
    Preprocessed,
    Scaling,
    Tolerances,
    lu_rank_revealing,
    preprocess,
    resolve_tolerances,
)

__all__ = [
    "MODE_TOLERANCES",
    "LUFactors",
    "Mode",
    "Pivoting",
    "Preprocessed",
    "RoleResult",
    "Scaling",
    "Tolerances",
    "criticality_index",
    "lu_rank_revealing",
    "minimal_cut_sets",
    "preprocess",
    "resolve_tolerances",
    "roles",
]

logger = logging.getLogger(__name__)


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
