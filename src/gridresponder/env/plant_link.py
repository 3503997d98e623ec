"""The env's link to the plant: ``VoltVarEnv(comms="plant")`` trains on the one true system.

:class:`PlantLink` builds one :class:`~gridresponder.plant.Plant` per episode and talks to it
as the control centre does, through its master wire
(:class:`~gridresponder.plant.SimMasterWire`): ``send`` DIRECT_OPERATEs the devices, ``poll``
reads every outstation back. What the control centre then holds is a :class:`PlantView`, in the
env's device order:

* bus voltages from the bus/substation RTUs of :class:`~gridresponder.cases.scada.ScadaSpec`
  (noisy, deadbanded, falsified by a measurement injection, stale after a timed-out READ); a
  bus no RTU measures, or one never heard from, reads its nominal 1.0 p.u.; when an RTU that
  answered reports no valid voltage (a collapsed grid reports NaN) the whole vector is
  ``None`` (the observation then reads 0.8 p.u. everywhere, as for a diverged solve);
* device states as reported (capacitor ``status``, OLTC ``tap_pos``, battery ``soc`` and
  ``p_mw``; a value never received reads the device's nominal state: off, tap 0, initial SoC);
* the comms blocks from the poll: reachable (the device's last READ got an answer), RTT and
  telemetry age;
* the branches whose breakers the RTUs report open (``closed`` < 0.5 in the last value
  received, as the engine's reading takes them; a branch never heard from reads closed).

The link also tells the env what changed the devices (:meth:`PlantLink.applied`: the commands,
the master's or the attacker's, that the plant's log records as applied) so the env can mirror
the true setpoints between hours; the truth of each hour is :meth:`PlantLink.end_hour`'s
:class:`~gridresponder.plant.HourTruth`.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from gridresponder.cases import Case
from gridresponder.cases.calendar import HOURS
from gridresponder.cases.profiles import LoadPerturbation
from gridresponder.cases.scada import ScadaSpec
from gridresponder.cases.scenarios import Scenario
from gridresponder.cyber.channel import Telemetry
from gridresponder.cyber.ids import Alert
from gridresponder.cyber.sim_channel import Dnp3ChannelConfig
from gridresponder.errors import InputError
from gridresponder.grid import PowerFlow
from gridresponder.plant import HourTruth, MeasurementNoise, Plant, SimMasterWire

#: Bus voltage read when no value was ever received (or no RTU measures the bus), p.u.
NOMINAL_VM_PU = 1.0


@dataclass(frozen=True, slots=True)
class PlantView:
    """What the control centre holds after one poll of the plant (env device order).

    Attributes:
        vm_pu: (n_bus,) bus voltages as the RTUs report them, p.u. (nominal 1.0 where never
            heard or unmeasured), or None when an RTU that answered reports no valid voltage.
        cap_on: (n_cap,) capacitor status as reported, 0/1.
        tap_pos: (n_oltc,) tap positions as reported.
        soc: (n_bat,) states of charge as reported, fractions.
        battery_p_mw: (n_bat,) battery power as reported, MW (+ discharge).
        reachable: (n_dev,) 1.0 where the device's last READ got an answer, else 0.0.
        rtt_ms: (n_dev,) RTT of the device's outstation's last READ, ms (the timeout if none).
        age_s: (n_dev,) age of the device's values, s (0 when this READ refreshed them).
        timed_out: devices whose last READ timed out (what the control centre finds unreachable).
        alerts: IDS alerts raised on the network since the previous poll.
        open_branches: ``(element, pandapower index)`` of the branches whose breakers the RTUs
            report open.
    """

    vm_pu: npt.NDArray[np.float64] | None
    cap_on: list[int]
    tap_pos: list[int]
    soc: list[float]
    battery_p_mw: list[float]
    reachable: list[float]
    rtt_ms: list[float]
    age_s: list[float]
    timed_out: frozenset[str]
    alerts: tuple[Alert, ...]
    open_branches: frozenset[tuple[str, int]]


def _value(t: Telemetry | None, point: str, nominal: float) -> float:
    if t is None:
        return nominal
    v = float(t.values.get(point, math.nan))
    return v if math.isfinite(v) else nominal


class PlantLink:
    """One plant per episode, reached only through its master wire (see module docstring).

    Args:
        case: the case.
        noise: the outstations' measurement noise (default :class:`MeasurementNoise`: σ 0.002
            p.u. on bus voltages).
        channel: the simulated network's settings (default ``Dnp3ChannelConfig()``).
    """

    def __init__(
        self,
        case: Case,
        noise: MeasurementNoise | None = None,
        channel: Dnp3ChannelConfig | None = None,
    ) -> None:
        self.case = case
        self.devices: tuple[str, ...] = case.devices.names
        self.noise = noise or MeasurementNoise()
        self.channel = channel
        pos = {int(b): k for k, b in enumerate(case.bus_numbers)}
        spec = ScadaSpec.of(case)
        self._bus_rows = tuple((r.device, pos[int(r.element[1])]) for r in spec.of_kind("bus"))
        self._branch_rows = tuple((r.device, (str(r.element[0]), int(r.element[1])))
                                  for r in spec.of_kind("branch"))  # fmt: skip
        self._caps = tuple(x.name for x in case.capacitors)
        self._oltcs = tuple(x.name for x in case.oltcs)
        self._bats = tuple(x.name for x in case.batteries)
        self._soc0 = [float(b.soc_init) for b in case.batteries]
        self._flow = PowerFlow(case)  # never solved: each episode's plant gets a copy
        self._plant: Plant | None = None
        self._wire: SimMasterWire | None = None
        self._heard: set[str] = set()
        self._n_logged = 0

    @property
    def plant(self) -> Plant:
        """The current episode's plant.

        Raises:
            InputError: no episode started.
        """
        if self._plant is None:
            raise InputError("the plant link has no plant yet: call start() (env.reset())")
        return self._plant

    def _wire_now(self) -> SimMasterWire:
        if self._wire is None:
            raise InputError("the plant link has no plant yet: call start() (env.reset())")
        return self._wire

    def start(
        self,
        scenario: Scenario,
        day: int,
        seed: int,
        load_perturbation: LoadPerturbation | None = None,
    ) -> PlantView:
        """Build the episode's plant (its day drawn with ``load_perturbation``), begin hour 0, poll.

        Raises:
            InputError: a day outside 0–363 or a scenario that does not fit the case.
        """
        self._plant = Plant(
            self.case,
            scenario,
            day=day,
            seed=seed,
            noise=self.noise,
            channel=self.channel,
            flow=self._flow.clone(),
            load_perturbation=load_perturbation,
        )
        self._wire = self._plant.wire()
        self._heard = set()
        self._n_logged = 0
        self._plant.begin_hour(0)
        return self.poll()

    def send(self, settings: Mapping[str, float]) -> list[bool]:
        """DIRECT_OPERATE every device in ``settings``; delivered per device (env order)."""
        out = self._wire_now().send(settings)
        return [out[d].delivered if d in out else False for d in self.devices]

    def end_hour(self) -> HourTruth:
        """Finish the plant's hour (batteries integrated): its truth."""
        return self.plant.end_hour()

    def begin_hour(self, hour: int) -> None:
        """Move the plant to ``hour`` (its conditions and the attacker's frames)."""
        if hour < HOURS:
            self.plant.begin_hour(hour)

    def applied(self) -> list[tuple[str, float]]:
        """``(device, value)`` of the env's devices' commands applied since the last call.

        From the plant's log (the master's and the attacker's frames that an outstation
        decoded and the device accepted), in send order.
        """
        cmds = self.plant.log.commands
        new = cmds[self._n_logged :]
        self._n_logged = len(cmds)
        names = self.devices
        return [(c.device, c.value) for c in new if c.applied and c.device in names]

    def poll(self) -> PlantView:
        """Class-0 READ of every outstation now: the control centre's view (module docstring)."""
        wire = self._wire_now()
        tel = wire.poll()
        alerts = tuple(wire.drain_alerts())
        heard = self._heard
        vm = np.full(self.case.n_bus, NOMINAL_VM_PU)
        collapsed = False
        for device, k in self._bus_rows:
            t = tel.get(device)
            if t is None:
                continue
            if not t.timed_out:
                heard.add(device)
            v = float(t.values.get("vm_pu", math.nan))
            if math.isfinite(v):
                vm[k] = v
            elif device in heard:
                collapsed = True
        reachable: list[float] = []
        rtt: list[float] = []
        age: list[float] = []
        down: list[str] = []
        for d in self.devices:
            t = tel.get(d)
            if t is None or t.timed_out:
                reachable.append(0.0)
                down.append(d)
            else:
                reachable.append(1.0)
            rtt.append(float(t.rtt_ms) if t is not None else math.inf)
            age.append(float(t.age_s) if t is not None else math.inf)
        return PlantView(
            None if collapsed else vm,
            [int(round(_value(tel.get(n), "status", 0.0))) for n in self._caps],
            [int(round(_value(tel.get(n), "tap_pos", 0.0))) for n in self._oltcs],
            [_value(tel.get(n), "soc", s0) for n, s0 in zip(self._bats, self._soc0, strict=True)],
            [_value(tel.get(n), "p_mw", 0.0) for n in self._bats],
            reachable,
            rtt,
            age,
            frozenset(down),
            alerts,
            frozenset(b for d, b in self._branch_rows if _value(tel.get(d), "closed", 1.0) < 0.5),
        )
