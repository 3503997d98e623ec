"""Glue between the env and a :class:`~gridresponder.cyber.channel.CommChannel`.

Every step the env sends one setpoint per device through the channel (a command that is not
delivered leaves the device holding its last setpoint) and reads every device's telemetry back
through it (value, age, RTT). :class:`CommsLink` keeps the per-device cyber state the
observation shows (reachable, RTT, telemetry age) as plain lists.

With an exact :class:`~gridresponder.cyber.channel.IdealChannel` the link takes a fast path
with the same semantics (every command delivered, telemetry fresh, RTT constant) without
building a ``CommandOutcome`` / ``Telemetry`` per device per step. Over a
:class:`~gridresponder.cyber.sim_channel.Dnp3Channel` on its fast path (``comms="dnp3-fast"``)
it uses the channel's per-device-list calls (``send_values`` / ``poll_values``): the same
frames and outcomes as ``"dnp3"``, without the per-device records.

``VoltVarEnv(comms="plant")`` uses no channel and no :class:`CommsLink`: see
:mod:`gridresponder.env.plant_link`.

Device telemetry points: capacitors ``status``; OLTCs ``tap_pos``; batteries ``soc`` and
``p_mw``. Bus voltages are not device telemetry: the env reads them from the state estimator
(assumed on a separate, unattacked network).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence

import numpy as np

from gridresponder.cases import Case
from gridresponder.cases.scada import dnp3_devices
from gridresponder.cyber.channel import CommChannel, DosChannel, IdealChannel
from gridresponder.cyber.sim_channel import Dnp3Channel, Dnp3ChannelConfig
from gridresponder.errors import InputError

COMMS_NAMES = ("ideal", "dos", "dnp3", "dnp3-fast")
#: ``VoltVarEnv(comms=...)`` for the plant mode: no channel, the env drives a
#: :class:`~gridresponder.plant.Plant` (:mod:`gridresponder.env.plant_link`).
PLANT_COMMS = "plant"


def make_channel(comms: str | CommChannel, case: Case) -> CommChannel:
    """The channel named by ``comms`` (or ``comms`` itself when it is a channel).

    ``"dnp3"`` is a :class:`~gridresponder.cyber.sim_channel.Dnp3Channel` (network seed 0)
    over the case's controllable devices, one outstation each, as the SCADA spec names them
    (:func:`gridresponder.cases.scada.dnp3_devices` with ``buses=False``: the env reads bus
    voltages from its state estimator, not over this channel). ``"dnp3-fast"`` is the same
    channel on its training fast path (``Dnp3ChannelConfig(fast=True)``): the same frames on
    the simulated wire and the same outcomes, several times cheaper per step.

    Raises:
        InputError: an unknown name or something that is not a channel.
    """
    if not isinstance(comms, str):
        if not isinstance(comms, CommChannel):
            msg = f"comms must be one of {COMMS_NAMES} or a CommChannel, got {type(comms).__name__}"
            raise InputError(msg)
        return comms
    if comms == "ideal":
        return IdealChannel()
    if comms == "dos":
        return DosChannel()
    if comms == "dnp3":
        return _dnp3_channel(case)
    if comms == "dnp3-fast":
        return _dnp3_channel(case, fast=True)
    if comms == PLANT_COMMS:
        msg = "comms 'plant' is no channel: VoltVarEnv(comms='plant') drives the plant itself"
        raise InputError(msg)
    msg = f"unknown comms '{comms}' (known: {', '.join(COMMS_NAMES)})"
    raise InputError(msg)


def _dnp3_channel(case: Case, *, fast: bool = False) -> CommChannel:
    """The simulated DNP3 channel over the case's controllable devices (:func:`make_channel`)."""
    config = Dnp3ChannelConfig(fast=True) if fast else None
    return Dnp3Channel(list(dnp3_devices(case, buses=False)), config=config)


class CommsLink:
    """Per-device cyber state over a channel, for one env.

    Args:
        channel: the channel (owned by this link from now on).
        devices: device names in the env's order (capacitors, OLTCs, batteries).
    """

    def __init__(self, channel: CommChannel, devices: tuple[str, ...]) -> None:
        self.channel = channel
        self.devices = devices
        self.fast = type(channel) is IdealChannel
        fast_wire = isinstance(channel, Dnp3Channel) and channel.config.fast
        self._wire: Dnp3Channel | None = channel if fast_wire else None  # type: ignore[assignment]
        n = len(devices)
        self._all_delivered = [True] * n
        self._attacked: frozenset[str] = frozenset()
        self.reachable: list[float] = [1.0] * n
        self.rtt_ms: list[float] = [0.0] * n
        self.age_s: list[float] = [0.0] * n

    def reset(self, rng: np.random.Generator, attacked: frozenset[str]) -> None:
        """Start an episode with ``attacked`` devices under DoS from the first hour."""
        self.channel.reset(self.devices, rng)
        self._attacked = frozenset()
        n = len(self.devices)
        self.reachable = [1.0] * n
        rtt = float(getattr(self.channel, "rtt_ms", 0.0)) if self.fast else 0.0
        self.rtt_ms = [rtt] * n
        self.age_s = [0.0] * n
        self.set_attacked(attacked)

    def set_attacked(self, devices: frozenset[str]) -> None:
        """Declare this hour's DoS targets (the channel is told only when they change).

        Raises:
            InputError: a DoS on the ideal channel (construct the env with ``comms="dos"``).
        """
        if devices == self._attacked:
            return
        try:
            self.channel.set_attacked(devices)
        except ValueError as exc:
            msg = f"{exc}: the scenario attacks {sorted(devices)}; use comms='dos' or 'dnp3'"
            raise InputError(msg) from None
        self._attacked = devices

    def send(self, values: list[float]) -> list[bool]:
        """Send one setpoint per device; returns which were delivered (env order)."""
        if self.fast:
            return self._all_delivered
        if self._wire is not None:
            return self._wire.send_values(self.devices, values)
        out = self.channel.send(dict(zip(self.devices, values, strict=True)))
        return [out[d].delivered if d in out else False for d in self.devices]

    def poll(self, truth: list[dict[str, float]], dt_s: float) -> Sequence[Mapping[str, float]]:
        """Poll every device; returns the values the control centre now holds (env order).

        Updates :attr:`reachable`, :attr:`rtt_ms` and :attr:`age_s`. A value never received
        reads NaN (the env substitutes the device's nominal value).
        """
        if self.fast:
            return truth
        if self._wire is not None:
            held, timed_out, rtt_ms, age_s = self._wire.poll_values(self.devices, truth, dt_s)
            self.reachable[:] = [0.0 if t else 1.0 for t in timed_out]
            self.rtt_ms[:] = rtt_ms
            self.age_s[:] = age_s
            return held
        tel = self.channel.poll(dict(zip(self.devices, truth, strict=True)), dt_s)
        values: list[Mapping[str, float]] = []
        for k, d in enumerate(self.devices):
            t = tel.get(d)
            if t is None:
                values.append({p: math.nan for p in truth[k]})
                self.reachable[k], self.age_s[k] = 0.0, self.age_s[k] + dt_s
                continue
            values.append(t.values)
            self.reachable[k] = 0.0 if t.timed_out else 1.0
            self.rtt_ms[k] = float(t.rtt_ms)
            self.age_s[k] = float(t.age_s)
        return values
