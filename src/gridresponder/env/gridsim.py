"""The grid simulator behind the DNP3 outstations of a case (the ``dnp3 outstation`` server).

The plant of a run is :class:`gridresponder.plant.Plant` (scenario timeline, attacker, noise,
breakers, log); this is the single-hour server the CLI and the legacy live grid use, on the
same device map (:mod:`gridresponder.cases.scada`) and battery model
(:mod:`gridresponder.plant.battery`).

:class:`GridSimulator` holds a case's setpoints for one hour of a day and scenario, solves them
with :class:`~gridresponder.grid.PowerFlow`, and serves the solved values through one DNP3
outstation per device (plus one bus-measurement outstation per substation; see
:mod:`gridresponder.env.devices`). A command an outstation receives (CROB → capacitor on/off,
g41v3 → OLTC tap position or battery set-point) changes the setpoints, the grid is re-solved and
every outstation database refreshed, so the next poll reads the new operating point. The same
object works behind the live TCP server (:class:`~gridresponder.cyber.live.OutstationServer`
over :attr:`GridSimulator.outstations`) and in process (:meth:`GridSimulator.bind` hooks a
simulated :class:`~gridresponder.cyber.sim_channel.Dnp3Channel`; :meth:`GridSimulator.truth`
feeds its polls).

Point values (names carry units): bus ``vm_pu``, ``va_deg``; capacitor ``status`` (0/1) and
``q_mvar`` (reactive power injected, ``q_rated · vm²`` when on); OLTC ``tap_pos`` and the
``p_mw`` / ``q_mvar`` entering its HV end; battery ``p_mw`` / ``q_mvar`` (generator convention,
> 0 discharges / injects) and ``soc`` (fraction of capacity).
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass

import numpy as np

from gridresponder.cases import Case, load_case
from gridresponder.cases.profiles import day_profile, typical_winter_weekday
from gridresponder.cases.scada import bus_device, dnp3_devices
from gridresponder.cases.scenarios import get_scenario, resolve
from gridresponder.cyber.dnp3.objects import CommandStatus
from gridresponder.cyber.outstation import Outstation
from gridresponder.cyber.points import PointMap, build_point_map
from gridresponder.cyber.sim_channel import Dnp3Channel
from gridresponder.errors import InputError
from gridresponder.grid import PowerFlow, PowerFlowResult, Setpoints
from gridresponder.grid.operating import DayConditions
from gridresponder.plant.battery import BatteryLimits, next_soc

log = logging.getLogger(__name__)


@dataclass(frozen=True, slots=True)
class AppliedCommand:
    """One command the simulator applied (or refused).

    Attributes:
        device: device name.
        point: the command point (``status``, ``tap_pos``, ``setpoint_mw``).
        value: the value asked for.
        status: the DNP3 command status returned (0 = SUCCESS).
        converged: whether the re-solve after it converged (False when refused).
    """

    device: str
    point: str
    value: float
    status: int
    converged: bool


class GridSimulator:
    """A case's grid at one hour, served through its DNP3 outstations.

    Args:
        case: a :class:`~gridresponder.cases.Case` or a case name (``"wscc9"``, ...).
        scenario: scenario name (``normal``, ``dos-battery1``, ...): its outages and load
            changes shape the hour's conditions (its cyber events are the network's business).
        day: day of the year, 0–363 (default: a typical winter weekday).
        hour: hour of the day, 0–23.
        buses: serve the bus-measurement outstations too.

    Raises:
        InputError: unknown case or scenario, or an hour outside 0–23.
    """

    def __init__(
        self,
        case: Case | str,
        *,
        scenario: str = "normal",
        day: int | None = None,
        hour: int = 12,
        buses: bool = True,
    ) -> None:
        self.case = load_case(case) if isinstance(case, str) else case
        c = self.case
        self.scenario = scenario
        self.day = typical_winter_weekday() if day is None else int(day)
        if not 0 <= self.day <= 363:
            raise InputError(f"day {self.day} outside 0–363")
        resolved = resolve(get_scenario(c.name, scenario), c)
        profile = day_profile(c.spec.profile, self.day, len(c.net.load))
        self._conditions = DayConditions(c, profile, resolved)
        self.devices = dnp3_devices(c, buses=buses)
        self.point_map: PointMap = build_point_map(self.devices)
        self.outstations: list[Outstation] = [
            Outstation(m, on_command=self.command) for m in self.point_map.outstations
        ]
        self._station_of = {d.name: o for o in self.outstations for d in o.map.devices}
        self._cap = {x.name: k for k, x in enumerate(c.capacitors)}
        self._oltc = {x.name: k for k, x in enumerate(c.oltcs)}
        self._bat = {x.name: k for k, x in enumerate(c.batteries)}
        self._bus_pos = {int(b): k for k, b in enumerate(c.bus_numbers)}
        self._buses = sorted(
            {int(d[0].removeprefix("Bus ")) for d in self.devices if d[1] == "bus"}
        )
        self.soc = np.array([b.soc_init for b in c.batteries], dtype=float)
        self.flow = PowerFlow(c)
        self.setpoints = Setpoints.neutral(c)
        self.history: list[AppliedCommand] = []
        self.result: PowerFlowResult
        self.hour = -1
        self.set_hour(hour)

    # ---- state ------------------------------------------------------------------------------

    def set_hour(self, hour: int) -> PowerFlowResult:
        """Move to ``hour`` (its loads, dispatch and outages; device setpoints kept) and solve.

        Raises:
            InputError: an hour outside 0–23.
        """
        if not 0 <= hour <= 23:
            raise InputError(f"hour {hour} outside 0–23")
        hc = self._conditions[hour]
        self.hour = hour
        self.setpoints = hc.apply(self.setpoints)
        return self.solve()

    def solve(self) -> PowerFlowResult:
        """Solve the current setpoints and refresh every outstation database."""
        self.result = self.flow.solve(self.setpoints)
        if not self.result.converged:
            log.warning(
                "gridsim %s hour %d: power flow did not converge", self.case.name, self.hour
            )
        truth = self.truth()
        for o in self.outstations:
            for d in o.map.devices:
                o.update_device(d.name, truth[d.name])
        return self.result

    def advance(self, dt_h: float) -> None:
        """Integrate battery state of charge over ``dt_h`` hours at the current set-points.

        The plant's battery model (:func:`~gridresponder.plant.battery.next_soc`). Outstations
        are refreshed.
        """
        for k, b in enumerate(self.case.batteries):
            p = float(self.setpoints.battery_p_mw[k])
            self.soc[k] = next_soc(BatteryLimits.of(b), float(self.soc[k]), p, dt_h)
        self.solve()

    def truth(self) -> dict[str, dict[str, float]]:
        """What every outstation measures now: device → point → value."""
        c, r, sp = self.case, self.result, self.setpoints
        ok = r.converged
        nan = math.nan
        vm = r.vm_pu if ok else np.full(c.n_bus, nan)
        va = r.va_degree
        out: dict[str, dict[str, float]] = {}
        for k, cap in enumerate(c.capacitors):
            on = bool(sp.cap_on[k])
            v = float(vm[self._bus_pos[cap.bus]])
            out[cap.name] = {"status": float(on), "q_mvar": cap.q_mvar * v * v if on else 0.0}
        p_from, q_from = (r.p_from_mw, r.q_from_mvar) if ok else (None, None)
        for k, t in enumerate(c.oltcs):
            pos = self._branch_pos(r, t.trafo_index)
            p = float(p_from[pos]) if p_from is not None and pos is not None else nan
            q = float(q_from[pos]) if q_from is not None and pos is not None else nan
            out[t.name] = {"tap_pos": float(sp.tap_pos[k]), "p_mw": p, "q_mvar": q}
        for k, b in enumerate(c.batteries):
            out[b.name] = {
                "p_mw": float(sp.battery_p_mw[k]),
                "q_mvar": float(sp.battery_q_mvar[k]),
                "soc": float(self.soc[k]),
            }
        for bus in self._buses:
            i = self._bus_pos[bus]
            out[bus_device(bus)] = {"vm_pu": float(vm[i]), "va_deg": float(va[i])}
        return out

    def bus_vm_pu(self, bus: int) -> float:
        """Solved voltage magnitude of ``bus`` (NaN when diverged)."""
        return float(self.result.vm_pu[self._bus_pos[bus]]) if self.result.converged else math.nan

    @staticmethod
    def _branch_pos(r: PowerFlowResult, trafo_index: int) -> int | None:
        br = r.branches
        for pos, (kind, idx) in enumerate(zip(br.kind, br.index.tolist(), strict=True)):
            if kind == "trafo" and idx == trafo_index:
                return pos
        return None

    # ---- commands ---------------------------------------------------------------------------

    def command(self, device: str, point: str, value: float) -> CommandStatus:
        """Apply one DNP3 command as a setpoint change and re-solve (the outstations' handler).

        Capacitor ``status`` ≥ 0.5 switches it in; OLTC ``tap_pos`` must be an integer within
        [tap_min, tap_max]; battery ``setpoint_mw`` within ±p_max_mw. Anything else is refused.

        Returns:
            SUCCESS, OUT_OF_RANGE (bad value) or NOT_SUPPORTED (no such command point).
        """
        sp = self.setpoints
        status = CommandStatus.SUCCESS
        if device in self._cap and point == "status":
            on = sp.cap_on.copy()
            on[self._cap[device]] = value >= 0.5
            new = sp.with_(cap_on=on)
        elif device in self._oltc and point == "tap_pos":
            t = self.case.oltcs[self._oltc[device]]
            tap = round(value) if math.isfinite(value) else None
            if tap is None or abs(value - tap) > 1e-6 or not t.tap_min <= tap <= t.tap_max:
                status = CommandStatus.OUT_OF_RANGE
            taps = sp.tap_pos.copy()
            taps[self._oltc[device]] = tap if tap is not None else 0
            new = sp.with_(tap_pos=taps)
        elif device in self._bat and point == "setpoint_mw":
            b = self.case.batteries[self._bat[device]]
            if not (math.isfinite(value) and abs(value) <= b.p_max_mw + 1e-9):
                status = CommandStatus.OUT_OF_RANGE
            p = sp.battery_p_mw.copy()
            p[self._bat[device]] = value if status == CommandStatus.SUCCESS else 0.0
            new = sp.with_(battery_p_mw=p)
        else:
            status = CommandStatus.NOT_SUPPORTED
            new = sp
        converged = False
        if status == CommandStatus.SUCCESS:
            self.setpoints = new
            converged = self.solve().converged
        log.info("gridsim: %s.%s = %g -> %s", device, point, value, status.name)
        self.history.append(AppliedCommand(device, point, float(value), int(status), converged))
        return status

    # ---- in-process use ---------------------------------------------------------------------

    def bind(self, channel: Dnp3Channel) -> None:
        """Make a simulated channel's outstations apply their commands to this grid.

        The channel must have been built from this simulator's :attr:`devices`; call again
        after ``channel.reset`` (which builds fresh outstations).

        Raises:
            InputError: the channel serves another device list.
        """
        names = {d.name for d in channel.point_map.devices}
        if names != {d[0] for d in self.devices}:
            raise InputError("Dnp3Channel was not built from this GridSimulator's devices")
        for om in channel.point_map.outstations:
            channel.outstation(om.name).on_command = self.command

    def outstation_of(self, device: str) -> Outstation:
        """The live outstation serving ``device`` (InputError when unknown)."""
        o = self._station_of.get(device)
        if o is None:
            raise InputError(f"no device {device!r} in {self.case.name}")
        return o
