"""JSON payloads the engine writes into the event store (formats in :mod:`.events`)."""

from __future__ import annotations

from typing import Any

import numpy as np


def finite(obj: Any) -> Any:
    """A JSON-safe copy: non-finite floats become None, tuples lists, numpy scalars Python."""
    if isinstance(obj, float | np.floating):
        return float(obj) if np.isfinite(obj) else None
    if isinstance(obj, dict):
        return {str(k): finite(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple | set | frozenset):
        return [finite(v) for v in obj]
    if isinstance(obj, np.integer | np.bool_):
        return obj.item()
    return obj


def assessment_payload(a: Any) -> dict[str, Any]:
    """The ``assessment`` event of a :class:`~gridresponder.assess.StateAssessment`."""
    d = a.to_dict()
    return {
        "normal": not a.is_abnormal,
        "disturbance": a.disturbance,
        "violated_buses": [[int(b), float(v)] for b, v in a.violated_buses],
        "overloaded_branches": [[n, float(p)] for n, p in a.overloaded_branches],
        "unreachable": list(a.unreachable_controllers),
        "controllability_lost": bool(a.controllability_lost),
        "reasons": list(a.reasons),
        "detector_probability": d.get("detector_probability"),
    }
