"""Honest scoring of a run: computed after the fact from the plant's log and the event store.

The engine reports what it believes; the score says what happened. Violations and losses are
the plant's true hours (:class:`~gridresponder.plant.records.HourTruth`); a command reached its
device only if the plant's outstation decoded it; an alert is *false* when it claims a
disturbance while the scenario has none active; detection is the first alert that names the
event's element or device (a DoS'd device, a tripped branch, a falsified bus, an injected
device).
"""

from __future__ import annotations

import re
from collections import Counter
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass, field

import numpy as np
import numpy.typing as npt

from gridresponder.cases import Case
from gridresponder.cases.scenarios import (
    BreakerTrip,
    DeviceUnreachable,
    Event,
    LoadLoss,
    MeasurementInjection,
    Outage,
    PortScan,
    Scenario,
    SetpointInjection,
    UnsolicitedSpoof,
)
from gridresponder.grid import PowerFlow
from gridresponder.plant.records import PlantLog
from gridresponder.respond.engine import HourRecord
from gridresponder.respond.events import Event as StoredEvent


@dataclass(frozen=True, slots=True)
class DaySummary:
    """What ``gridresponder run --json`` prints (one day).

    Attributes:
        run_id: the run in the event store.
        case, scenario, day: what was run.
        violations_with_engine: true bus-hours outside the band with the engine in control.
        violations_without_engine: the same day with every device left at neutral.
        loss_ratio_with_engine, loss_ratio_without_engine: mean hourly losses / load over the
            converged hours (NaN, null in JSON, when none converged).
        reward_with_engine, reward_without_engine: the day's return ``R`` (the env's reward,
            :func:`~gridresponder.env.transition.day_return`) scored on the plant's truth,
            as a plant-mode episode on the same day and seed would return it.
        commands_sent: commands the engine sent over DNP3.
        commands_delivered: of those, acknowledged by the outstation.
        commands_to_unreachable: commands whose frames never reached their outstation.
        detection_delay_hours: hours from the first event's onset to the first alert naming
            its element or device (None: no event, or never named).
        detection_delays_hours: the same per event, in the scenario file's event order.
        alerts: alerts stored (IDS, master, estimator, state).
        false_alerts: alerts claiming a disturbance while no scenario event is active (in the
            alert's hour or the hour before, whose traffic the hour's first poll reports).
        band_alerts: alerts about an operating-limit violation only (bus voltages outside the
            band, branches above 100 %), counted apart: true on a heavy day without any event.
        recommendations, held_back, rejected: the engine's recommendations.
        policy_used: policy → hours it decided.
        causes: the engine detector's four-way cause → hours (empty without a detector).
        detector_false_alarms: hours the detector named a cause other than none while no
            scenario event was active (None without a detector).
        estimator: median and max normalized residual over the day, measurements flagged.
        decision_ms_median: median per-hour decision time, ms.
    """

    run_id: int
    case: str
    scenario: str
    day: int
    violations_with_engine: int
    violations_without_engine: int
    loss_ratio_with_engine: float
    loss_ratio_without_engine: float
    reward_with_engine: float
    reward_without_engine: float
    commands_sent: int
    commands_delivered: int
    commands_to_unreachable: int
    detection_delay_hours: int | None
    detection_delays_hours: tuple[int | None, ...]
    alerts: int
    false_alerts: int
    band_alerts: int
    recommendations: int
    held_back: int
    rejected: int
    policy_used: dict[str, int]
    estimator: dict[str, float]
    decision_ms_median: float
    causes: dict[str, int] = field(default_factory=dict)
    detector_false_alarms: int | None = None

    def to_dict(self) -> dict[str, object]:
        """JSON-ready dict."""
        d = asdict(self)
        d["detection_delays_hours"] = list(self.detection_delays_hours)
        return d


def event_names(case: Case, e: Event) -> tuple[str, ...]:
    """The names an alert uses for what event ``e`` touches (device, branch, bus).

    A port scan touches every outstation: an IDS alert naming the scan rule names it.
    """
    if isinstance(e, DeviceUnreachable | SetpointInjection | UnsolicitedSpoof):
        return (e.device,)
    if isinstance(e, PortScan):
        return ("Portscan",)
    if isinstance(e, LoadLoss | MeasurementInjection):
        return (f"Bus {e.bus}",)
    if isinstance(e, Outage | BreakerTrip):
        if e.element == "gen":
            return (f"Gen {e.buses[0]}", f"Generator {e.buses[0]}")
        ends = {e.buses[0] - 1, e.buses[1] - 1}
        net = case.net
        table = net[e.element]
        f, t = ("from_bus", "to_bus") if e.element == "line" else ("hv_bus", "lv_bus")
        names = PowerFlow.branch_names(case)
        return tuple(
            names[(e.element, int(i))]
            for i in table.index
            if {int(table.at[i, f]), int(table.at[i, t])} == ends
        )
    return ()


def _names(text: str, name: str) -> bool:
    return re.search(rf"(?<![\w-]){re.escape(name)}(?![\w-])", text) is not None


def is_limit_alert(payload: Mapping[str, object]) -> bool:
    """An alert that claims only an operating-limit violation (band or branch loading)."""
    return payload.get("claims") == "limits"


def detection_delays(
    case: Case, scenario: Scenario, log: PlantLog, alerts: Sequence[StoredEvent]
) -> tuple[int | None, ...]:
    """Per event (file order): hours from onset to the first alert naming it (None: never).

    A benign event (congestion, a restart, maintenance, a dropout) is no detection target: its
    entry is None, and :func:`false_and_band_alerts` counts alerts during it as false.
    """
    onset = {o.event: o.hour for o in log.onsets}
    out: list[int | None] = []
    for k, e in enumerate(scenario.events):
        if e.nature == "benign":
            out.append(None)
            continue
        start = onset.get(k, e.start_hour)
        names = event_names(case, e)
        hit = next(
            (
                a.hour
                for a in alerts
                if a.hour >= start and any(_names(str(a.payload.get("msg", "")), n) for n in names)
            ),
            None,
        )
        out.append(None if hit is None else hit - start)
    return tuple(out)


def _disturbed_hours(log: PlantLog) -> set[int]:
    """Hours with an active event that is not benign (the plant's truth)."""
    natures = log.natures
    return {t.hour for t in log.hours if any(natures[k] != "benign" for k in t.active_events)}


def false_and_band_alerts(log: PlantLog, alerts: Sequence[StoredEvent]) -> tuple[int, int]:
    """(alerts claiming a disturbance in an event-free hour, operating-limit alerts).

    What the engine reads at the start of hour ``h`` (IDS alerts drained since the last poll,
    the poll's timeouts) describes the traffic of the hour before, so an alert at hour ``h`` is
    false only when no event was active in hour ``h`` nor in hour ``h - 1``. Benign events
    (congestion, restarts, maintenance, dropouts) do not count as active: an alarm during
    them is false.
    """
    active = _disturbed_hours(log)
    quiet = {t.hour for t in log.hours if t.hour not in active and t.hour - 1 not in active}
    false = band = 0
    for a in alerts:
        if is_limit_alert(a.payload):
            band += 1
        elif a.hour in quiet:
            false += 1
    return false, band


def violations(case: Case, vm: npt.NDArray[np.float64]) -> int:
    """Bus-hours outside the band of a (24, n_bus) voltage table (a diverged hour: every bus)."""
    return case.spec.band.violations(vm, nan_violates=True)


def loss_ratio(log: PlantLog) -> float:
    """Mean hourly losses / load over the day's converged hours."""
    r = [t.losses_mw / t.load_mw for t in log.hours if t.converged and t.load_mw > 0]
    return float(np.mean(r)) if r else float("nan")


def policy_counts(hours: Sequence[HourRecord]) -> dict[str, int]:
    """Policy → hours it decided (hours with a normal state decide nothing)."""
    return dict(Counter(r.policy for r in hours if r.policy != "none"))


def estimator_figures(hours: Sequence[HourRecord]) -> dict[str, float]:
    """Median and max normalized residual over the day, and measurements flagged."""
    med = [r.median_normalized_residual for r in hours if r.estimate_converged]
    mx = [r.max_normalized_residual for r in hours if r.estimate_converged]
    return {
        "median_normalized_residual": float(np.median(med)) if med else float("nan"),
        "max_normalized_residual": float(np.max(mx)) if mx else float("nan"),
        "flagged": float(sum(len(r.flagged) for r in hours)),
        "failed_hours": float(sum(not r.estimate_converged for r in hours)),
    }


def detector_causes(
    log: PlantLog, assessments: Sequence[StoredEvent]
) -> tuple[dict[str, int], int | None]:
    """(cause → hours, false alarms) of the engine detector's verdicts (see :class:`DaySummary`).

    A false alarm is an hour whose cause is not ``none`` while no scenario event is active in
    it (the plant's truth).
    """
    causes: Counter[str] = Counter()
    active = _disturbed_hours(log)
    false = 0
    for ev in assessments:
        cause = ev.payload.get("cause")
        if cause is None:
            continue
        causes[str(cause)] += 1
        false += int(cause != "none" and ev.hour not in active)
    return dict(causes), (false if causes else None)
