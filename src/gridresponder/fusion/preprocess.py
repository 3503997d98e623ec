"""Shared preprocessing: log1p of the RTT, standardisation, PCA keeping 95 % of the variance.

``rtt_ms`` is always log1p-ed; a v2 ``cy_*`` column (counts, rates, milliseconds) is too when
it is non-negative on every training row, so a burst of packets or alerts does not dominate
a standardised distance (t-SNE) by its raw size.

The fitted transform is stored as plain arrays, so applying it to one row (the online path)
is two small numpy affine maps and no sklearn call.
"""

from __future__ import annotations

import logging
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
from sklearn.decomposition import PCA
from sklearn.preprocessing import StandardScaler

from gridresponder.errors import InputError
from gridresponder.fusion.features import CYBER_PREFIX, RTT_COLUMN

logger = logging.getLogger(__name__)

LOG_SCALED_COLUMNS: frozenset[str] = frozenset({RTT_COLUMN})


@dataclass(frozen=True, slots=True, eq=False)
class Preprocessor:
    """A fitted log1p → StandardScaler → PCA transform.

    Attributes:
        columns: the input feature columns, in order (d of them).
        log_mask: (d,) True where the column is log1p-transformed first (``rtt_ms``, and
            the ``cy_*`` columns that were non-negative in training).
        mean: (d,) scaler means (after log1p).
        scale: (d,) scaler standard deviations (1.0 for constant columns).
        pca_mean: (d,) PCA centre in scaled space.
        components: (k, d_pca) PCA directions kept over the non-passthrough columns;
            k = 0 means no PCA (the scaled features go out unchanged).
        explained_variance_ratio: (k,) variance ratio of each kept component.
        pass_mask: (d,) True for columns scaled but kept out of PCA and appended after the
            components (used to keep the low-variance RTT from being cut by the 95 % rule).
    """

    columns: tuple[str, ...]
    log_mask: npt.NDArray[np.bool_]
    mean: npt.NDArray[np.float64]
    scale: npt.NDArray[np.float64]
    pca_mean: npt.NDArray[np.float64]
    components: npt.NDArray[np.float64]
    explained_variance_ratio: npt.NDArray[np.float64]
    pass_mask: npt.NDArray[np.bool_]

    @property
    def n_components(self) -> int:
        """Number of PCA components kept (0 without PCA)."""
        return int(self.components.shape[0])

    @property
    def n_outputs(self) -> int:
        """Number of output dimensions of :meth:`transform`."""
        if not self.components.size:
            return len(self.columns)
        return self.n_components + int(self.pass_mask.sum())

    def scale_only(self, x: npt.ArrayLike) -> npt.NDArray[np.float64]:
        """(n, d) raw features → (n, d) log1p-ed and standardised features."""
        arr = np.array(x, dtype=np.float64, ndmin=2)
        if arr.shape[1] != len(self.columns):
            msg = f"expected {len(self.columns)} feature columns, got {arr.shape[1]}"
            raise InputError(msg)
        if self.log_mask.any():
            arr[:, self.log_mask] = np.log1p(np.maximum(arr[:, self.log_mask], 0.0))
        return (arr - self.mean) / self.scale

    def transform(self, x: npt.ArrayLike) -> npt.NDArray[np.float64]:
        """(n, d) raw features → (n, k + n_pass) principal components then passthrough."""
        z = self.scale_only(x)
        if not self.components.size:
            return z
        pcs = (z[:, ~self.pass_mask] - self.pca_mean) @ self.components.T
        if not self.pass_mask.any():
            return pcs
        return np.hstack([pcs, z[:, self.pass_mask]])


def fit_preprocessor(
    x: npt.ArrayLike,
    columns: Sequence[str],
    *,
    variance: float = 0.95,
    max_components: int = 50,
    use_pca: bool = True,
    passthrough: Sequence[str] = (),
    seed: int = 0,
) -> Preprocessor:
    """Fit the preprocessing on training rows.

    Args:
        x: (n, d) raw features in ``columns`` order.
        columns: names of the d columns (``rtt_ms`` and non-negative ``cy_*`` get log1p).
        variance: keep the fewest components whose cumulative explained variance reaches it.
        max_components: cap on the number of components.
        use_pca: False keeps the standardised features (no PCA).
        passthrough: columns standardised but kept out of PCA (appended after the PCs).
        seed: seeds PCA's randomized solver when sklearn picks it.
    """
    arr = np.array(x, dtype=np.float64, ndmin=2)
    cols = tuple(columns)
    if arr.shape[1] != len(cols):
        msg = f"{arr.shape[1]} feature columns but {len(cols)} names"
        raise InputError(msg)
    if arr.shape[0] < 2:
        raise InputError("need at least 2 rows to fit the preprocessing")
    if not 0.0 < variance <= 1.0 or max_components < 1:
        msg = f"need 0 < variance <= 1 and max_components >= 1, got {variance}, {max_components}"
        raise InputError(msg)
    non_negative = np.all(arr >= 0.0, axis=0)
    log_mask = np.array(
        [
            c in LOG_SCALED_COLUMNS or (c.startswith(CYBER_PREFIX) and bool(non_negative[j]))
            for j, c in enumerate(cols)
        ],
        dtype=bool,
    )
    if log_mask.any():
        arr[:, log_mask] = np.log1p(np.maximum(arr[:, log_mask], 0.0))
    scaler = StandardScaler().fit(arr)
    mean = np.asarray(scaler.mean_, dtype=np.float64)
    scale = np.asarray(scaler.scale_, dtype=np.float64)
    pass_mask = np.array([c in set(passthrough) for c in cols], dtype=bool)
    if not use_pca or pass_mask.all():
        empty = np.zeros((0, len(cols)))
        return Preprocessor(
            cols, log_mask, mean, scale, np.zeros(len(cols)), empty, np.zeros(0), pass_mask
        )
    z = ((arr - mean) / scale)[:, ~pass_mask]
    n_fit = min(max_components, *z.shape)
    pca = PCA(n_components=n_fit, random_state=seed).fit(z)
    ratio = np.asarray(pca.explained_variance_ratio_, dtype=np.float64)
    k = int(np.searchsorted(np.cumsum(ratio), variance - 1e-12) + 1)
    k = max(1, min(k, n_fit))
    logger.debug("PCA keeps %d of %d components (%.3f of the variance)", k, n_fit, ratio[:k].sum())
    return Preprocessor(
        cols,
        log_mask,
        mean,
        scale,
        np.asarray(pca.mean_, dtype=np.float64),
        np.asarray(pca.components_[:k], dtype=np.float64),
        ratio[:k],
        pass_mask,
    )
