"""State evaluation on real hours of the plant, seen as the engine sees them (one per class).

Each hour runs the plant (ieee24) behind its simulated SCADA network, and the evidence is built
from the control centre's side only, as ``respond.engine`` does: the poll, the IDS alerts, the
WLS estimate, the engine model's branch loadings and the breaker statuses.
"""

from __future__ import annotations

import logging
import time

import numpy as np
import pytest

from gridresponder.assess import StepEvidence, assess_step
from gridresponder.cases import Case, load_case
from gridresponder.cases.scenarios import DeviceUnreachable, Scenario, get_scenario
from gridresponder.plant import Plant
from gridresponder.respond.engine import EngineConfig
from gridresponder.respond.estimation import StateEstimator
from gridresponder.respond.model import GridModel
from gridresponder.respond.reading import TelemetryReader

logger = logging.getLogger(__name__)
HOURS = 9  # enough to see three hours after the 06:00 events

DOS_BATTERY = Scenario(
    "dos-battery2",
    "DoS on Battery 2's outstation from 06:00.",
    (DeviceUnreachable("Battery 2", 6),),
)


def _day(case: Case, scenario: Scenario) -> list[StepEvidence]:
    """The first hours of one day as the engine's evidence (same physics seed every day)."""
    cfg = EngineConfig()
    reader = TelemetryReader(case, cfg.accuracy)
    est = StateEstimator(case, lnr_threshold=cfg.lnr_threshold, confidence=cfg.chi2_confidence)
    model = GridModel(case)
    names = model.branch_names
    plant = Plant(case, scenario, day=40, seed=5)
    out = []
    for h in range(HOURS):
        plant.begin_hour(h)
        wire = plant.wire()
        telemetry, alerts = wire.poll(), wire.drain_alerts()
        cyber, grid = reader.cyber(telemetry, alerts), reader.grid(telemetry)
        e = est.estimate(grid.measurements, grid.settings, grid.open_branches)
        model.set_operating_point(e, grid.settings)
        loading, _ = model.branch_loading(grid.settings)
        out.append(
            StepEvidence(
                hour=h,
                bus_numbers=tuple(int(b) for b in case.bus_numbers),
                vm_pu=np.asarray(e.vm_pu, dtype=float),
                branch_names=tuple(names.values()),
                loading_percent=np.nan_to_num(loading),
                converged=e.converged,
                ids_alerts=tuple((a.sid, a.msg) for a in cyber.alerts),
                device_timed_out=cyber.device_timed_out,
                device_rtt_ms=cyber.device_rtt_ms,
                unreachable_controllers=tuple(sorted(cyber.unreachable)),
                outaged_elements=tuple(sorted(names[k] for k in grid.open_branches if k in names)),
            )
        )
        plant.end_hour()
    return out


@pytest.fixture(scope="module")
def days() -> dict[str, list[StepEvidence]]:
    case = load_case("ieee24")
    scen = {
        "normal": get_scenario("ieee24", "normal"),
        "dos": DOS_BATTERY,
        "line": get_scenario("ieee24", "line-outage"),
        "uc2": get_scenario("ieee24", "uc2"),
    }
    return {k: _day(case, sc) for k, sc in scen.items()}


def test_each_class_from_real_hours(days: dict[str, list[StepEvidence]]) -> None:
    normal = [assess_step(ev) for ev in days["normal"]]
    quiet = [a.hour for a in normal if a.hour >= 7 and not a.cyber_evidence]
    assert quiet, "the normal day should have an hour without cyber evidence after 07:00"
    h = quiet[0]
    assert not normal[h].cyber_evidence and not normal[h].outaged_elements

    dos = assess_step(days["dos"][h])  # same physics, Battery 2's outstation flooded
    assert dos.cyber_evidence, dos.reasons
    assert "Battery 2" in dos.unreachable_controllers or any(
        dev == "Battery 2" for dev, _ in dos.slow_devices
    )
    assert not dos.outaged_elements

    line = assess_step(days["line"][h])  # Line 3-9 out, no cyber event
    assert line.physical_evidence and not line.cyber_evidence, line.reasons
    assert line.outaged_elements == ("Line 3-9",) and line.n_alerts == 0

    trip = assess_step(days["uc2"][6])  # the hour of the malicious DIRECT_OPERATEs
    assert trip.disturbance == "cyber_physical", trip.reasons
    assert trip.n_alerts > 0 and any("24-3" in n for n in trip.outaged_elements)


def test_before_the_events_every_day_is_the_normal_day(
    days: dict[str, list[StepEvidence]],
) -> None:
    for k in ("dos", "line", "uc2"):
        for h in range(6):
            a, b = assess_step(days[k][h]), assess_step(days["normal"][h])
            assert a.disturbance == b.disturbance and a.cyber_evidence == b.cyber_evidence


def test_assess_latency_on_real_ieee24_hours(days: dict[str, list[StepEvidence]]) -> None:
    """Report (not assert) µs per ``assess_step`` on real evidence."""
    evs = [ev for day in days.values() for ev in day]
    t0 = time.perf_counter()
    for _ in range(20):
        for ev in evs:
            assess_step(ev)
    us = (time.perf_counter() - t0) / (20 * len(evs)) * 1e6
    logger.info("assess_step %.1f us/step", us)
    assert us > 0
