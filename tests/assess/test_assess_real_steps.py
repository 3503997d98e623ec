"""State evaluation on real simulated steps (ieee24 power flow + Dnp3Channel), one per class."""

from __future__ import annotations

import logging
import time

import pytest

from gridresponder.assess import StepEvidence, assess_step
from gridresponder.cases import Case, load_case
from gridresponder.cases.scenarios import DeviceUnreachable, Scenario, get_scenario
from gridresponder.env.fusion_data import DatasetConfig, HourSample, cyber_plan, simulate_day

logger = logging.getLogger(__name__)

DOS_BATTERY = Scenario(
    "dos-battery2",
    "DoS on Battery 2's outstation from 06:00.",
    (DeviceUnreachable("Battery 2", 6),),
)


def evidence(case: Case, s: HourSample) -> StepEvidence:
    """What state evaluation sees at one simulated hour."""
    r = s.result
    return StepEvidence(
        hour=s.hour,
        bus_numbers=tuple(int(b) for b in case.bus_numbers),
        vm_pu=r.vm_pu,
        branch_names=r.branches.names,
        loading_percent=r.loading_percent,
        converged=r.converged,
        ids_alerts=tuple((a.sid, a.msg) for a in s.alerts),
        device_timed_out={d: t.timed_out for d, t in s.telemetry.items()},
        device_rtt_ms={d: t.rtt_ms for d, t in s.telemetry.items()},
        outaged_elements=s.outaged,
    )


@pytest.fixture(scope="module")
def days() -> tuple[Case, dict[str, tuple[HourSample, ...]]]:
    """One ieee24 day per scenario; every day shares the same random physics (index 0)."""
    case = load_case("ieee24")
    scen = {
        "normal": get_scenario("ieee24", "normal"),
        "dos": DOS_BATTERY,
        "line": get_scenario("ieee24", "line-outage"),
        "uc2": get_scenario("ieee24", "uc2"),
    }
    plan = cyber_plan(case, list(scen.values()), DatasetConfig())
    out = {
        k: simulate_day(case, sc, seed=5, scenario_index=0, day=0, plan=plan)
        for k, sc in scen.items()
    }
    return case, out


def _quiet_hours(case: Case, normal: tuple[HourSample, ...]) -> list[int]:
    return [
        s.hour
        for s in normal
        if s.hour >= 6 and assess_step(evidence(case, s)).disturbance == "none"
    ]


def test_each_class_from_real_steps(days: tuple[Case, dict[str, tuple[HourSample, ...]]]) -> None:
    case, d = days
    quiet = _quiet_hours(case, d["normal"])
    assert quiet, "the seeded normal day should have a violation-free hour after 06:00"
    h = quiet[0]

    normal = assess_step(evidence(case, d["normal"][h]))
    assert normal.status == "normal" and normal.disturbance == "none", normal.reasons

    dos = assess_step(evidence(case, d["dos"][h]))  # same physics, Battery 2 flooded
    assert dos.disturbance == "cyber", dos.reasons
    assert "Battery 2" in dos.unreachable_controllers or any(
        dev == "Battery 2" for dev, _ in dos.slow_devices
    )
    assert dos.n_alerts > 0 and not dos.physical_evidence

    line = assess_step(evidence(case, d["line"][h]))  # Line 3-9 out, no cyber event
    assert line.disturbance == "physical", line.reasons
    assert line.outaged_elements == ("line 3-9",) and line.n_alerts == 0
    assert not line.cyber_evidence

    uc2 = assess_step(evidence(case, d["uc2"][h]))  # after the trip, with the DoS
    assert uc2.disturbance == "cyber_physical", uc2.reasons
    assert set(uc2.outaged_elements) == {"gen 22", "trafo 24-3"}
    assert any(dev in ("Gen 22", "OLTC 24-3") for dev, _ in uc2.slow_devices)


def test_before_the_events_every_day_is_the_normal_day(
    days: tuple[Case, dict[str, tuple[HourSample, ...]]],
) -> None:
    case, d = days
    for k in ("dos", "line", "uc2"):
        for h in range(6):
            a = assess_step(evidence(case, d[k][h]))
            b = assess_step(evidence(case, d["normal"][h]))
            assert a.disturbance == b.disturbance and a.cyber_evidence is False


def test_assess_latency_on_real_ieee24_steps(
    days: tuple[Case, dict[str, tuple[HourSample, ...]]],
) -> None:
    """Report (not assert) µs per step: evidence construction + ``assess_step``."""
    case, d = days
    steps = [s for day in d.values() for s in day]
    evs = [evidence(case, s) for s in steps]
    t0 = time.perf_counter()
    for _ in range(20):
        for ev in evs:
            assess_step(ev)
    assess_us = (time.perf_counter() - t0) / (20 * len(evs)) * 1e6
    t0 = time.perf_counter()
    for _ in range(20):
        for s in steps:
            assess_step(evidence(case, s))
    full_us = (time.perf_counter() - t0) / (20 * len(steps)) * 1e6
    logger.info("assess_step %.1f us/step; with evidence build %.1f us/step", assess_us, full_us)
    assert assess_us > 0 and full_us > 0
