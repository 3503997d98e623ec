"""What the control centre alerts on, from what it received and estimated.

Each hour :meth:`AlertRules.hour` turns the hour's readings into alert payloads:

* ``ids``: every IDS alert of the network tap since the last poll;
* ``estimator``: a measurement the state estimator rejected as bad data; a bus whose
  estimated net injection jumped far beyond the system's hourly ramp (load loss, feeder trip);
* ``master``: a device whose outstation stopped answering (newly, against the hour before);
* ``scada``: a breaker that newly reports open; a device setting that changed although the
  control centre commanded nothing (an injection, or a local operator).

:func:`state_alert_claims` says what an abnormal-state alert claims: ``"limits"`` when only
the band and branch-loading rules fired, else ``"disturbance"``; every other alert claims a
disturbance. Nothing here knows the scenario.
"""

from __future__ import annotations

from collections.abc import Collection, Mapping
from dataclasses import dataclass
from typing import Literal

import numpy as np
import numpy.typing as npt

from gridresponder.assess import StateAssessment
from gridresponder.cases import Case
from gridresponder.respond.estimate_types import StateEstimate
from gridresponder.respond.payloads import AlertPayload
from gridresponder.respond.reading import CyberReading, GridReading, settings_of

AlertSource = Literal["ids", "master", "estimator", "scada", "state"]
Claims = Literal["limits", "disturbance"]


def alert(
    source: AlertSource, msg: str, priority: int = 1, claims: Claims = "disturbance"
) -> AlertPayload:
    """One alert payload (``sid`` 0: not an IDS rule)."""
    return {"source": source, "claims": claims, "sid": 0, "msg": msg, "priority": priority}


def state_alert_claims(a: StateAssessment) -> Claims:
    """``"limits"`` when the only rules that fired are the band and the branch-loading ones."""
    limits = bool(a.violated_buses) + bool(a.overloaded_branches)
    only_limits = (
        a.converged
        and not a.cyber_evidence
        and not a.outaged_elements
        and not a.controllability_lost
        and limits > 0
        and len(a.reasons) == limits
    )
    return "limits" if only_limits else "disturbance"


@dataclass(frozen=True, slots=True)
class LoadStepRule:
    """When a bus's estimated injection has moved too far in an hour.

    Attributes:
        fraction: the move, beyond the system-wide relative change, as a fraction of the bus's
            share of the load (or of its own injection at a generator bus).
        min_mw: the smallest move alerted on, MW.
    """

    fraction: float = 0.3
    min_mw: float = 10.0


def _why_unreachable(cyber: CyberReading, device: str) -> str:
    if cyber.device_timed_out[device]:
        return "its outstation did not answer"
    return f"its outstation answered only after {cyber.device_rtt_ms[device]:.0f} ms"


@dataclass(frozen=True, slots=True)
class RulesMemory:
    """What the alert rules remember from the hour before (an engine resumes from it).

    Attributes:
        open_branches: the branches whose breakers reported open.
        expected: device → the setting it should report (as read or commanded).
        bus_p_mw: (n_bus,) estimated net injections, batteries netted out (None: none).
        load_mw: the system demand at that estimate, MW.
    """

    open_branches: tuple[tuple[str, int], ...] = ()
    expected: tuple[tuple[str, float], ...] = ()
    bus_p_mw: tuple[float, ...] | None = None
    load_mw: float = 0.0


class AlertRules:
    """The alert rules of one case, with what they remember from the hour before.

    Args:
        case: the case (its buses, loads, slack, batteries; no scenario).
        branch_names: ``(element, pandapower index)`` → branch name.
        load_step: the load-step rule's thresholds.
    """

    def __init__(
        self,
        case: Case,
        branch_names: Mapping[tuple[str, int], str],
        load_step: LoadStepRule | None = None,
    ) -> None:
        self.case = case
        self.branch_names = branch_names
        self.load_step = load_step or LoadStepRule()
        net = case.net
        pos = {int(b): k for k, b in enumerate(net.bus.index)}
        self._battery_pos = np.array([pos[b.bus - 1] for b in case.batteries], dtype=int)
        base = np.zeros(len(pos))
        np.add.at(base, [pos[int(b)] for b in net.load.bus], net.load.p_mw.to_numpy(dtype=float))
        self._base_bus_load = base
        self._base_load_total = float(base.sum()) or 1.0
        slack = {pos[int(b)] for b in net.ext_grid.bus}
        self._watched = np.array([k not in slack for k in range(len(pos))])
        self._open: frozenset[tuple[str, int]] = frozenset()
        self._expected: dict[str, float] = {}
        self._bus_p: tuple[npt.NDArray[np.float64], float] | None = None

    def hour(
        self,
        cyber: CyberReading,
        grid: GridReading,
        est: StateEstimate,
        load_mw: float,
        unreachable_before: Collection[str],
    ) -> list[AlertPayload]:
        """The hour's alerts (see the module docstring), in that order.

        Args:
            cyber: the hour's cyber reading.
            grid: the hour's telemetry.
            est: the hour's state estimate.
            load_mw: the system demand at the estimated operating point (the model's), MW.
            unreachable_before: devices found unreachable in the hour before.
        """
        out: list[AlertPayload] = [
            {
                "source": "ids",
                "claims": "disturbance",
                "sid": a.sid,
                "msg": a.msg,
                "priority": a.priority,
                "line": a.line,
            }
            for a in cyber.alerts
        ]
        out += [
            alert("estimator", f"bad data: {label} excluded by the state estimator", 2)
            for label in est.flagged
        ]
        out += [
            alert("master", f"{d} unreachable: {_why_unreachable(cyber, d)}", 3)
            for d in sorted(cyber.unreachable - frozenset(unreachable_before))
        ]
        out += self._scada(grid)
        out += self._load_steps(est, grid, load_mw)
        return out

    def memory(self) -> RulesMemory:
        """What the rules remember now."""
        bus_p = None if self._bus_p is None else tuple(float(x) for x in self._bus_p[0])
        return RulesMemory(
            tuple(sorted(self._open)),
            tuple(sorted(self._expected.items())),
            bus_p,
            0.0 if self._bus_p is None else float(self._bus_p[1]),
        )

    def recall(self, memory: RulesMemory) -> None:
        """Remember ``memory`` (what :meth:`memory` returned, e.g. before a crash)."""
        self._open = frozenset(memory.open_branches)
        self._expected = dict(memory.expected)
        self._bus_p = (
            None
            if memory.bus_p_mw is None
            else (np.asarray(memory.bus_p_mw, dtype=float), float(memory.load_mw))
        )

    def commanded(self, device: str, value: float) -> None:
        """``device`` acknowledged ``value``: the next reading should report it."""
        self._expected[device] = float(value)

    def _scada(self, grid: GridReading) -> list[AlertPayload]:
        names = self.branch_names
        opened = sorted(names.get(k, f"{k[0]} {k[1]}") for k in grid.open_branches - self._open)
        out = [alert("scada", f"{n} open: its breaker reports open") for n in opened]
        self._open = frozenset(grid.open_branches)
        now = settings_of(self.case, grid.settings)
        for device, value in now.items():
            if device in grid.stale or device not in self._expected:
                continue
            if self.case.devices.kind_of(device) == "battery":
                continue  # a battery's own controller limits its set-point by SoC
            if abs(value - self._expected[device]) > 1e-6:
                msg = f"{device} changed to {value:g} without a command from the control centre"
                out.append(alert("scada", msg))
        self._expected = now
        return out

    def _load_steps(
        self, est: StateEstimate, grid: GridReading, load_mw: float
    ) -> list[AlertPayload]:
        """A bus whose estimated injection jumped beyond the system's hourly ramp.

        The estimated net injection of every bus but the slack (batteries netted out, as their
        set-points are known) is compared with last hour's scaled by the system's load ramp;
        the daily ramp moves every bus together and the per-bus variation stays inside it.
        """
        if not est.converged:
            self._bus_p = None
            return []
        p = np.asarray(est.bus_p_mw, dtype=float).copy()
        np.subtract.at(p, self._battery_pos, np.asarray(grid.settings.battery_p_mw, dtype=float))
        prev, self._bus_p = self._bus_p, (p, load_mw)
        if prev is None or not np.isfinite(load_mw) or prev[1] <= 0:
            return []
        p_prev, load_prev = prev
        ramp = load_mw / load_prev
        dev = p - ramp * p_prev
        share = self._base_bus_load * (load_mw / self._base_load_total)
        scale = np.maximum(share, np.abs(ramp * p_prev))  # a generator bus: its own output
        rule = self.load_step
        limit = np.maximum(rule.min_mw, rule.fraction * scale)
        out = []
        for k in np.flatnonzero((np.abs(dev) > limit) & self._watched & np.isfinite(dev)):
            verb = "dropped" if dev[k] > 0 else "rose"  # injection up = demand down
            msg = (
                f"Bus {int(self.case.bus_numbers[k])} demand {verb} by {abs(dev[k]):.0f} MW "
                "beyond the system's hourly change (state estimate)"
            )
            out.append(alert("estimator", msg, 2))
        return out
