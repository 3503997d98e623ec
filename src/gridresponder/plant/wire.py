"""The simulated SCADA network as the control centre's master sees it, and the command tap.

:class:`CommandTap` is plant-side bookkeeping: the plant's outstation handlers report every
command they decoded to it, and the wires (simulated or live) tell it what left the master, so
the plant's log holds one :class:`~gridresponder.plant.records.CommandRecord` per command with
``reached`` (an outstation decoded it) and ``applied``.

:class:`SimMasterWire` is the :class:`~gridresponder.cyber.sim_channel.MasterWire` over a
served-mode :class:`~gridresponder.cyber.sim_channel.Dnp3Channel`: it exposes ``send``,
``poll``, ``drain_alerts``, ``traffic`` and ``records`` only, and no attribute leading to the
plant.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass

from gridresponder.cases.scada import ScadaSpec
from gridresponder.cyber.channel import CommandOutcome, Telemetry
from gridresponder.cyber.ids import Alert
from gridresponder.cyber.master import TransactionRecord
from gridresponder.cyber.points import COMMAND_POINT
from gridresponder.cyber.sim_channel import Dnp3Channel, InjectionOutcome
from gridresponder.cyber.traffic import TrafficSummary
from gridresponder.plant.records import CommandRecord, CommandSource


@dataclass(frozen=True, slots=True)
class Decoded:
    """One command an outstation decoded and handed to the plant.

    Attributes:
        outstation: the outstation.
        device: the device.
        point: the command point.
        value: the decoded value.
        status: the status the plant returned (0 SUCCESS).
    """

    outstation: str
    device: str
    point: str
    value: float
    status: int


class CommandTap:
    """Pairs the commands that left a master or the attacker with what outstations decoded.

    Args:
        scada: the SCADA spec (device → outstation and kind).
        commands: the list the records are appended to (the plant log's).
        clock_s: the plant's current time, s.
    """

    def __init__(
        self, scada: ScadaSpec, commands: list[CommandRecord], clock_s: Callable[[], float]
    ) -> None:
        self._rows = {r.device: r for r in scada.rows}
        self._commands = commands
        self._clock_s = clock_s
        self._decoded: list[Decoded] = []

    def decoded(self, entry: Decoded) -> None:
        """An outstation decoded a command (called by the plant's handler)."""
        self._decoded.append(entry)

    def start(self) -> None:
        """A batch of frames is about to go out: forget earlier decodes."""
        self._decoded.clear()

    def _record(self, source: CommandSource, device: str, value: float, t_s: float) -> None:
        row = self._rows[device]
        point = COMMAND_POINT[row.kind][1] if row.kind in COMMAND_POINT else ""
        hit = [d for d in self._decoded if d.device == device]
        status = hit[-1].status if hit else -1
        self._commands.append(
            CommandRecord(
                int(t_s // 3600.0),
                t_s,
                source,
                row.outstation,
                device,
                point,
                float(value),
                bool(hit),
                status == 0,
                status,
            )
        )

    def master_sent(self, commands: Mapping[str, float]) -> None:
        """Log the master's batch (after the transactions): reached / applied per device."""
        t_s = self._clock_s()
        for device, value in commands.items():
            self._record("master", device, value, t_s)
        self._decoded.clear()

    def attacker_sent(self, outcomes: tuple[InjectionOutcome, ...]) -> None:
        """Log the attacker's frames (after delivering them)."""
        for oc in outcomes:
            inj = oc.injection
            self._record("attacker", inj.device, inj.value, inj.at_s)
        self._decoded.clear()


class SimMasterWire:
    """The control centre's master on the simulated SCADA network (a ``MasterWire``).

    Built by :meth:`gridresponder.plant.Plant.wire`; the plant moves the network clock.
    """

    __slots__ = ("__channel", "__tap")

    def __init__(self, channel: Dnp3Channel, tap: CommandTap) -> None:
        self.__channel = channel
        self.__tap = tap

    def send(self, commands: Mapping[str, float]) -> dict[str, CommandOutcome]:
        """DIRECT_OPERATE per outstation (device → value); outcome per device.

        Raises:
            InputError: an unknown device or one that takes no command.
        """
        self.__tap.start()
        out = self.__channel.send(commands)
        self.__tap.master_sent(commands)
        return out

    def poll(self) -> dict[str, Telemetry]:
        """Class-0 READ of every outstation at the plant's current time (values as received)."""
        return self.__channel.read()

    def drain_alerts(self) -> list[Alert]:
        """IDS alerts raised on the network tap since the previous call."""
        return self.__channel.drain_alerts()

    def traffic(self) -> TrafficSummary:
        """The network tap's counts since the previous call (``span_s``: plant seconds).

        Everything that crossed the control centre's side of the simulated network: the
        master's frames and the answers, and the attacker's, the workstation's, the floods'
        and the scans' traffic (the plant sends the attacker's and the workstation's frames
        of an hour when it begins the hour, so they are in the first call after that).
        """
        return self.__channel.drain_traffic()

    @property
    def records(self) -> list[TransactionRecord]:
        """The master's transaction log, oldest first (last 10 000)."""
        return self.__channel.records
