"""The plant: the one true system behind the SCADA network.

A :class:`Plant` is a case's grid on one day of a scenario, its device state (capacitors,
taps, battery set-points and states of charge, breakers), the scenario's attacker and the DNP3
outstations in front of it (:attr:`Plant.scada`'s layout). Nothing changes a device but a
command an outstation decoded: each outstation's ``on_command`` hands the decoded value to the
plant (a battery's own controller limits its set-point to what its state of charge allows, an
OLTC refuses a tap out of range). The grid is re-solved and every database refreshed before
anyone looks again (the next READ any outstation answers, or the end of the hour), so a batch
of commands costs one power flow, not one each.

Hour by hour: :meth:`Plant.begin_hour` (the hour's loads, dispatch, outages, breaker
transitions and attacker frames; solve; refresh the outstations with noise and deadbands),
the control centre works through :meth:`Plant.wire` (or a live wire,
:class:`~gridresponder.plant.live.LivePlant`), then :meth:`Plant.end_hour` integrates the
batteries over the hour and records the hour's truth in :attr:`Plant.log`.

Breakers: a branch is out when the scenario's timeline has it out (``Outage``, and the physical
side of ``BreakerTrip``) or when a ``closed`` = 0 CROB opened it; an opened breaker stays open
until a close CROB or until the scenario's outage of that element ends (the element is
restored). A close CROB on an element the scenario holds out is refused (HARDWARE_ERROR).
"""

from __future__ import annotations

import logging
import math
from dataclasses import replace

import numpy as np
import numpy.typing as npt

from gridresponder.cases import Case
from gridresponder.cases.battery import BatteryBank, BatteryLimits
from gridresponder.cases.calendar import HOURS, N_DAYS
from gridresponder.cases.profiles import LoadPerturbation, day_profile
from gridresponder.cases.scada import ScadaSpec
from gridresponder.cases.scenarios import Scenario, resolve
from gridresponder.cyber.attacks import DosAttack
from gridresponder.cyber.dnp3.objects import CommandStatus
from gridresponder.cyber.outstation import CommandHandler, Outstation
from gridresponder.cyber.points import build_point_map
from gridresponder.cyber.sim_channel import Dnp3Channel, Dnp3ChannelConfig
from gridresponder.errors import InputError
from gridresponder.grid import PowerFlow, PowerFlowResult, Setpoints
from gridresponder.grid.operating import DayConditions
from gridresponder.plant.attacker import CyberAction, cyber_trace
from gridresponder.plant.measure import FieldMeasurements
from gridresponder.plant.records import EventOnset, HourTruth, MeasurementNoise, PlantLog
from gridresponder.plant.wire import CommandTap, Decoded, SimMasterWire

log = logging.getLogger(__name__)


class Plant:
    """One case's true grid on one day of a scenario, behind its DNP3 outstations.

    Args:
        case: the case.
        scenario: the scenario (its physical events shape the hours, its cyber events become
            network and attacker phenomena, :func:`~gridresponder.plant.attacker.cyber_trace`).
        day: day of the year, 0–363.
        seed: the per-load variation is ``day_profile(..., default_rng(seed))`` (the env's
            draw); network and noise draw from generators spawned from ``seed``, the network
            from a fresh one each hour (so what the master sends in one hour does not change
            the network's draws in the next: a control centre that restarts mid-hour and
            reads its devices back leaves the following hours as they would have been).
        noise: measurement noise and deadbands (default :class:`MeasurementNoise`).
        channel: simulated network and master settings (its ``wan_uplinks`` are the case's:
            the WAN is part of the case's SCADA layout).
        flow: a never-solved :class:`~gridresponder.grid.PowerFlow` of ``case`` for the plant
            to own (a clone of a template, :meth:`PowerFlow.clone`, spares converting the case
            once per plant); a new one when None.
        load_perturbation: a day's load perturbation drawn first from the same generator
            (``day_profile(..., default_rng(seed), load_perturbation)``, the env's draw with
            its ``load_perturbation``), or None.

    Raises:
        InputError: a day outside 0–363 or a scenario that does not fit the case.
    """

    def __init__(
        self,
        case: Case,
        scenario: Scenario,
        *,
        day: int,
        seed: int,
        noise: MeasurementNoise | None = None,
        channel: Dnp3ChannelConfig | None = None,
        flow: PowerFlow | None = None,
        load_perturbation: LoadPerturbation | None = None,
    ) -> None:
        if not 0 <= day < N_DAYS:
            raise InputError(f"day {day} outside 0–{N_DAYS - 1}")
        self.case, self.scenario, self.day = case, scenario, int(day)
        self.scada = ScadaSpec.of(case)
        self.log = PlantLog(natures=tuple(e.nature for e in scenario.events))
        resolved = resolve(scenario, case)
        profile = day_profile(case.spec.profile, day, len(case.net.load),
                              np.random.default_rng(seed), load_perturbation)  # fmt: skip
        self._conditions = DayConditions(case, profile, resolved)
        self._offsets = resolved.measurement_offsets  # (24,) bus → vm offset, p.u.
        self._scenario_out = resolved.outages
        self._active = tuple(
            tuple(k for k, e in enumerate(scenario.events) if e.start_hour <= h < e.end_hour)
            for h in range(HOURS)
        )
        net_ss, noise_ss = np.random.SeedSequence(seed).spawn(2)
        self._net_ss = net_ss
        pmap = build_point_map(self.scada.device_rows())
        self.outstations: tuple[Outstation, ...] = tuple(
            Outstation(om, on_command=self._handler(om.name), before_read=self._settle)
            for om in pmap.outstations
        )
        self._cap = {x.name: k for k, x in enumerate(case.capacitors)}
        self._oltc = {x.name: k for k, x in enumerate(case.oltcs)}
        self._bat = {x.name: k for k, x in enumerate(case.batteries)}
        self._branch = {r.device: r.element for r in self.scada.of_kind("branch")}
        self._limits = [BatteryLimits.of(b) for b in case.batteries]
        self._bank = BatteryBank(self._limits)  # the env's battery model, on this plant's arrays
        self._soc: npt.NDArray[np.float64] = np.array([b.soc_init for b in case.batteries])
        self._cmd_mw = np.zeros(len(case.batteries))
        self._opened: set[tuple[str, int]] = set()
        self._flow = flow if flow is not None else PowerFlow(case)
        self._stale_solve = self._stale_report = False
        self._sp = Setpoints.neutral(case)
        self._hour = -1
        self._hour_open = False
        self._tap = CommandTap(self.scada, self.log.commands, lambda: self._net.now_s)
        self._meas = FieldMeasurements(
            case,
            self.scada,
            self.outstations,
            noise or MeasurementNoise(),
            np.random.default_rng(noise_ss),
        )
        config = replace(channel or Dnp3ChannelConfig(), wan_uplinks=self.scada.wan_uplinks)
        self._net = Dnp3Channel.serving(self.outstations, np.random.default_rng(net_ss), config)
        #: the scenario's network and attacker actions (plant side: never give these out).
        self.attacks: tuple[CyberAction, ...] = cyber_trace(scenario, case, self.scada)
        for action in self.attacks:
            self._net.schedule(action)
        self._result: PowerFlowResult = self._flow.solve(self._sp)
        self._wire = SimMasterWire(self._net, self._tap)

    # ---- the hour ---------------------------------------------------------------------------

    @property
    def hour(self) -> int:
        """The hour begun last (-1 before the first)."""
        return self._hour

    @property
    def hour_open(self) -> bool:
        """An hour was begun and not yet ended."""
        return self._hour_open

    @property
    def now_s(self) -> float:
        """The plant's (and network's) clock, s since midnight."""
        return self._net.now_s

    def begin_hour(self, hour: int) -> None:
        """Start ``hour``: its conditions and attacker frames, solve, refresh the outstations.

        Raises:
            InputError: an hour outside 0–23 or not after the hour begun last.
        """
        if not 0 <= hour < HOURS or hour <= self._hour:
            raise InputError(f"begin_hour({hour}): need {self._hour} < hour <= {HOURS - 1}")
        prev_out = self._scenario_out[self._hour] if self._hour >= 0 else frozenset()
        self._opened -= prev_out - self._scenario_out[hour]  # restored when the outage ends
        self._hour, self._hour_open = hour, True
        for k in self._active[hour]:
            if not any(o.event == k for o in self.log.onsets):
                self.log.onsets.append(EventOnset(k, type(self.scenario.events[k]).__name__, hour))
        self._meas.offsets = self._offsets[hour]
        self._sp = self._sp.with_(battery_p_mw=self._bank.project(self._soc, self._cmd_mw))
        ss = self._net_ss
        hour_ss = np.random.SeedSequence(ss.entropy, spawn_key=(*ss.spawn_key, hour))
        self._net.reseed(np.random.default_rng(hour_ss))
        self._net.advance_to(3600.0 * hour)
        self._solve()
        self._tap.start()
        self._tap.attacker_sent(self._net.deliver_injections(3600.0 * (hour + 1) - 1e-6))
        self._net.report_floods_until(3600.0 * (hour + 1))  # the hour's flood, as it begins

    def end_hour(self) -> HourTruth:
        """Integrate the batteries over the hour at the current set-points; record the truth.

        Raises:
            InputError: no hour begun.
        """
        if not self._hour_open:
            raise InputError("end_hour() without begin_hour()")
        self._settle()
        self._hour_open = False
        r, sp, c = self._result, self._sp, self.case
        settings: dict[str, float] = {
            x.name: float(sp.cap_on[k]) for k, x in enumerate(c.capacitors)
        }
        settings |= {x.name: float(sp.tap_pos[k]) for k, x in enumerate(c.oltcs)}
        settings |= {x.name: float(sp.battery_p_mw[k]) for k, x in enumerate(c.batteries)}
        self._soc = self._bank.advance(self._soc, sp.battery_p_mw)
        truth = HourTruth(
            self._hour,
            r.converged,
            r.vm_pu.copy(),
            float(r.losses_mw),
            float(r.load_mw),
            settings,
            self._soc.copy(),
            self._active[self._hour],
        )
        self.log.hours.append(truth)
        self._stale_report = True  # the SoC moved: refreshed before the next READ
        return truth

    @property
    def tap(self) -> CommandTap:
        """Plant-side command bookkeeping (a live wire reports its sends to it)."""
        return self._tap

    def flooded(self, outstation: str) -> bool:
        """Whether the scenario's DoS floods ``outstation``'s link now (plant side)."""
        t = self._net.now_s
        return any(
            isinstance(a, DosAttack) and a.outstation == outstation and a.active(t)
            for a in self.attacks
        )

    def wire(self) -> SimMasterWire:
        """The simulated SCADA network as the control centre's master sees it."""
        return self._wire

    # ---- physics ----------------------------------------------------------------------------

    def _outages(self) -> frozenset[tuple[str, int]]:
        hour = max(self._hour, 0)
        return self._scenario_out[hour] | frozenset(self._opened)

    def _settle(self) -> None:
        """Solve and refresh the databases if a command (or the hour's end) left them stale."""
        if self._stale_solve:
            self._solve()
        elif self._stale_report:
            self._refresh()

    def _solve(self) -> None:
        self._stale_solve = False
        hc = self._conditions[max(self._hour, 0)]
        self._sp = hc.apply(self._sp).with_(outages=self._outages())
        self._result = self._flow.solve(self._sp)
        if not self._result.converged:
            log.warning("plant %s hour %d: power flow did not converge", self.case.name, self._hour)
        self._refresh()

    def _refresh(self) -> None:
        self._stale_report = False
        open_br = frozenset(k for k in self._outages() if k[0] in ("line", "trafo"))
        self._meas.report(self._meas.truth(self._result, self._sp, self._soc, open_br))

    def _handler(self, outstation: str) -> CommandHandler:
        def on_command(device: str, point: str, value: float) -> CommandStatus:
            status = self._apply(device, point, value)
            self._tap.decoded(Decoded(outstation, device, point, float(value), int(status)))
            return status

        return on_command

    def _apply(self, device: str, point: str, value: float) -> CommandStatus:
        """Apply one decoded command (see module docstring); the solve waits for a READ."""
        sp = self._sp
        ok = math.isfinite(value)
        if device in self._cap and point == "status":
            on = sp.cap_on.copy()
            on[self._cap[device]] = value >= 0.5
            self._sp = sp.with_(cap_on=on)
        elif device in self._oltc and point == "tap_pos":
            o = self.case.oltcs[self._oltc[device]]
            if not ok or value != round(value) or not o.tap_min <= value <= o.tap_max:
                return _refused(device, point, value, f"taps {o.tap_min}..{o.tap_max}")
            taps = sp.tap_pos.copy()
            taps[self._oltc[device]] = round(value)
            self._sp = sp.with_(tap_pos=taps)
        elif device in self._bat and point == "setpoint_mw":
            k = self._bat[device]
            if not ok or abs(value) > self._limits[k].p_max_mw + 1e-9:
                return _refused(device, point, value, f"|MW| <= {self._limits[k].p_max_mw:g}")
            self._cmd_mw[k] = value
            p = sp.battery_p_mw.copy()
            p[k] = self._bank.project(self._soc, self._cmd_mw)[k]
            self._sp = sp.with_(battery_p_mw=p)
        elif device in self._branch and point == "closed":
            key = self._branch[device]
            if value >= 0.5:
                if key in self._scenario_out[max(self._hour, 0)]:
                    return CommandStatus.HARDWARE_ERROR
                self._opened.discard(key)
            else:
                self._opened.add(key)
        else:
            return CommandStatus.NOT_SUPPORTED
        log.info("plant: %s.%s = %g applied", device, point, value)
        self._stale_solve = True
        return CommandStatus.SUCCESS


def _refused(device: str, point: str, value: float, limits: str) -> CommandStatus:
    """A command the device refuses, logged: a scenario's injection may ask for it."""
    log.warning("plant: %s.%s = %g refused: out of range (%s)", device, point, value, limits)
    return CommandStatus.OUT_OF_RANGE
