r"""Coupling index and control support groups (RID.md §3).

The coupling index of two sensitivity vectors is the (absolute) cosine similarity

.. math:: CI_{ij} = \frac{|s_i^T s_j|}{\lVert s_i\rVert\,\lVert s_j\rVert}.

The default grouping (single linkage) is the connected components of the graph with an edge
``i ~ j`` iff ``CI_ij >= τ`` (τ = 0.9): unique and order independent.
"""

from __future__ import annotations

from typing import Literal

import numpy as np
from numpy.typing import NDArray
from scipy.cluster.hierarchy import fcluster, linkage
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial.distance import squareform

from gridresponder.rid.lu import preprocess

Axis = Literal["controllers", "states"]
Linkage = Literal["single", "complete", "average"]

#: Default coupling threshold τ.
DEFAULT_THRESHOLD = 0.9


def _vectors(
    psi: NDArray[np.float64], axis: str, rtol: float, drop_rtol: float
) -> NDArray[np.float64]:
    arr = np.asarray(psi, dtype=np.float64)
    if arr.ndim != 2:
        raise ValueError(f"Ψ must be 2-D, got shape {arr.shape}")
    if axis == "controllers":
        vecs = arr.T
    elif axis == "states":
        vecs = arr
    else:
        raise ValueError(f"unknown axis {axis!r}; expected 'controllers' or 'states'")
    return preprocess(vecs, rtol, drop_rtol).A


def coupling_index(
    psi: NDArray[np.float64],
    *,
    axis: str = "controllers",
    signed: bool = False,
    rtol: float = 1e-9,
    drop_rtol: float = 0.0,
) -> NDArray[np.float64]:
    """Coupling-index matrix of the controllers (columns of Ψ) or states (rows of Ψ).

    The same step-0 tolerances as the roles are applied first, so an ineffective controller
    (zero vector) has CI = 0 with every other vector and 1 with itself.

    Args:
        psi: Ψ, shape (m states, n controllers).
        axis: ``"controllers"`` (n×n result) or ``"states"`` (m×m result).
        signed: keep the sign of the cosine (only positively aligned vectors couple).
        rtol: zero-row tolerance.
        drop_rtol: entry-drop tolerance.

    Returns:
        CI, symmetric, shape (k, k) with k = n or m; values in [0, 1] (or [-1, 1] signed).
    """
    V = _vectors(psi, axis, rtol, drop_rtol)
    norms = np.linalg.norm(V, axis=1)
    nz = norms > 0
    U = np.zeros_like(V)
    U[nz] = V[nz] / norms[nz, None]
    ci = U @ U.T
    if not signed:
        ci = np.abs(ci)
    ci = np.clip(ci, -1.0, 1.0)
    np.fill_diagonal(ci, 1.0)
    return ci


def _ordered(labels: NDArray[np.int64]) -> list[tuple[int, ...]]:
    groups: dict[int, list[int]] = {}
    for i, lab in enumerate(labels.tolist()):
        groups.setdefault(int(lab), []).append(i)
    return sorted((tuple(sorted(g)) for g in groups.values()), key=lambda g: g[0])


def group_from_ci(
    ci: NDArray[np.float64], threshold: float = DEFAULT_THRESHOLD, method: str = "single"
) -> list[tuple[int, ...]]:
    """Control support groups from a CI matrix.

    Args:
        ci: coupling index, shape (k, k).
        threshold: τ; an edge / merge needs ``CI >= τ``.
        method: ``"single"`` (connected components), ``"complete"`` or ``"average"`` linkage on
            ``d = 1 − CI`` cut at ``1 − τ``.

    Returns:
        Groups: members ascending, groups ordered by their smallest member.
    """
    k = ci.shape[0]
    if k == 0:
        return []
    eps = 1e-12
    if method == "single":
        adj = csr_matrix(ci >= threshold - eps)
        _, labels = connected_components(adj, directed=False)
        return _ordered(labels.astype(np.int64))
    if method not in ("complete", "average"):
        raise ValueError(f"unknown linkage {method!r}; expected single, complete or average")
    if k == 1:
        return [(0,)]
    d = 1.0 - ci
    d = 0.5 * (d + d.T)
    np.fill_diagonal(d, 0.0)
    d = np.maximum(d, 0.0)
    Z = linkage(squareform(d, checks=False), method=method)
    labels = fcluster(Z, t=1.0 - threshold + eps, criterion="distance")
    return _ordered(np.asarray(labels, dtype=np.int64))


def control_support_groups(
    psi: NDArray[np.float64],
    threshold: float = DEFAULT_THRESHOLD,
    *,
    method: str = "single",
    axis: str = "controllers",
    signed: bool = False,
    rtol: float = 1e-9,
    drop_rtol: float = 0.0,
) -> list[tuple[int, ...]]:
    """Control support groups of Ψ (RID.md §3).

    Args:
        psi: Ψ, shape (m states, n controllers).
        threshold: τ (default 0.9).
        method: ``"single"`` (default), ``"complete"`` or ``"average"``.
        axis: ``"controllers"`` (columns of Ψ) or ``"states"`` (rows of Ψ).
        signed: signed coupling index.
        rtol: zero-row tolerance (same as the roles).
        drop_rtol: entry-drop tolerance (same as the roles).

    Returns:
        Groups of indices along ``axis``, members ascending, groups by smallest member.
    """
    ci = coupling_index(psi, axis=axis, signed=signed, rtol=rtol, drop_rtol=drop_rtol)
    return group_from_ci(ci, threshold, method)
