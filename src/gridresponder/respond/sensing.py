"""What the engine reads each hour: cyber state, measurements, the evidence for assessment.

Also the cyber trace of a scenario's malicious commands: the environment applies a
``BreakerTrip`` as an outage; on the DNP3 channel the attacker's DIRECT_OPERATE is injected
into the outstation of a device at the tripped element (its OLTC, or a device at the
generator's bus), so the IDS sees the command frame as it would in the field.
"""

from __future__ import annotations

import logging
from typing import Any

import numpy as np

from gridresponder.assess import StepEvidence
from gridresponder.cases.scenarios import (
    BreakerTrip,
    DeviceUnreachable,
    LoadLoss,
    Outage,
    Scenario,
    SetpointInjection,
)
from gridresponder.env.voltvar import VoltVarEnv
from gridresponder.respond.recommend import device_values

logger = logging.getLogger(__name__)

_INJECTION_OFFSET_S = 0.5


def read_cyber(env: VoltVarEnv) -> dict[str, Any]:
    """Per-device RTT and reachability from the env's channel, and the IDS alerts since last."""
    link = env.link
    names = env.case.devices.names
    rtt = dict(zip(names, link.rtt_ms, strict=True))
    reach = dict(zip(names, link.reachable, strict=True))
    drain = getattr(link.channel, "drain_alerts", None)
    alerts = [
        {
            "source": "ids",
            "sid": int(a.sid),
            "msg": a.msg,
            "priority": int(a.priority),
            "line": a.to_fast_alert(),
        }
        for a in (drain() if callable(drain) else [])
    ]
    timed_out = {n: reach[n] < 0.5 for n in names}
    return {
        "alerts": alerts,
        "device_rtt_ms": rtt,
        "device_timed_out": timed_out,
        "unreachable": {n for n, t in timed_out.items() if t},
        "rtt_ms": max(rtt.values(), default=0.0),
        "timed_out": any(timed_out.values()),
    }


def measurement_payload(env: VoltVarEnv, r: Any, cyber: dict[str, Any]) -> dict[str, Any]:
    """The ``measurements`` event: voltages, losses, device settings and SoC, cyber state."""
    names = env.case.devices.names
    values = device_values(env, env.hold_action())
    devices: dict[str, dict[str, float]] = {n: {"setting": float(values[n])} for n in names}
    for b, soc in zip(env.case.batteries, env.soc_now(), strict=True):
        devices[b.name]["soc"] = float(soc)
    outstations = {
        n: {
            "rtt_ms": float(cyber["device_rtt_ms"][n]),
            "timed_out": bool(cyber["device_timed_out"][n]),
            "reachable": not cyber["device_timed_out"][n],
        }
        for n in names
    }
    return {
        "vm_pu": [float(v) if np.isfinite(v) else 0.0 for v in r.vm_pu],
        "bus_numbers": [int(b) for b in r.bus_numbers],
        "losses_mw": float(r.losses_mw) if np.isfinite(r.losses_mw) else 0.0,
        "devices": devices,
        "cyber": {"outstations": outstations, "links": []},
    }


def step_evidence(
    env: VoltVarEnv, h: int, measured: Any, cyber: dict[str, Any], prob: float | None
) -> StepEvidence:
    """The state-evaluation input of one hour."""
    return StepEvidence(
        hour=h,
        bus_numbers=tuple(int(b) for b in measured.bus_numbers),
        vm_pu=np.asarray(measured.vm_pu, dtype=float),
        branch_names=measured.branches.names,
        loading_percent=np.nan_to_num(np.asarray(measured.loading_percent, dtype=float)),
        converged=measured.converged,
        ids_alerts=tuple((int(a["sid"]), str(a["msg"])) for a in cyber["alerts"]),
        device_timed_out=cyber["device_timed_out"],
        device_rtt_ms=cyber["device_rtt_ms"],
        unreachable_controllers=tuple(sorted(cyber["unreachable"])),
        outaged_elements=tuple(sorted(env.outaged_now())),
        detector_probability=prob,
    )


def detects_event(scenario: Scenario, h: int, disturbance: str) -> bool:
    """Does an assessment at hour ``h`` see one of the scenario's started events?

    A DoS is seen as a cyber disturbance, an outage or load loss as a physical one, and a
    malicious command (its trace and its effect) as either.
    """
    kinds: set[str] = set()
    for e in scenario.events:
        if e.start_hour > h or h >= e.end_hour:
            continue
        if isinstance(e, DeviceUnreachable):
            kinds |= {"cyber"}
        elif isinstance(e, Outage | LoadLoss):
            kinds |= {"physical"}
        elif isinstance(e, BreakerTrip | SetpointInjection):
            kinds |= {"cyber", "physical"}
    if disturbance == "cyber_physical":
        return bool(kinds)
    return disturbance in kinds


def schedule_cyber_trace(env: VoltVarEnv, scenario: Scenario) -> None:
    """Inject each malicious command of ``scenario`` into the env's DNP3 channel (if any)."""
    channel = env.link.channel
    schedule = getattr(channel, "schedule", None)
    if not callable(schedule):
        return
    from gridresponder.cyber.attacks import CommandInjection

    case = env.case
    for e in scenario.events:
        if isinstance(e, SetpointInjection):
            target, value = e.device, e.value
        elif isinstance(e, BreakerTrip):
            buses = set(e.buses)
            near = [o.name for o in case.oltcs if {o.hv_bus, o.lv_bus} == buses]
            near += [b.name for b in case.batteries if b.bus in buses]
            near += [c.name for c in case.capacitors if c.bus in buses]
            if not near:
                logger.info(
                    "no outstation near %s %s: its trip leaves no DNP3 trace", e.element, e.buses
                )
                continue
            target, value = near[0], 0.0
        else:
            continue
        schedule(CommandInjection(target, value, at_s=3600.0 * e.start_hour + _INJECTION_OFFSET_S))
