"""IDS alerts and the rules that raise them (:mod:`gridresponder.cyber.ids` applies them).

:data:`RULES` lists every rule an alert of this package can carry (the IDS's, and the live
channel's own "outstation not answering"), so a feature table can give each its column.
"""

from __future__ import annotations

from dataclasses import dataclass
from datetime import UTC, datetime, timedelta

_EPOCH = datetime(2024, 1, 1, tzinfo=UTC)


@dataclass(frozen=True, slots=True)
class Alert:
    """One IDS alert.

    Attributes:
        timestamp_s: time of the triggering packet, s (simulated: since the episode start).
        gid: generator id (1 = text rules, 145 = DNP3 inspector).
        sid: signature id.
        rev: rule revision.
        msg: the rule message.
        priority: 1 (high) … 4 (low).
        src: ``ip:port`` of the sender.
        dst: ``ip:port`` of the receiver.
        proto: protocol shown in braces.
        classification: Snort classtype text (may be empty).
    """

    timestamp_s: float
    gid: int
    sid: int
    rev: int
    msg: str
    priority: int
    src: str
    dst: str
    proto: str = "TCP"
    classification: str = ""

    @property
    def gsr(self) -> str:
        """``gid:sid:rev``."""
        return f"{self.gid}:{self.sid}:{self.rev}"

    def to_fast_alert(self, epoch: datetime = _EPOCH) -> str:
        """Snort fast-alert line: ``MM/DD-hh:mm:ss.uuuuuu [**] [g:s:r] msg [**] ...``.

        Args:
            epoch: wall-clock time of ``timestamp_s == 0`` (simulated runs start 2024-01-01).
        """
        ts = (epoch + timedelta(seconds=self.timestamp_s)).strftime("%m/%d-%H:%M:%S.%f")
        cls = f" [Classification: {self.classification}]" if self.classification else ""
        return (
            f"{ts}  [**] [{self.gsr}] {self.msg} [**]{cls} [Priority: {self.priority}] "
            f"{{{self.proto}}} {self.src} -> {self.dst}"
        )


@dataclass(frozen=True, slots=True)
class IdsRule:
    """One rule: its ids, revision, message (without per-alert details) and priority."""

    gid: int
    sid: int
    rev: int
    msg: str
    priority: int

    @property
    def gsr(self) -> str:
        """``gid:sid:rev``."""
        return f"{self.gid}:{self.sid}:{self.rev}"


#: Every rule, in gid/sid order.
RULES: tuple[IdsRule, ...] = (
    IdsRule(1, 1111201, 1, "SCADA_IDS: DNP3 - Disable Unsolicited Responses", 2),
    IdsRule(1, 1111203, 1, "SCADA_IDS: DNP3 - Unsolicited Response Storm", 2),
    IdsRule(1, 5000001, 1, "TCP SYN flood attack detected", 2),
    IdsRule(1, 5000010, 1, "SCADA_IDS: DNP3 - Operate from non-master", 1),
    IdsRule(1, 5000011, 1, "SCADA_IDS: DNP3 - Cold Restart", 2),
    IdsRule(1, 5000012, 1, "SCADA_IDS: DNP3 - Warm Restart", 2),
    IdsRule(1, 5000100, 1, "DNP3 outstation not answering", 2),
    IdsRule(122, 1, 1, "(portscan) TCP Portscan", 2),
    IdsRule(145, 1, 1, "(dnp3) DNP3 Link-Layer Frame contains bad CRC", 3),
    IdsRule(145, 2, 1, "(dnp3) DNP3 Link-Layer Frame was dropped", 3),
    IdsRule(145, 3, 1, "(dnp3) DNP3 Transport-Layer Segment was dropped during reassembly", 3),
    IdsRule(145, 5, 1, "(dnp3) DNP3 Reserved address was used", 3),
    IdsRule(145, 6, 1, "(dnp3) Reserved DNP3 function code in use", 3),
)
