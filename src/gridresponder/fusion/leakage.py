"""Leak checks on a feature table: no feature may be a function of the label alone.

Issue 15's failure was a cyber column that was a planted copy of the label (``rtt_ms > 50``
exactly on the attacked hours). :func:`label_copies` names every feature column that is
constant within every class of a label (one value per class), which a classifier reads as
the label itself. A dataset generator's tests call it on a real generated table and require
an empty list.
"""

from __future__ import annotations

import logging

import pandas as pd

from gridresponder.fusion.features import validate_table

logger = logging.getLogger(__name__)


def label_copies(df: pd.DataFrame, *, include_constant: bool = False) -> list[str]:
    """Feature columns that are a function of a label alone.

    A column is a copy when, for a label column, it takes a single value within every class
    of that label. The labels checked are ``cause`` (or ``label`` in a v1 table; a copy of
    the binary label is constant within every cause too) and, in a v2 table, ``violating``.

    Args:
        df: a feature table (validated here).
        include_constant: also report columns constant over the whole table. They are a
            function of any label, but carry no information about it (a breaker that never
            opened, an IDS rule that never fired), so by default they are not copies.

    Returns:
        The offending feature (and flag) columns, in table order; empty when there is none.
    """
    spec = validate_table(df)
    cols = [c for c in df.columns if c in set(spec.cyber_physical_columns + spec.flag_columns)]
    targets = ["cause" if "cause" in df.columns else "label"]
    if "violating" in df.columns:
        targets.append("violating")
    varying = df[cols].nunique() > 1
    per_class = [(df.groupby(t)[cols].nunique() <= 1).all(axis=0) for t in targets]
    copies = [
        c
        for c in cols
        if (include_constant or bool(varying[c])) and any(bool(pc[c]) for pc in per_class)
    ]
    if copies:
        logger.warning("feature table has %d label copies, first %s", len(copies), copies[0])
    return copies
