r"""Roles by the rank / matroid test (RID.md §5): the independent second algorithm.

The rows of :math:`A = \Psi^T` form a linear matroid. With the SVD rank
``rank(S) = #{σ_k(A_S) > rtol·σ₁(A)}`` (σ₁ of the FULL A):

* critical = ``{j : rank(U∖{j}) < r}`` (coloops);
* essential = greedy max-weight basis over ``sort by (−‖a_j‖_∞, j)``;
* ``C_R = A_R A_E⁺``.

It shares only step 0 with :mod:`gridresponder.rid.roles` and is used to cross-check it.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from itertools import combinations

import numpy as np
from numpy.typing import NDArray

from gridresponder.rid.lu import preprocess, resolve_tolerances


@dataclass(frozen=True)
class MatroidRoles:
    """Roles from the rank test.

    Attributes:
        rank: r.
        essential: greedy basis in selection order.
        redundant: complement of ``essential``, ascending.
        critical: coloops, ascending.
        ineffective: loops (zero rows), ascending.
        C_R: ``A_R A_E⁺``, shape (n - r, r); rows follow ``redundant``.
        A: processed A, shape (n, m).
    """

    rank: int
    essential: tuple[int, ...]
    redundant: tuple[int, ...]
    critical: tuple[int, ...]
    ineffective: tuple[int, ...]
    C_R: NDArray[np.float64] = field(repr=False)
    A: NDArray[np.float64] = field(repr=False)


class RankOracle:
    """Numerical rank of row subsets of A with a fixed threshold ``rtol·σ₁(A)``.

    Args:
        A: processed matrix, shape (n, m).
        rtol: relative tolerance.
    """

    def __init__(self, A: NDArray[np.float64], rtol: float) -> None:
        self.A = A
        self.thresh = rtol * (float(np.linalg.norm(A, 2)) if A.size else 0.0)

    def rank(self, rows: list[int] | NDArray[np.int64] | NDArray[np.bool_]) -> int:
        """Rank of ``A[rows]``."""
        sub = self.A[rows]
        if sub.shape[0] == 0 or sub.shape[1] == 0:
            return 0
        s = np.linalg.svd(sub, compute_uv=False)
        return int(np.sum(s > self.thresh))


def matroid_roles(
    psi: NDArray[np.float64] | list[list[float]],
    *,
    mode: str = "exact",
    rtol: float | None = None,
    drop_rtol: float | None = None,
    scaling: str = "none",
) -> MatroidRoles:
    """Roles of Ψ (shape (m, n)) by the rank test of RID.md §5.

    Args:
        psi: Ψ, rows = states, columns = controllers.
        mode: tolerance preset (``exact`` / ``practical``).
        rtol: rank tolerance override.
        drop_rtol: entry-drop override.
        scaling: ``none`` or ``rows`` (step 0).

    Returns:
        The roles.
    """
    tol = resolve_tolerances(mode, rtol, None, drop_rtol)
    pre = preprocess(np.asarray(psi, dtype=np.float64).T, tol.rtol, tol.drop_rtol, scaling)
    A = pre.A
    n = A.shape[0]
    oracle = RankOracle(A, tol.rtol)
    all_rows = np.ones(n, dtype=bool)
    r = oracle.rank(all_rows)
    critical = []
    for j in range(n):
        if not np.any(A[j]):
            continue
        keep = all_rows.copy()
        keep[j] = False
        if oracle.rank(keep) < r:
            critical.append(j)
    weights = np.max(np.abs(A), axis=1) if A.shape[1] else np.zeros(n)
    order = sorted(range(n), key=lambda j: (-weights[j], j))
    E: list[int] = []
    for j in order:
        if len(E) == r:
            break
        if weights[j] == 0:
            continue
        if oracle.rank(E + [j]) > len(E):
            E.append(j)
    redundant = sorted(set(range(n)) - set(E))
    if E and redundant:
        C_R = A[redundant] @ np.linalg.pinv(A[E])
    else:
        C_R = np.zeros((len(redundant), len(E)))
    return MatroidRoles(
        rank=r,
        essential=tuple(E),
        redundant=tuple(redundant),
        critical=tuple(critical),
        ineffective=pre.ineffective,
        C_R=C_R,
        A=A,
    )


def matroid_cut_sets(
    psi: NDArray[np.float64] | list[list[float]], kmax: int = 2, *, rtol: float = 1e-9
) -> list[tuple[int, ...]]:
    """Minimal cut sets of size <= kmax by brute-force enumeration of the rank test."""
    pre = preprocess(np.asarray(psi, dtype=np.float64).T, rtol, 0.0)
    oracle = RankOracle(pre.A, rtol)
    n = pre.A.shape[0]
    r = oracle.rank(np.ones(n, dtype=bool))
    cuts: list[tuple[int, ...]] = []
    for k in range(1, kmax + 1):
        for S in combinations(range(n), k):
            if any(set(c) <= set(S) for c in cuts):
                continue
            keep = np.ones(n, dtype=bool)
            keep[list(S)] = False
            if oracle.rank(keep) < r:
                cuts.append(S)
    return cuts
