from __future__ import annotations

import dataclasses
import json
from typing import Any

import numpy as np
import pytest

from gridresponder.assess import (
    AlertSummary,
    AssessConfig,
    StepEvidence,
    assess_step,
    bench_assess,
)
from gridresponder.errors import InputError

N_BUS, N_BR = 24, 38


def quiet_step(**changes: Any) -> StepEvidence:
    """A healthy 24-bus step: flat 1.0 pu, 50 % loading, fast links, no alerts."""
    base = StepEvidence(
        hour=10,
        bus_numbers=tuple(range(1, N_BUS + 1)),
        vm_pu=np.full(N_BUS, 1.0),
        branch_names=tuple(f"line {k}" for k in range(N_BR)),
        loading_percent=np.full(N_BR, 50.0),
        device_timed_out={"Battery 1": False, "Capacitor 1": False},
        device_rtt_ms={"Battery 1": 15.0, "Capacitor 1": 17.0},
        detector_probability=0.05,
        rank_before=6,
        rank_after=6,
    )
    return dataclasses.replace(base, **changes)


def test_normal_step() -> None:
    a = assess_step(quiet_step())
    assert a.status == "normal" and not a.is_abnormal
    assert a.disturbance == "none"
    assert a.reasons == ()
    assert a.violated_buses == () and a.overloaded_branches == ()
    assert a.controllability_lost is False


def test_cyber_step_from_alerts_only() -> None:
    alerts = ((5000001, "TCP SYN flood attack detected"),) * 3 + ((1111201, "Disable"),)
    a = assess_step(quiet_step(ids_alerts=alerts))
    assert a.status == "abnormal" and a.disturbance == "cyber"
    assert a.cyber_evidence and not a.physical_evidence
    assert a.n_alerts == 4
    assert a.alerts == (
        AlertSummary(5000001, "TCP SYN flood attack detected", 3),
        AlertSummary(1111201, "Disable", 1),
    )


def test_cyber_step_from_timeout_marks_controller_unreachable() -> None:
    a = assess_step(
        quiet_step(
            device_timed_out={"Battery 1": True, "Capacitor 1": False},
            device_rtt_ms={"Battery 1": 5000.0, "Capacitor 1": 15.0},
            rank_after=5,
        )
    )
    assert a.disturbance == "cyber"
    assert a.unreachable_controllers == ("Battery 1",)
    assert a.slow_devices == (("Battery 1", 5000.0),)
    assert a.controllability_lost is True
    assert any("rank 6 -> 5" in r for r in a.reasons)


def test_cyber_step_from_rtt_anomaly_only() -> None:
    a = assess_step(quiet_step(device_rtt_ms={"Battery 1": 140.0, "Capacitor 1": 15.0}))
    assert a.disturbance == "cyber"
    assert a.unreachable_controllers == ()
    assert a.slow_devices == (("Battery 1", 140.0),)
    relaxed = assess_step(
        quiet_step(device_rtt_ms={"Battery 1": 140.0}), AssessConfig(rtt_anomaly_ms=200.0)
    )
    assert relaxed.disturbance == "none"


def test_cyber_step_from_listed_unreachable() -> None:
    a = assess_step(quiet_step(unreachable_controllers=("OLTC 1-4",)))
    assert a.disturbance == "cyber" and a.unreachable_controllers == ("OLTC 1-4",)


def test_physical_step_violations_and_overloads() -> None:
    vm = np.full(N_BUS, 1.0)
    vm[2], vm[23] = 0.93, 1.061  # buses 3 and 24
    load = np.full(N_BR, 50.0)
    load[5] = 117.5
    a = assess_step(quiet_step(vm_pu=vm, loading_percent=load))
    assert a.disturbance == "physical"
    assert a.physical_evidence and not a.cyber_evidence
    assert a.violated_buses == ((3, 0.93), (24, 1.061))
    assert a.overloaded_branches == (("line 5", 117.5),)
    assert any("worst bus 3" in r for r in a.reasons)


def test_physical_step_from_outage_and_divergence() -> None:
    a = assess_step(quiet_step(outaged_elements=("trafo 3-24",)))
    assert a.disturbance == "physical" and a.outaged_elements == ("trafo 3-24",)
    vm = np.full(N_BUS, np.nan)
    d = assess_step(quiet_step(converged=False, vm_pu=vm))
    assert d.disturbance == "physical" and d.converged is False
    assert d.violated_buses == ()  # a diverged solution lists no violations
    assert "power flow diverged" in d.reasons


def test_cyber_physical_step() -> None:
    vm = np.full(N_BUS, 1.0)
    vm[21] = 0.94
    a = assess_step(
        quiet_step(
            vm_pu=vm,
            outaged_elements=("gen 22", "trafo 3-24"),
            ids_alerts=((5000001, "TCP SYN flood attack detected"),),
            device_timed_out={"Battery 1": True},
            detector_probability=0.97,
            rank_after=4,
        )
    )
    assert a.disturbance == "cyber_physical" and a.status == "abnormal"
    assert a.violated_buses == ((22, 0.94),)
    assert a.controllability_lost
    assert a.detector_probability == pytest.approx(0.97)
    json.dumps(a.to_dict())
    assert a.to_dict()["violated_buses"] == [{"bus": 22, "vm_pu": 0.94}]


def test_detector_alone_is_abnormal_but_unclassified() -> None:
    a = assess_step(quiet_step(detector_probability=0.8))
    assert a.status == "abnormal" and a.disturbance == "none"
    assert any("undetermined" in r for r in a.reasons)
    b = assess_step(quiet_step(detector_probability=0.8), AssessConfig(detector_threshold=0.9))
    assert b.status == "normal"


def test_band_edges_are_normal() -> None:
    vm = np.full(N_BUS, 1.0)
    vm[0], vm[1] = 0.95, 1.05
    load = np.full(N_BR, 100.0)
    assert assess_step(quiet_step(vm_pu=vm, loading_percent=load)).status == "normal"


def test_bad_evidence_is_input_error() -> None:
    with pytest.raises(InputError):
        assess_step(quiet_step(vm_pu=np.ones(3)))
    with pytest.raises(InputError):
        assess_step(quiet_step(loading_percent=np.ones(2)))
    with pytest.raises(InputError):
        assess_step(quiet_step(detector_probability=1.5))
    with pytest.raises(InputError):
        assess_step(quiet_step(rank_after=None))
    with pytest.raises(InputError):
        assess_step(quiet_step(vm_pu=np.full(N_BUS, np.nan)))  # converged but NaN
    with pytest.raises(InputError):
        AssessConfig(vm_min_pu=1.1)


def test_bench_reports_microseconds() -> None:
    assert bench_assess(repeats=20) > 0.0  # reported, never asserted
