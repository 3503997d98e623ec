"""The simulated SCADA side of a fusion dataset: which outstations exist, which are attacked.

Split from :mod:`gridresponder.env.fusion_data` (its docstring has the full method): the
device → outstation plan (:class:`CyberPlan`), the attack schedule of a scenario-day on a
:class:`~gridresponder.cyber.sim_channel.Dnp3Channel`, and the outstations' measured values.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from gridresponder.cases import Case
from gridresponder.cases.scenarios import (
    BreakerTrip,
    DeviceUnreachable,
    ResolvedScenario,
    Scenario,
    SetpointInjection,
)
from gridresponder.cyber.attacks import CommandInjection, DosAttack
from gridresponder.cyber.sim_channel import Dnp3Channel
from gridresponder.errors import InputError
from gridresponder.grid import PowerFlowResult, Setpoints

if TYPE_CHECKING:
    from gridresponder.env.fusion_data import DatasetConfig

INJECTION_OFFSET_S = 0.5


@dataclass(frozen=True, slots=True)
class CyberPlan:
    """The simulated SCADA network of a dataset.

    Attributes:
        devices: ``(device, kind, outstation)`` for :meth:`Dnp3Channel.for_devices`.
        monitored: outstations whose poll RTT is the ``rtt_ms`` feature.
        element_device: ``(element, buses)`` of a tripped element → its DNP3 device.
    """

    devices: tuple[tuple[str, str, str], ...]
    monitored: tuple[str, ...]
    element_device: tuple[tuple[tuple[str, tuple[int, ...]], str], ...]

    def device_of(self, element: str, buses: tuple[int, ...]) -> str:
        """The DNP3 device of a tripped element."""
        key = (element, tuple(sorted(buses)))
        return dict(self.element_device)[key]

    def outstation_of(self, device: str) -> str:
        """The outstation serving ``device``."""
        return next(o for d, _, o in self.devices if d == device)


def cyber_plan(case: Case, scenarios: Sequence[Scenario], config: DatasetConfig) -> CyberPlan:
    """One outstation per device, trip targets added, and the monitored outstations."""
    devices: list[tuple[str, str, str]] = [(c.name, "capacitor", "") for c in case.capacitors]
    devices += [(o.name, "oltc", "") for o in case.oltcs]
    devices += [(b.name, "battery", "") for b in case.batteries]
    elem_dev: dict[tuple[str, tuple[int, ...]], str] = {}
    targets: list[str] = []
    for sc in scenarios:
        for e in sc.events:
            if isinstance(e, BreakerTrip):
                key = (e.element, tuple(sorted(e.buses)))
                if key not in elem_dev:
                    oltc = [o.name for o in case.oltcs if {o.hv_bus, o.lv_bus} == set(e.buses)]
                    if e.element == "trafo" and oltc:
                        name = oltc[0]
                    elif e.element == "gen":
                        name = f"Gen {e.buses[0]}"
                        devices.append((name, "generator", ""))
                    else:
                        name = f"Breaker {e.element} {'-'.join(map(str, e.buses))}"
                        devices.append((name, "breaker", ""))
                    elem_dev[key] = name
                targets.append(elem_dev[key])
            elif isinstance(e, DeviceUnreachable | SetpointInjection):
                targets.append(e.device)
    table = tuple((d, k, f"OS {d}") for d, k, _ in devices)
    stations = {d: o for d, _, o in table}
    if config.monitored is not None:
        unknown = sorted(set(config.monitored) - set(stations.values()))
        if unknown:
            raise InputError(f"monitored outstation(s) {unknown} are not in the device map")
        monitored = tuple(config.monitored)
    elif targets:
        monitored = tuple(sorted({stations[t] for t in targets}))
    else:
        monitored = tuple(sorted(stations.values()))
    return CyberPlan(table, monitored, tuple(elem_dev.items()))


def outage_keys(
    case: Case, outages: frozenset[tuple[str, int]]
) -> tuple[tuple[str, tuple[int, ...]], ...]:
    """``(element, bus numbers)`` of each outage (gen: its bus; branches: from/HV, to/LV)."""
    net = case.net
    keys: list[tuple[str, tuple[int, ...]]] = []
    for element, idx in sorted(outages):
        row = net[element].loc[idx]
        if element in ("gen", "load"):
            keys.append((element, (int(row.bus) + 1,)))
        elif element == "trafo":
            keys.append((element, (int(row.hv_bus) + 1, int(row.lv_bus) + 1)))
        else:
            keys.append((element, (int(row.from_bus) + 1, int(row.to_bus) + 1)))
    return tuple(keys)


def outage_names(case: Case, outages: frozenset[tuple[str, int]]) -> tuple[str, ...]:
    """Readable names (``"trafo 24-3"``, ``"gen 22"``) of an hour's outages."""
    return tuple(f"{e} {'-'.join(map(str, b))}" for e, b in outage_keys(case, outages))


def schedule_attacks(
    channel: Dnp3Channel, resolved: ResolvedScenario, plan: CyberPlan, cfg: DatasetConfig
) -> dict[int, set[str]]:
    """Schedule the scenario's cyber events; returns hour → attacked devices."""
    attacked: dict[int, set[str]] = {}
    for e in resolved.scenario.events:
        t0, t1 = 3600.0 * e.start_hour, 3600.0 * e.end_hour
        if isinstance(e, DeviceUnreachable | BreakerTrip):
            dev = (
                e.device if isinstance(e, DeviceUnreachable) else plan.device_of(e.element, e.buses)
            )
            flood = cfg.dos_flood if isinstance(e, DeviceUnreachable) else cfg.trip_flood
            station = plan.outstation_of(dev)
            channel.schedule(DosAttack(outstation=station, start_s=t0, end_s=t1, flood=flood))
            for h in range(e.start_hour, e.end_hour):
                attacked.setdefault(h, set()).add(dev)
            if isinstance(e, BreakerTrip):
                channel.schedule(CommandInjection(dev, 0.0, at_s=t0 + INJECTION_OFFSET_S))
        elif isinstance(e, SetpointInjection):
            channel.schedule(CommandInjection(e.device, e.value, at_s=t0 + INJECTION_OFFSET_S))
    return attacked


def outstation_truth(
    case: Case, plan: CyberPlan, sp: Setpoints, res: PowerFlowResult
) -> dict[str, dict[str, float]]:
    """The field values each outstation reports this hour."""
    vm = res.vm_pu if res.converged else np.zeros(case.n_bus)
    out: dict[str, dict[str, float]] = {}
    for k, c in enumerate(case.capacitors):
        on = float(sp.cap_on[k])
        out[c.name] = {"status": on, "q_mvar": on * c.q_mvar * float(vm[c.bus - 1]) ** 2}
    for k, o in enumerate(case.oltcs):
        out[o.name] = {"tap_pos": float(sp.tap_pos[k])}
    for k, b in enumerate(case.batteries):
        out[b.name] = {"p_mw": float(sp.battery_p_mw[k]), "q_mvar": 0.0, "soc": 0.5}
    off = {(e, tuple(sorted(b))) for e, b in outage_keys(case, sp.outages)}
    gen_bus = case.net.gen.bus.to_numpy()
    for (element, buses), dev in plan.element_device:
        status = 0.0 if (element, buses) in off else 1.0
        if element == "gen":
            rows = np.flatnonzero(gen_bus == buses[0] - 1)
            p = float(sp.gen_p_mw[rows].sum()) * status
            out[dev] = {"status": status, "p_mw": p, "vm_pu": float(vm[buses[0] - 1])}
        elif dev not in out:
            out[dev] = {"status": status}
    return out
