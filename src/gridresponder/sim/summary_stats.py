"""Means of several days' summaries under the same keys (``run --days-split S --days N``)."""

from __future__ import annotations

from collections import Counter
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np


def _mean(values: Sequence[Any]) -> float | None:
    vals = [float(v) for v in values if v is not None]
    return float(np.mean(vals)) if vals else None


def mean_summary(days: Sequence[Mapping[str, Any]]) -> dict[str, Any]:
    """The per-day mean of every figure of ``days`` (one :class:`DaySummary` dict per day).

    Numbers are averaged (a ``None`` detection delay — never named — is left out of its mean
    and counted in ``never_detected``); ``policy_used`` and ``causes`` are summed; per-event
    delays are averaged per event; ``days`` lists the days run.
    """
    out: dict[str, Any] = {"days": [int(d["day"]) for d in days], "n_days": len(days)}
    first = days[0]
    for key, v in first.items():
        if key in ("day", "run_id"):
            continue
        if key in ("case", "scenario"):
            out[key] = v
        elif key in ("policy_used", "causes"):
            total: Counter[str] = Counter()
            for d in days:
                total.update(d[key])
            out[key] = dict(total)
        elif key == "estimator":
            out[key] = {k: _mean([d[key][k] for d in days]) for k in v}
        elif key == "detection_delays_hours":
            n_events = len(v)
            out[key] = [_mean([d[key][k] for d in days]) for k in range(n_events)]
            out["never_detected"] = [sum(d[key][k] is None for d in days) for k in range(n_events)]
        elif key == "detector_false_alarms" and v is None:
            out[key] = None
        else:
            out[key] = _mean([d[key] for d in days])
    return out
