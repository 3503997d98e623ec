"""Assemble a feature table (or one online row) from plain arrays, in the canonical order.

This is the bridge the dataset generator uses: it runs the simulator and hands the arrays
here; nothing in fusion knows about the grid model.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import numpy.typing as npt
import pandas as pd

from gridresponder.errors import InputError
from gridresponder.fusion.features import (
    RTT_COLUMN,
    TIMEOUT_COLUMN,
    FeatureSpec,
    validate_table,
)


def _block(values: npt.ArrayLike, n: int, width: int, name: str) -> npt.NDArray[np.float64]:
    arr = np.asarray(values, dtype=np.float64)
    if arr.ndim == 1 and width == 1:
        arr = arr[:, None]
    if arr.shape != (n, width):
        msg = f"{name} must have shape ({n}, {width}), got {arr.shape}"
        raise InputError(msg)
    return arr


def build_table(
    spec: FeatureSpec,
    *,
    scenario: Sequence[str],
    day: Sequence[int],
    hour: Sequence[int],
    label: Sequence[int],
    vm_pu: npt.ArrayLike,
    va_degree: npt.ArrayLike,
    i_ka: npt.ArrayLike,
    rtt_ms: npt.ArrayLike,
    rtt_timed_out: npt.ArrayLike,
    converged: Sequence[bool] | None = None,
) -> pd.DataFrame:
    """Build and validate a feature table; ``group`` is ``"<scenario>/d<day>"``.

    Args:
        spec: the case's feature spec.
        scenario: (n,) scenario names.
        day: (n,) day indices.
        hour: (n,) hours 0..23.
        label: (n,) 0 stable / 1 unstable (e.g. from
            :func:`~gridresponder.fusion.features.stability_labels`).
        vm_pu: (n, n_bus) voltage magnitudes, per unit.
        va_degree: (n, n_bus) voltage angles, degrees.
        i_ka: (n, n_branch) branch currents, kA.
        rtt_ms: (n,) DNP3 RTT, ms (the timeout when it timed out).
        rtt_timed_out: (n,) 1/True where the poll timed out.
        converged: optional (n,) power-flow convergence flags (stored as ``converged``).

    Returns:
        The table in :attr:`FeatureSpec.all_columns` order (plus ``converged``).
    """
    n = len(scenario)
    nb, nbr = len(spec.buses), len(spec.branches)
    feats = np.hstack(
        [
            _block(vm_pu, n, nb, "vm_pu"),
            _block(va_degree, n, nb, "va_degree"),
            _block(i_ka, n, nbr, "i_ka"),
            _block(rtt_ms, n, 1, "rtt_ms"),
        ]
    )
    timed_out = np.asarray(rtt_timed_out).astype(np.int64).reshape(-1)
    meta = pd.DataFrame(
        {
            "scenario": [str(s) for s in scenario],
            "day": np.asarray(day, dtype=np.int64),
            "hour": np.asarray(hour, dtype=np.int64),
            "label": np.asarray(label, dtype=np.int64),
        }
    )
    if len(meta) != n or timed_out.size != n:
        raise InputError(f"meta columns and rtt_timed_out must all have {n} rows")
    meta.insert(3, "group", meta["scenario"] + "/d" + meta["day"].astype(str))
    body = pd.DataFrame(feats, columns=list(spec.cyber_physical_columns))
    body[TIMEOUT_COLUMN] = timed_out
    df = pd.concat([meta, body], axis=1)
    if converged is not None:
        conv = np.asarray(converged, dtype=bool).reshape(-1)
        if conv.size != n:
            raise InputError(f"converged must have {n} rows, got {conv.size}")
        df.insert(5, "converged", conv)
    validate_table(df, spec)
    return df


def feature_row(
    spec: FeatureSpec,
    *,
    vm_pu: npt.ArrayLike,
    va_degree: npt.ArrayLike,
    i_ka: npt.ArrayLike,
    rtt_ms: float,
    rtt_timed_out: bool,
    columns: Sequence[str] | None = None,
) -> npt.NDArray[np.float64]:
    """One state's raw features, ordered like ``columns`` (an online detector's columns).

    Args:
        spec: the feature spec.
        vm_pu: (n_bus,) per unit.
        va_degree: (n_bus,) degrees.
        i_ka: (n_branch,) kA.
        rtt_ms: RTT, ms.
        rtt_timed_out: the poll timed out.
        columns: wanted column order (default: the cyber-physical columns).

    Returns:
        (len(columns),) float64 row.
    """
    values = dict(
        zip(
            spec.vm_columns + spec.va_columns + spec.i_columns,
            np.concatenate(
                [
                    _block(np.reshape(vm_pu, (1, -1)), 1, len(spec.buses), "vm_pu").ravel(),
                    _block(np.reshape(va_degree, (1, -1)), 1, len(spec.buses), "va_degree").ravel(),
                    _block(np.reshape(i_ka, (1, -1)), 1, len(spec.branches), "i_ka").ravel(),
                ]
            ),
            strict=True,
        )
    )
    values[RTT_COLUMN] = float(rtt_ms)
    values[TIMEOUT_COLUMN] = float(bool(rtt_timed_out))
    cols = spec.cyber_physical_columns if columns is None else tuple(columns)
    try:
        return np.array([values[c] for c in cols], dtype=np.float64)
    except KeyError as exc:
        msg = f"unknown feature column {exc.args[0]!r}"
        raise InputError(msg) from None
