"""Parts of :mod:`gridresponder.cyber.sim_channel`: its settings and per-outstation state."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

from gridresponder.cyber.ids import IdsConfig
from gridresponder.cyber.master import MasterConfig, MasterSession
from gridresponder.cyber.netsim import LAN_LINK, SEVERE_FLOOD, WAN_LINK, Flood, LinkParams
from gridresponder.cyber.outstation import Outstation
from gridresponder.cyber.points import OutstationMap


@dataclass(frozen=True, slots=True)
class Dnp3ChannelConfig:
    """Settings of the simulated DNP3 channel.

    Attributes:
        master: master parameters (timeout, retries).
        wan: substation access (WAN) link parameters.
        lan: LAN hop parameters.
        dos_flood: flood model used by ``set_attacked`` (default: saturating).
        outstation_processing_s: request handling time in an RTU, s.
        ids: IDS parameters.
        startup: run the opendnp3 start-up sequence (integrity poll, clear restart) on reset.
    """

    master: MasterConfig = field(default_factory=MasterConfig)
    wan: LinkParams = WAN_LINK
    lan: LinkParams = LAN_LINK
    dos_flood: Flood = SEVERE_FLOOD
    outstation_processing_s: float = 0.001
    ids: IdsConfig = field(default_factory=IdsConfig)
    startup: bool = True


@dataclass(slots=True)
class _Station:
    map: OutstationMap
    outstation: Outstation
    session: MasterSession
    rtu: str
    ip: str
    names: tuple[str, ...] = ()
    up: Any = None  # network paths master → RTU and back
    down: Any = None
    last: dict[str, dict[str, float]] = field(default_factory=dict)
    age_s: float = math.inf


def _point_names(omap: OutstationMap, device: str) -> list[str]:
    return [p.point for p in (*omap.ai, *omap.bi) if p.device == device]
