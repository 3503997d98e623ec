"""JSON payloads the engine writes into the event store (formats in :mod:`.events`)."""

from __future__ import annotations

from typing import Any, Literal, TypedDict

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
        "outaged_elements": list(a.outaged_elements),
        "controllability_lost": bool(a.controllability_lost),
        "reasons": list(a.reasons),
        "detector_probability": d.get("detector_probability"),
        "cause": d.get("cause"),
    }


class AlertPayload(TypedDict, total=False):
    """An ``alert`` event.

    ``source`` is ``ids``, ``master``, ``estimator``, ``scada`` or ``state``; ``priority`` 1 is
    the most severe; IDS alerts add their Snort ``line``. ``claims`` says what the alert
    asserts: ``"limits"`` — an operating limit is violated (bus voltage outside the band, a
    branch above 100 %) and nothing else was seen; ``"disturbance"`` — a cyber or physical
    event (every other alert).
    """

    source: Literal["ids", "master", "estimator", "scada", "state"]
    claims: Literal["limits", "disturbance"]
    sid: int
    msg: str
    priority: int
    line: str


class DevicePayload(TypedDict, total=False):
    """A device's reported ``setting`` (and a battery's ``soc``)."""

    setting: float
    soc: float


class OutstationPayload(TypedDict):
    """What the master saw of a device's outstation this hour."""

    rtt_ms: float
    timed_out: bool
    reachable: bool


class CyberPayload(TypedDict):
    """The cyber block of a ``measurements`` event.

    ``outstations`` is keyed by every device the SCADA spec names (controllable devices and
    the bus and branch rows of the RTUs): the poll of its outstation.
    """

    outstations: dict[str, OutstationPayload]
    links: list[dict[str, Any]]


class BranchPayload(TypedDict):
    """One branch in a ``measurements`` event (keyed ``line-<index>`` / ``trafo-<index>``).

    ``in_service`` is what its breaker status reports (None: no RTU reports its breaker).
    """

    in_service: bool | None
    loading_percent: float | None


class EstimatorPayload(TypedDict):
    """The state estimator's verdict of the hour."""

    converged: bool
    flagged: list[str]
    max_normalized_residual: float | None
    median_normalized_residual: float | None


class MeasurementsPayload(TypedDict):
    """A ``measurements`` event: the estimated state, reported settings, the cyber view."""

    vm_pu: list[float | None]
    bus_numbers: list[int]
    losses_mw: float
    devices: dict[str, DevicePayload]
    cyber: CyberPayload
    estimator: EstimatorPayload
    branches: dict[str, BranchPayload]
