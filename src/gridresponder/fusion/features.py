"""The fusion feature table: schema, validation and parquet I/O (the label rules re-exported).

One row is one hour of one scenario-day. The table is a pandas DataFrame with these columns,
in this order:

=====================  =======  =====================================================
column                 dtype    meaning
=====================  =======  =====================================================
``scenario``           str      stable scenario name (``normal``, ``uc1``, ``dos-battery1``)
``day``                int      day index inside the scenario (>= 0)
``hour``               int      hour of the day, 0..23
``group``              str      scenario-day id; grouped cross-validation never splits one
``label``              int      0 normal, 1 abnormal (v2: ``cause != none``)
``cause``              int      v2: index into :data:`CAUSES` (none, cyber, physical,
                                cyber_physical), :func:`cause_labels`
``violating``          int      v2: 1 when the TRUE state violates (:func:`stability_labels`)
``onset``              int      v2: 1 when an event starts this hour
``converged``          bool     optional: the true power flow converged
``vm_pu_<bus>``        float    voltage magnitude of each bus, per unit
``va_degree_<b>``      float    voltage angle of each bus, degrees
``i_ka_<branch>``      float    current magnitude of each branch, kA
``closed_<branch>``    int      v2: reported breaker status, 1 closed / 0 open
``se_*``               float    v2: state-estimator outputs (``se_converged``,
                                ``se_chi2_ratio``, ``se_max_nres``, ``se_flagged``, ...)
``rtt_ms``             float    DNP3 round-trip time, ms (the timeout when it timed out)
``cy_*``               float    v2: further cyber features (``cy_timeouts``,
                                ``cy_ids_<sid>``, ``cy_packets``, ...); the generator's
                                choice, read back by prefix
``rtt_timed_out``      int      1 when the poll got no answer within the timeout, else 0
=====================  =======  =====================================================

In v2 the ``vm``/``va``/``i`` columns are the control centre's state estimate, not the
truth; the truth only enters through the labels. ``cause``, ``violating`` and ``onset`` come
together (a table with one of them is a v2 table and needs all three); a v1 table has none
of them and stays valid. :class:`FeatureSpec` infers the extra ``closed_``/``se_``/``dev_``
columns (physical) and ``cy_`` columns (cyber) from the column names, in table order.

On the IEEE 24-bus case v1 has 24 + 24 + 38 + 1 = 87 *features* (``rtt_timed_out`` is a
flag column, not one of the paper's 87; the engine-mode detectors may use it). Every
feature must be finite: a generator writes a diverged power flow's last iterate, never NaN.
"""

from __future__ import annotations

import logging
import re
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import numpy.typing as npt
import pandas as pd

from gridresponder.errors import InputError
from gridresponder.fusion.labels import (
    CAUSES,
    LabelRule,
    cause_labels,
    stability_labels,
)

__all__ = [
    "CAUSES",
    "META_COLUMNS",
    "MODES",
    "OPTIONAL_META_COLUMNS",
    "V2_META_COLUMNS",
    "FeatureSpec",
    "LabelRule",
    "cause_labels",
    "feature_matrix",
    "is_v2",
    "label_table",
    "read_table",
    "stability_labels",
    "validate_table",
    "write_table",
]

logger = logging.getLogger(__name__)

META_COLUMNS: tuple[str, ...] = ("scenario", "day", "hour", "group", "label")
V2_META_COLUMNS: tuple[str, ...] = ("cause", "violating", "onset")
OPTIONAL_META_COLUMNS: tuple[str, ...] = (*V2_META_COLUMNS, "converged")
VM_PREFIX = "vm_pu_"
VA_PREFIX = "va_degree_"
I_PREFIX = "i_ka_"
CLOSED_PREFIX = "closed_"
SE_PREFIX = "se_"
DEVICE_PREFIX = "dev_"
#: Prefixes of the v2 physical extras (breakers, estimator, reported device settings).
PHYSICAL_EXTRA_PREFIXES = (CLOSED_PREFIX, SE_PREFIX, DEVICE_PREFIX)
CYBER_PREFIX = "cy_"
RTT_COLUMN = "rtt_ms"
TIMEOUT_COLUMN = "rtt_timed_out"
_NAME_RE = re.compile(r"^[A-Za-z0-9_.\-]+$")


def _check_names(kind: str, names: tuple[str, ...], *, required: bool) -> None:
    if required and not names:
        msg = f"feature spec needs at least one {kind}"
        raise InputError(msg)
    if len(set(names)) != len(names):
        msg = f"feature spec has duplicate {kind} names"
        raise InputError(msg)
    bad = [n for n in names if not _NAME_RE.match(n)]
    if bad:
        msg = f"feature spec {kind} name {bad[0]!r} is not [A-Za-z0-9_.-]+"
        raise InputError(msg)


@dataclass(frozen=True, slots=True)
class FeatureSpec:
    """Names of the feature columns of one grid case.

    Attributes:
        buses: bus labels used in column names (the 1-based bus numbers on the RTS-24,
            e.g. ``("1", ..., "24")``); column names are ``vm_pu_<bus>``, ``va_degree_<bus>``.
        branches: branch labels (``i_ka_<branch>``), e.g. ``("line_0", ..., "trafo_4")``.
        physical_extras: v2 physical columns beyond |V|, angle and |I|, whole names
            starting ``closed_``, ``se_`` or ``dev_``, in table order (empty for v1).
        cyber_extras: v2 cyber columns beyond ``rtt_ms``, whole names starting ``cy_``, in
            table order (empty for v1).
    """

    buses: tuple[str, ...]
    branches: tuple[str, ...]
    physical_extras: tuple[str, ...] = ()
    cyber_extras: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        _check_names("bus", self.buses, required=True)
        _check_names("branch", self.branches, required=True)
        for kind, names, prefixes in (
            ("physical extra", self.physical_extras, PHYSICAL_EXTRA_PREFIXES),
            ("cyber extra", self.cyber_extras, (CYBER_PREFIX,)),
        ):
            _check_names(kind, names, required=False)
            bad = [n for n in names if not any(n.startswith(p) and n != p for p in prefixes)]
            if bad:
                msg = f"feature spec {kind} {bad[0]!r} must start with {' or '.join(prefixes)}"
                raise InputError(msg)

    @classmethod
    def from_counts(cls, n_bus: int, n_branch: int) -> FeatureSpec:
        """v1 spec with buses ``1..n_bus`` (1-based) and branches ``0..n_branch-1``."""
        return cls(
            tuple(str(b) for b in range(1, n_bus + 1)), tuple(str(k) for k in range(n_branch))
        )

    @classmethod
    def infer(cls, columns: Sequence[str]) -> FeatureSpec:
        """Read the spec back from a table's column names (order preserved)."""
        buses = tuple(c[len(VM_PREFIX) :] for c in columns if c.startswith(VM_PREFIX))
        branches = tuple(c[len(I_PREFIX) :] for c in columns if c.startswith(I_PREFIX))
        physical = tuple(c for c in columns if c.startswith(PHYSICAL_EXTRA_PREFIXES))
        cyber = tuple(c for c in columns if c.startswith(CYBER_PREFIX))
        return cls(buses, branches, physical, cyber)

    @property
    def vm_columns(self) -> tuple[str, ...]:
        """``vm_pu_<bus>`` columns, one per bus."""
        return tuple(VM_PREFIX + b for b in self.buses)

    @property
    def va_columns(self) -> tuple[str, ...]:
        """``va_degree_<bus>`` columns, one per bus."""
        return tuple(VA_PREFIX + b for b in self.buses)

    @property
    def i_columns(self) -> tuple[str, ...]:
        """``i_ka_<branch>`` columns, one per branch."""
        return tuple(I_PREFIX + b for b in self.branches)

    @property
    def closed_columns(self) -> tuple[str, ...]:
        """v2 ``closed_<branch>`` breaker-status columns (0/1), in table order."""
        return tuple(c for c in self.physical_extras if c.startswith(CLOSED_PREFIX))

    @property
    def pca_columns(self) -> tuple[str, ...]:
        """The continuous electrical columns (|V|, angle, |I|) that PCA may rotate.

        Every other feature (breaker statuses, estimator outputs, cyber columns) is
        standardised and passed around PCA: a rarely opening breaker carries ~1/d of the
        variance and the 95 % rule would drop it.
        """
        return self.vm_columns + self.va_columns + self.i_columns

    @property
    def physical_columns(self) -> tuple[str, ...]:
        """The physical features: |V|, angle, branch |I|, then ``closed_*``/``se_*``."""
        return self.pca_columns + self.physical_extras

    @property
    def cyber_columns(self) -> tuple[str, ...]:
        """The cyber features: ``rtt_ms`` then the ``cy_*`` columns."""
        return (RTT_COLUMN, *self.cyber_extras)

    @property
    def cyber_physical_columns(self) -> tuple[str, ...]:
        """Physical + cyber features (the paper's 87 on a v1 RTS-24 table)."""
        return self.physical_columns + self.cyber_columns

    @property
    def flag_columns(self) -> tuple[str, ...]:
        """Cyber flag columns outside the paper's feature count."""
        return (TIMEOUT_COLUMN,)

    @property
    def all_columns(self) -> tuple[str, ...]:
        """Every required column of a table (meta, features, flags)."""
        return META_COLUMNS + self.cyber_physical_columns + self.flag_columns

    @property
    def n_features(self) -> int:
        """Number of cyber-physical features (87 on a v1 RTS-24 table)."""
        return len(self.cyber_physical_columns)

    def columns_for(self, mode: str, *, with_timeout_flag: bool = False) -> tuple[str, ...]:
        """Feature columns of a mode.

        Args:
            mode: ``"physical"`` or ``"cyber_physical"``.
            with_timeout_flag: add ``rtt_timed_out`` to the cyber-physical columns.
        """
        if mode == "physical":
            return self.physical_columns
        if mode == "cyber_physical":
            return self.cyber_physical_columns + (self.flag_columns if with_timeout_flag else ())
        msg = f"unknown feature mode {mode!r} (physical, cyber_physical)"
        raise InputError(msg)

    def paper_columns(self, mode: str) -> tuple[str, ...]:
        """The paper's original subset: |V|, angle, |I| (+ ``rtt_ms`` for cyber_physical)."""
        if mode == "physical":
            return self.pca_columns
        if mode == "cyber_physical":
            return (*self.pca_columns, RTT_COLUMN)
        msg = f"unknown feature mode {mode!r} (physical, cyber_physical)"
        raise InputError(msg)

    def passthrough(self, columns: Sequence[str]) -> tuple[str, ...]:
        """The columns of ``columns`` kept out of PCA (all but :attr:`pca_columns`)."""
        rotated = set(self.pca_columns)
        return tuple(c for c in columns if c not in rotated)

    def is_cyber(self, column: str) -> bool:
        """True for a cyber column (``rtt_ms``, ``cy_*``, ``rtt_timed_out``)."""
        return column in self.cyber_columns or column in self.flag_columns


MODES: tuple[str, ...] = ("physical", "cyber_physical")


def is_v2(df: pd.DataFrame) -> bool:
    """True when a table carries the v2 labels (``cause``, ``violating``, ``onset``)."""
    return any(c in df.columns for c in V2_META_COLUMNS)


def label_table(
    df: pd.DataFrame,
    spec: FeatureSpec,
    *,
    max_i_ka: npt.ArrayLike,
    rule: LabelRule | None = None,
) -> npt.NDArray[np.int64]:
    """Apply :func:`stability_labels` to a feature table's own columns.

    ``converged`` is read from the optional ``converged`` column (all True if absent) and
    the lost channel from ``rtt_timed_out`` (used only with ``rule.use_channel_loss``).

    Returns:
        (n_rows,) int64 labels.
    """
    converged = df["converged"].to_numpy(bool) if "converged" in df else np.ones(len(df), bool)
    return stability_labels(
        df.loc[:, list(spec.vm_columns)].to_numpy(float),
        df.loc[:, list(spec.i_columns)].to_numpy(float),
        max_i_ka=max_i_ka,
        converged=converged,
        channel_lost=df[TIMEOUT_COLUMN].to_numpy(float) > 0.5,
        rule=rule,
    )


def _is_integral(values: pd.Series) -> bool:
    arr = pd.to_numeric(values, errors="coerce").to_numpy(float)
    return bool(np.all(np.isfinite(arr)) and np.all(arr == np.round(arr)))


def _check_v2(df: pd.DataFrame) -> None:
    """The v2 checks: the three label columns, their ranges and agreement, one row an hour."""
    absent = [c for c in V2_META_COLUMNS if c not in df.columns]
    if absent:
        msg = f"v2 feature table has {', '.join(c for c in V2_META_COLUMNS if c in df)}"
        raise InputError(f"{msg} but lacks {', '.join(absent)}")
    for col in V2_META_COLUMNS:
        if not _is_integral(df[col]):
            msg = f"feature table column {col!r} must hold integers"
            raise InputError(msg)
    if not df["cause"].between(0, len(CAUSES) - 1).all():
        msg = f"feature table column 'cause' must be in 0..{len(CAUSES) - 1} ({', '.join(CAUSES)})"
        raise InputError(msg)
    for col in ("violating", "onset"):
        if not df[col].isin([0, 1]).all():
            msg = f"feature table column {col!r} must be 0 or 1"
            raise InputError(msg)
    wrong = df["label"].to_numpy(np.int64) != (df["cause"].to_numpy(np.int64) != 0)
    if wrong.any():
        msg = f"feature table row {int(np.argmax(wrong))}: label must equal cause != none"
        raise InputError(msg)
    if df.duplicated(["group", "hour"]).any():
        bad = df.loc[df.duplicated(["group", "hour"]), "group"].iloc[0]
        msg = f"group {bad!r} has two rows for one hour"
        raise InputError(msg)


def validate_table(df: pd.DataFrame, spec: FeatureSpec | None = None) -> FeatureSpec:
    """Check a feature table; raise :class:`InputError` (one line) on the first problem.

    Args:
        df: the table (see the module docstring); v1 or v2.
        spec: the expected spec; inferred from the columns when None.

    Returns:
        The table's :class:`FeatureSpec`.
    """
    if not isinstance(df, pd.DataFrame):
        msg = f"feature table must be a pandas DataFrame, got {type(df).__name__}"
        raise InputError(msg)
    if df.columns.duplicated().any():
        msg = f"feature table has duplicate column {df.columns[df.columns.duplicated()][0]!r}"
        raise InputError(msg)
    missing = [c for c in META_COLUMNS + (RTT_COLUMN, TIMEOUT_COLUMN) if c not in df.columns]
    if missing:
        msg = f"feature table lacks column(s) {', '.join(missing)}"
        raise InputError(msg)
    if spec is None:
        try:
            spec = FeatureSpec.infer([str(c) for c in df.columns])
        except InputError as exc:
            msg = f"feature table columns: {exc}"
            raise InputError(msg) from None
    absent = [c for c in spec.all_columns if c not in df.columns]
    if absent:
        msg = f"feature table lacks {len(absent)} spec column(s), first {absent[0]!r}"
        raise InputError(msg)
    if len(df) == 0:
        raise InputError("feature table has no rows")
    for col in ("day", "hour", "label", TIMEOUT_COLUMN):
        if not _is_integral(df[col]):
            msg = f"feature table column {col!r} must hold integers"
            raise InputError(msg)
    if not df["label"].isin([0, 1]).all():
        raise InputError("feature table column 'label' must be 0 (normal) or 1 (abnormal)")
    if not df[TIMEOUT_COLUMN].isin([0, 1]).all():
        raise InputError(f"feature table column {TIMEOUT_COLUMN!r} must be 0 or 1")
    if not df["hour"].between(0, 23).all():
        raise InputError("feature table column 'hour' must be in 0..23")
    if (df["day"] < 0).any():
        raise InputError("feature table column 'day' must be >= 0")
    for col in ("scenario", "group"):
        if df[col].isna().any() or (df[col].astype(str).str.len() == 0).any():
            msg = f"feature table column {col!r} has empty values"
            raise InputError(msg)
    per_group = df.groupby("group", sort=False)[["scenario", "day"]].nunique()
    if (per_group > 1).any(axis=None):
        bad = per_group.index[(per_group > 1).any(axis=1)][0]
        msg = f"group {bad!r} spans several scenario-days (a group is one scenario-day)"
        raise InputError(msg)
    feats = df.loc[:, list(spec.cyber_physical_columns)]
    try:
        values = feats.to_numpy(dtype=float)
    except (TypeError, ValueError):
        raise InputError("feature table has non-numeric feature values") from None
    if not np.all(np.isfinite(values)):
        bad_col = feats.columns[~np.all(np.isfinite(values), axis=0)][0]
        msg = f"feature table column {bad_col!r} has NaN or infinite values"
        raise InputError(msg)
    if (df[RTT_COLUMN] < 0).any():
        raise InputError(f"feature table column {RTT_COLUMN!r} must be >= 0 ms")
    for col in spec.closed_columns:
        if not df[col].isin([0, 1]).all():
            msg = f"feature table column {col!r} must be 0 (open) or 1 (closed)"
            raise InputError(msg)
    if is_v2(df):
        _check_v2(df)
    return spec


def feature_matrix(df: pd.DataFrame, columns: Sequence[str]) -> npt.NDArray[np.float64]:
    """(n_rows, len(columns)) float64 matrix of the given columns."""
    return df.loc[:, list(columns)].to_numpy(dtype=np.float64)


def write_table(df: pd.DataFrame, path: str | Path) -> Path:
    """Validate and write a feature table to parquet (pyarrow); returns the path."""
    validate_table(df)
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    df.to_parquet(out, engine="pyarrow", index=False)
    logger.info("wrote feature table %s (%d rows)", out, len(df))
    return out


def read_table(path: str | Path) -> tuple[pd.DataFrame, FeatureSpec]:
    """Read and validate a parquet feature table.

    Returns:
        The table and its inferred :class:`FeatureSpec`.
    """
    src = Path(path)
    if not src.is_file():
        msg = f"feature table {src} does not exist"
        raise InputError(msg)
    try:
        df = pd.read_parquet(src, engine="pyarrow")
    except Exception as exc:  # pyarrow raises several unrelated types on a corrupt file
        msg = f"feature table {src} is not a readable parquet file ({type(exc).__name__})"
        raise InputError(msg) from None
    return df, validate_table(df)
