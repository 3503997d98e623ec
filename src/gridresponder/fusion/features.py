"""The fusion feature table: schema, stability label rule, validation and parquet I/O.

One row is one observed grid state (one hour of one scenario-day). The table is a pandas
DataFrame with these columns, in this order:

=================  =======  ==========================================================
column             dtype    meaning
=================  =======  ==========================================================
``scenario``       str      stable scenario name (``normal``, ``uc1``, ``dos-battery1``)
``day``            int      day index inside the scenario (>= 0)
``hour``           int      hour of the day, 0..23
``group``          str      scenario-day id; grouped cross-validation never splits one
``label``          int      0 stable, 1 unstable (see :func:`stability_labels`)
``vm_pu_<bus>``    float    voltage magnitude of each bus, per unit
``va_degree_<b>``  float    voltage angle of each bus, degrees
``i_ka_<branch>``  float    current magnitude of each branch, kA
``rtt_ms``         float    DNP3 round-trip time, ms (the timeout when it timed out)
``rtt_timed_out``  int      1 when the poll got no answer within the timeout, else 0
=================  =======  ==========================================================

On the IEEE 24-bus case that is 24 + 24 + 38 + 1 = 87 *features* (``rtt_timed_out`` is a
flag column, not one of the paper's 87; the engine-mode detectors may use it).
An optional boolean ``converged`` column may follow the meta columns. Every feature must be
finite: a generator writes a diverged power flow's last iterate (and labels it unstable), it
never writes NaN.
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

logger = logging.getLogger(__name__)

META_COLUMNS: tuple[str, ...] = ("scenario", "day", "hour", "group", "label")
OPTIONAL_META_COLUMNS: tuple[str, ...] = ("converged",)
VM_PREFIX = "vm_pu_"
VA_PREFIX = "va_degree_"
I_PREFIX = "i_ka_"
RTT_COLUMN = "rtt_ms"
TIMEOUT_COLUMN = "rtt_timed_out"
_NAME_RE = re.compile(r"^[A-Za-z0-9_.\-]+$")


@dataclass(frozen=True, slots=True)
class FeatureSpec:
    """Names of the feature columns of one grid case.

    Attributes:
        buses: bus labels used in column names (the 1-based bus numbers on the RTS-24,
            e.g. ``("1", ..., "24")``); column names are ``vm_pu_<bus>``, ``va_degree_<bus>``.
        branches: branch labels (``i_ka_<branch>``), e.g. ``("line_0", ..., "trafo_4")``.
    """

    buses: tuple[str, ...]
    branches: tuple[str, ...]

    def __post_init__(self) -> None:
        for kind, names in (("bus", self.buses), ("branch", self.branches)):
            if not names:
                msg = f"feature spec needs at least one {kind}"
                raise InputError(msg)
            if len(set(names)) != len(names):
                msg = f"feature spec has duplicate {kind} names"
                raise InputError(msg)
            bad = [n for n in names if not _NAME_RE.match(n)]
            if bad:
                msg = f"feature spec {kind} name {bad[0]!r} is not [A-Za-z0-9_.-]+"
                raise InputError(msg)

    @classmethod
    def from_counts(cls, n_bus: int, n_branch: int) -> FeatureSpec:
        """Spec with buses ``1..n_bus`` (1-based) and branches ``0..n_branch-1``."""
        return cls(
            tuple(str(b) for b in range(1, n_bus + 1)), tuple(str(k) for k in range(n_branch))
        )

    @classmethod
    def infer(cls, columns: Sequence[str]) -> FeatureSpec:
        """Read the spec back from a table's column names (order preserved)."""
        buses = tuple(c[len(VM_PREFIX) :] for c in columns if c.startswith(VM_PREFIX))
        branches = tuple(c[len(I_PREFIX) :] for c in columns if c.startswith(I_PREFIX))
        return cls(buses, branches)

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
    def physical_columns(self) -> tuple[str, ...]:
        """The physical features: |V|, angle, branch |I| (2 n_bus + n_branch)."""
        return self.vm_columns + self.va_columns + self.i_columns

    @property
    def cyber_columns(self) -> tuple[str, ...]:
        """The paper's cyber feature: the RTT."""
        return (RTT_COLUMN,)

    @property
    def cyber_physical_columns(self) -> tuple[str, ...]:
        """Physical + cyber features (the paper's 87 on the RTS-24)."""
        return self.physical_columns + self.cyber_columns

    @property
    def flag_columns(self) -> tuple[str, ...]:
        """Cyber flag columns outside the paper's feature count."""
        return (TIMEOUT_COLUMN,)

    @property
    def all_columns(self) -> tuple[str, ...]:
        """Every column of a table, in the canonical order."""
        return META_COLUMNS + self.cyber_physical_columns + self.flag_columns

    @property
    def n_features(self) -> int:
        """Number of cyber-physical features (87 on the RTS-24)."""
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


MODES: tuple[str, ...] = ("physical", "cyber_physical")


@dataclass(frozen=True, slots=True)
class LabelRule:
    """The configurable stability rule (the paper's exact rule is unknown; DNP3.md §D.3).

    A state is unstable (label 1) if any *enabled* condition holds.

    Attributes:
        vm_min_pu: lowest allowed bus voltage, per unit.
        vm_max_pu: highest allowed bus voltage, per unit.
        loading_max_percent: a branch is overloaded above this % of its rating.
        use_voltage: enable the voltage-band condition.
        use_overload: enable the branch-overload condition.
        use_divergence: enable the diverged-power-flow condition.
        use_channel_loss: enable the lost-control-channel condition.
        tol_pu: a voltage counts as outside the band only beyond it by more than this, pu
            (PV buses regulated at exactly 1.05 pu solve to 1.05 + 1e-12).
    """

    vm_min_pu: float = 0.95
    vm_max_pu: float = 1.05
    loading_max_percent: float = 100.0
    use_voltage: bool = True
    use_overload: bool = True
    use_divergence: bool = True
    use_channel_loss: bool = True
    tol_pu: float = 1e-6

    def __post_init__(self) -> None:
        if self.tol_pu < 0.0:
            raise InputError(f"need tol_pu >= 0, got {self.tol_pu}")
        if not 0.0 < self.vm_min_pu < self.vm_max_pu:
            msg = f"need 0 < vm_min_pu < vm_max_pu, got {self.vm_min_pu}, {self.vm_max_pu}"
            raise InputError(msg)
        if not self.loading_max_percent > 0.0:
            msg = f"need loading_max_percent > 0, got {self.loading_max_percent}"
            raise InputError(msg)


def stability_labels(
    vm_pu: npt.ArrayLike,
    i_ka: npt.ArrayLike,
    *,
    max_i_ka: npt.ArrayLike,
    converged: npt.ArrayLike,
    channel_lost: npt.ArrayLike,
    rule: LabelRule | None = None,
) -> npt.NDArray[np.int64]:
    """Label states stable (0) or unstable (1) with :class:`LabelRule`.

    Args:
        vm_pu: (n, n_bus) bus voltage magnitudes, per unit.
        i_ka: (n, n_branch) branch current magnitudes, kA.
        max_i_ka: (n_branch,) branch ratings, kA (loading % = 100 * i_ka / max_i_ka).
        converged: (n,) True where the AC power flow converged.
        channel_lost: (n,) True where a control channel was lost (e.g. ``rtt_timed_out``).
        rule: the rule; default :class:`LabelRule()`.

    Returns:
        (n,) int64 labels, 1 = unstable.
    """
    rule = rule or LabelRule()
    vm = np.atleast_2d(np.asarray(vm_pu, dtype=float))
    cur = np.atleast_2d(np.asarray(i_ka, dtype=float))
    rating = np.asarray(max_i_ka, dtype=float).reshape(-1)
    conv = np.asarray(converged, dtype=bool).reshape(-1)
    lost = np.asarray(channel_lost, dtype=bool).reshape(-1)
    n = vm.shape[0]
    if cur.shape[0] != n or conv.shape[0] != n or lost.shape[0] != n:
        msg = f"label inputs disagree on the number of states ({n} voltage rows)"
        raise InputError(msg)
    if rating.shape[0] != cur.shape[1] or np.any(rating <= 0):
        msg = f"max_i_ka needs {cur.shape[1]} positive ratings, got shape {rating.shape}"
        raise InputError(msg)
    unstable = np.zeros(n, dtype=bool)
    if rule.use_voltage:
        lo, hi = rule.vm_min_pu - rule.tol_pu, rule.vm_max_pu + rule.tol_pu
        unstable |= np.any((vm < lo) | (vm > hi), axis=1)
    if rule.use_overload:
        unstable |= np.any(100.0 * cur / rating > rule.loading_max_percent, axis=1)
    if rule.use_divergence:
        unstable |= ~conv
    if rule.use_channel_loss:
        unstable |= lost
    return unstable.astype(np.int64)


def label_table(
    df: pd.DataFrame,
    spec: FeatureSpec,
    *,
    max_i_ka: npt.ArrayLike,
    rule: LabelRule | None = None,
) -> npt.NDArray[np.int64]:
    """Apply :func:`stability_labels` to a feature table's own columns.

    ``converged`` is read from the optional ``converged`` column (all True if absent) and
    the lost channel from ``rtt_timed_out``.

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


def validate_table(df: pd.DataFrame, spec: FeatureSpec | None = None) -> FeatureSpec:
    """Check a feature table; raise :class:`InputError` (one line) on the first problem.

    Args:
        df: the table (see the module docstring).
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
        raise InputError("feature table column 'label' must be 0 (stable) or 1 (unstable)")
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
