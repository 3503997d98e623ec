"""Attacks as data the scenario can schedule (simulated network; live flood in ``live``).

* :class:`DosAttack` floods the link into an outstation (or any directed link) between
  ``start_s`` and ``end_s``: queueing delay and drops per :class:`~.netsim.Flood` (calibrated
  to the Igbe DoS RTTs, or saturating) and a SYN rate the IDS counts.
* :class:`CommandInjection` makes the attacker node send a DIRECT_OPERATE from a non-master
  address; the outstation executes it and the IDS sees it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from gridresponder.cyber.netsim import SEVERE_FLOOD, Flood
from gridresponder.errors import InputError

ATTACKER_ADDRESS = 66


@dataclass(frozen=True, slots=True)
class DosAttack:
    """Denial of service on an outstation or a link.

    Attributes:
        outstation: outstation name whose access link is flooded (or None with ``link``).
        link: a directed link ``(from_node, to_node)`` to flood instead.
        start_s: simulated start time, s.
        end_s: simulated end time, s (inf: until cleared).
        flood: delay/drop model of the flooded queue.
        syn_rate_pps: SYN packets per second the flood sends (what the IDS counts).
    """

    outstation: str | None = None
    link: tuple[str, str] | None = None
    start_s: float = 0.0
    end_s: float = math.inf
    flood: Flood = field(default_factory=lambda: SEVERE_FLOOD)
    syn_rate_pps: float = 2000.0

    def __post_init__(self) -> None:
        if (self.outstation is None) == (self.link is None):
            raise InputError("DosAttack needs exactly one of outstation= or link=")
        if self.end_s < self.start_s:
            raise InputError(f"DosAttack ends ({self.end_s}) before it starts ({self.start_s})")

    def active(self, t_s: float) -> bool:
        """True while the attack runs at simulated time ``t_s``."""
        return self.start_s <= t_s < self.end_s


@dataclass(frozen=True, slots=True)
class CommandInjection:
    """An injected DIRECT_OPERATE from the attacker node.

    Attributes:
        device: device to command (its outstation is the target).
        value: the command value (breaker/capacitor: 0 = trip/open, 1 = close).
        at_s: simulated time of the injection, s.
        source_address: the attacker's DNP3 link address (not the master's).
    """

    device: str
    value: float
    at_s: float = 0.0
    source_address: int = ATTACKER_ADDRESS
