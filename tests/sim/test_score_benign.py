"""Honest scoring with benign events: no detection target, and alarms during them are false."""

from __future__ import annotations

import numpy as np

from gridresponder.cases import load_case
from gridresponder.cases.scenarios import (
    Congestion,
    DeviceUnreachable,
    PortScan,
    Scenario,
    UnsolicitedSpoof,
)
from gridresponder.plant.records import EventOnset, HourTruth, PlantLog
from gridresponder.respond.events import Event
from gridresponder.sim.score import detection_delays, detector_causes, false_and_band_alerts

CASE = load_case("wscc9")
SCEN = Scenario(
    "mix",
    "",
    (
        Congestion(device="Battery 1", start_hour=2, end_hour=6),
        PortScan(start_hour=10, end_hour=12),
        UnsolicitedSpoof(device="OLTC 1-4", start_hour=14),
        DeviceUnreachable("Capacitor 1", 18, 20),
    ),
)


def _log() -> PlantLog:
    active = {h: tuple(k for k, e in enumerate(SCEN.events) if e.start_hour <= h < e.end_hour)
              for h in range(24)}  # fmt: skip
    log = PlantLog(natures=tuple(e.nature for e in SCEN.events))
    for h in range(24):
        log.hours.append(HourTruth(h, True, np.ones(9), 1.0, 100.0, {}, np.zeros(1), active[h]))
    for k, e in enumerate(SCEN.events):
        log.onsets.append(EventOnset(k, type(e).__name__, e.start_hour))
    return log


def _alert(hour: int, msg: str, claims: str = "disturbance") -> Event:
    return Event(hour, 1, hour, "alert", {"source": "ids", "msg": msg, "claims": claims}, 0.0)


def test_benign_events_are_no_target_and_their_alarms_are_false() -> None:
    log = _log()
    alerts = [
        _alert(3, "Battery 1 unreachable"),  # during congestion: false
        _alert(10, "[122:1] (portscan) TCP Portscan"),
        _alert(14, "OLTC 1-4 unsolicited response storm"),
        _alert(19, "Capacitor 1 unreachable"),
    ]
    assert detection_delays(CASE, SCEN, log, alerts) == (None, 0, 0, 1)
    false, band = false_and_band_alerts(log, alerts)
    assert (false, band) == (1, 0)


def test_detector_false_alarms_exclude_benign_hours() -> None:
    log = _log()
    said = ((3, "cyber"), (10, "cyber"), (20, "none"), (22, "physical"))
    verdicts = [Event(h, 1, h, "assessment", {"cause": c}, 0.0) for h, c in said]
    causes, false = detector_causes(log, verdicts)
    assert causes == {"cyber": 2, "none": 1, "physical": 1}
    assert false == 2  # hour 3 (congestion only) and hour 22 (nothing active)
    assert detector_causes(log, []) == ({}, None)
