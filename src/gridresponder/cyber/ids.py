"""A Snort-style IDS over the DNP3 traffic the simulated network or the live server sees.

Rules (gid:sid:rev; the list as data: :data:`~gridresponder.cyber.alerts.RULES`):

* 1:5000001:1 TCP SYN flood: ≥ 20 SYNs to one destination within 10 s (Igbe ``local.rules``;
  Snort threshold tracked by_dst; reported once per window and destination, Snort type *both*,
  so that a flood of thousands of packets gives one alert per window rather than thousands).
* 1:1111201:1 DNP3 DISABLE_UNSOLICITED (0x15) (Digital Bond Quickdraw, offset 12).
* 1:1111203:1 DNP3 unsolicited-response storm: ≥ 5 UNSOLICITED_RESPONSE per 10 s (Quickdraw).
* 1:5000010:1 DNP3 SELECT/OPERATE/DIRECT_OPERATE from an address that is not the master.
* 1:5000011:1 / 1:5000012:1 DNP3 cold / warm restart.
* 122:1:1 (portscan) TCP Portscan, Snort sfPortscan style: one source's TCP connection
  attempts (SYNs) touch >= ``IdsConfig.scan_count`` (25) distinct (destination ip, port)
  pairs within a ``scan_window_s`` (60 s) window. The tracker is per source with fixed
  windows (opened by the source's first attempt, closed ``scan_window_s`` later), one alert
  per window. 25 is above the pairs a SCADA master's own connections touch (one DNP3 port per
  outstation: 9 on WSCC-9, 21 on IEEE-24), and a SYN flood hits one pair, so neither is a scan.
* 145:1 bad link CRC, 145:2 link frame dropped, 145:3 transport segment dropped,
  145:5 reserved address, 145:6 reserved function code (Snort 3 dnp3 inspector GID 145).
"""

from __future__ import annotations

from collections import Counter, deque
from collections.abc import Iterable
from dataclasses import dataclass

from gridresponder.cyber.alerts import RULES, Alert, IdsRule
from gridresponder.cyber.dnp3.crc import strip_block_crcs
from gridresponder.cyber.dnp3.errors import BadCrc, Dnp3DecodeError, TransportError
from gridresponder.cyber.dnp3.link import (
    LinkFrame,
    LinkStreamParser,
    decode_frame_cached,
    frame_size,
)
from gridresponder.cyber.points import ENGINEERING_ADDRESS, MASTER_ADDRESS

__all__ = [
    "ENGINEERING_ADDRESS",
    "RULES",
    "Alert",
    "Ids",
    "IdsConfig",
    "IdsRule",
    "fast_alert_lines",
]

_KNOWN_APP_FC = frozenset({*range(0x00, 0x22), 0x81, 0x82, 0x83})
_PRIMARY_FC = frozenset({0, 2, 3, 4, 9})
_SECONDARY_FC = frozenset({0, 1, 11, 15})
_OPERATE_FC = frozenset({0x03, 0x04, 0x05, 0x06})


@dataclass(frozen=True, slots=True)
class IdsConfig:
    """IDS parameters.

    Attributes:
        masters: link addresses allowed to send operate-class functions (the SCADA master
            and the engineering workstation).
        syn_count: SYN threshold count (per destination and window).
        syn_window_s: SYN threshold window, s.
        unsol_count: unsolicited-response storm threshold.
        check_crc: verify data-block CRCs (Snort 3 ``check_crc``; header CRC always checked).
        scan_count: portscan threshold: distinct (destination ip, port) pairs per source.
        scan_window_s: portscan window, s.
    """

    masters: frozenset[int] = frozenset({MASTER_ADDRESS, ENGINEERING_ADDRESS})
    syn_count: int = 20
    syn_window_s: float = 10.0
    unsol_count: int = 5
    check_crc: bool = True
    scan_count: int = 25
    scan_window_s: float = 60.0


class Ids:
    """Rule engine; feed it frames (simulated taps) or stream octets (live server).

    Args:
        config: the rules' parameters.
        clean: the memo of frames that raise nothing and feed no stateful rule under
            ``config`` (a pure function of the octets): pass the set of an earlier IDS with the
            same config to keep it (the simulator's fast path does, across episodes).
        clean_max: frames the memo holds before it is cleared.
        clean_heads: with ``config.check_crc``, also pass a frame at once when its first 13
            octets (header, transport octet, application control and function code: all the
            per-frame rules read) are those of a frame found clean and all its CRCs check
            (the set is the memo of those heads; shared as ``clean``). None: off.
    """

    def __init__(
        self,
        config: IdsConfig | None = None,
        *,
        clean: set[bytes] | None = None,
        clean_max: int = 4096,
        clean_heads: set[bytes] | None = None,
    ) -> None:
        self.config = config or IdsConfig()
        self._alerts: list[Alert] = []
        self.counts: Counter[str] = Counter()
        self._syn: dict[str, deque[tuple[float, int]]] = {}
        self._syn_alerted: dict[str, float] = {}
        self._unsol: dict[str, deque[float]] = {}
        self._scan: dict[str, _ScanWindow] = {}
        self._parsers: dict[tuple[str, str], LinkStreamParser] = {}
        self._clean: set[bytes] = clean if clean is not None else set()
        self._clean_max = clean_max
        self._heads = clean_heads if self.config.check_crc else None

    def drain(self) -> list[Alert]:
        """Alerts raised since the previous call."""
        out, self._alerts = self._alerts, []
        return out

    def _raise(self, alert: Alert) -> None:
        self._alerts.append(alert)
        self.counts[alert.gsr] += 1
        if len(self._alerts) > 10_000:
            del self._alerts[:5_000]

    # ---- flood ------------------------------------------------------------------------------

    def observe_syn(self, t_s: float, src: str, dst: str, count: int = 1) -> None:
        """Count ``count`` TCP SYNs to ``dst`` at ``t_s`` (threshold by_dst, type both)."""
        cfg = self.config
        win = self._syn.setdefault(dst, deque())
        win.append((t_s, count))
        while win and win[0][0] <= t_s - cfg.syn_window_s:
            win.popleft()
        total = sum(c for _, c in win)
        last = self._syn_alerted.get(dst)
        if total >= cfg.syn_count and (last is None or t_s - last >= cfg.syn_window_s):
            self._syn_alerted[dst] = t_s
            self._raise(
                Alert(
                    t_s,
                    1,
                    5000001,
                    1,
                    "TCP SYN flood attack detected",
                    2,
                    src,
                    dst,
                    classification="Attempted Denial of Service",
                )
            )

    def observe_probes(self, t_s: float, src: str, targets: Iterable[str]) -> None:
        """TCP connection attempts from ``src`` to each ``ip:port`` of ``targets`` at ``t_s``.

        The portscan rule (122:1, see the module docstring). Once the window has alerted, the
        rest of ``targets`` is not read (nothing more to learn until the window closes), so a
        caller can hand over a long lazy sweep.
        """
        cfg = self.config
        win = self._scan.get(src)
        if win is None or t_s - win.start_s >= cfg.scan_window_s:
            win = self._scan[src] = _ScanWindow(t_s)
        if win.alerted:
            return
        seen = win.pairs
        for dst in targets:
            seen.add(dst)
            if len(seen) >= cfg.scan_count:
                win.alerted = True
                self._raise(
                    Alert(
                        t_s,
                        122,
                        1,
                        1,
                        "(portscan) TCP Portscan",
                        2,
                        src,
                        dst,
                        classification="Attempted Information Leak",
                    )
                )
                return

    # ---- DNP3 -------------------------------------------------------------------------------

    def inspect_frame(self, t_s: float, src: str, dst: str, frame: bytes) -> None:
        """Inspect one link frame (octets as on the wire) seen from ``src`` to ``dst``.

        The verdict of the per-frame rules depends only on the octets (and the config), so a
        frame that raised nothing before and feeds no stateful rule is passed at once.
        """
        clean = self._clean
        if frame in clean:
            return
        heads = self._heads
        if heads is not None and frame[:13] in heads and _crcs_check(frame):
            return
        n_alerts = len(self._alerts)
        try:
            if self.config.check_crc:
                lf = decode_frame_cached(frame)
            else:
                lf = LinkFrame(
                    frame[3], frame[4] | (frame[5] << 8), frame[6] | (frame[7] << 8), frame[11:]
                )
                if frame[:2] != b"\x05\x64":
                    raise Dnp3DecodeError("no 05 64")
        except Dnp3DecodeError as exc:
            self._decode_alert(t_s, src, dst, exc)
            return
        self.inspect_link(t_s, src, dst, lf)
        ud = lf.user_data
        stateful = len(ud) >= 3 and ud[2] == 0x82
        if len(self._alerts) == n_alerts and not stateful:
            if len(clean) >= self._clean_max:
                clean.clear()
            clean.add(bytes(frame))
            if heads is not None:
                if len(heads) >= self._clean_max:
                    heads.clear()
                heads.add(bytes(frame[:13]))

    def inspect_stream(self, t_s: float, src: str, dst: str, data: bytes) -> None:
        """Inspect stream octets of one TCP flow (reassembled per flow)."""
        key = (src, dst)
        parser = self._parsers.get(key)
        if parser is None:
            parser = self._parsers[key] = LinkStreamParser()
        for item in parser.feed(data):
            if isinstance(item, LinkFrame):
                self.inspect_link(t_s, src, dst, item)
            else:
                self._decode_alert(t_s, src, dst, item)

    def close_flow(self, src: str, dst: str) -> None:
        """Forget a closed flow's stream state."""
        self._parsers.pop((src, dst), None)

    def _decode_alert(self, t_s: float, src: str, dst: str, exc: Dnp3DecodeError) -> None:
        if isinstance(exc, BadCrc):
            self._raise(
                Alert(t_s, 145, 1, 1, "(dnp3) DNP3 Link-Layer Frame contains bad CRC", 3, src, dst)
            )
        elif isinstance(exc, TransportError):
            self._raise(
                Alert(
                    t_s,
                    145,
                    3,
                    1,
                    "(dnp3) DNP3 Transport-Layer Segment was dropped during reassembly",
                    3,
                    src,
                    dst,
                )
            )
        else:
            self._raise(
                Alert(t_s, 145, 2, 1, "(dnp3) DNP3 Link-Layer Frame was dropped", 3, src, dst)
            )

    def inspect_link(self, t_s: float, src: str, dst: str, lf: LinkFrame) -> None:
        """Rules on a decoded link frame and the application header it carries."""
        fn = lf.control & 0x0F
        prm = lf.control & 0x40
        if (prm and fn not in _PRIMARY_FC) or (not prm and fn not in _SECONDARY_FC):
            self._raise(
                Alert(t_s, 145, 6, 1, "(dnp3) Reserved DNP3 function code in use", 3, src, dst)
            )
            return
        if 0xFFF0 <= lf.destination <= 0xFFFB or 0xFFF0 <= lf.source <= 0xFFFB:
            self._raise(Alert(t_s, 145, 5, 1, "(dnp3) DNP3 Reserved address was used", 3, src, dst))
        ud = lf.user_data
        if not prm or fn not in (3, 4) or len(ud) < 3 or not ud[0] & 0x40:
            return
        fc = ud[2]
        if fc not in _KNOWN_APP_FC:
            self._raise(
                Alert(t_s, 145, 6, 1, "(dnp3) Reserved DNP3 function code in use", 3, src, dst)
            )
        elif fc in _OPERATE_FC and lf.source not in self.config.masters:
            self._raise(
                Alert(
                    t_s,
                    1,
                    5000010,
                    1,
                    f"SCADA_IDS: DNP3 - Operate (fc {fc:#04x}) from non-master {lf.source}",
                    1,
                    src,
                    dst,
                    classification="Attempted Administrator Privilege Gain",
                )
            )
        elif fc == 0x15:
            self._raise(
                Alert(
                    t_s,
                    1,
                    1111201,
                    1,
                    "SCADA_IDS: DNP3 - Disable Unsolicited Responses",
                    2,
                    src,
                    dst,
                )
            )
        elif fc == 0x0D:
            self._raise(Alert(t_s, 1, 5000011, 1, "SCADA_IDS: DNP3 - Cold Restart", 2, src, dst))
        elif fc == 0x0E:
            self._raise(Alert(t_s, 1, 5000012, 1, "SCADA_IDS: DNP3 - Warm Restart", 2, src, dst))
        elif fc == 0x82:
            win = self._unsol.setdefault(dst, deque())
            win.append(t_s)
            while win and win[0] <= t_s - 10.0:
                win.popleft()
            if len(win) == self.config.unsol_count:
                self._raise(
                    Alert(
                        t_s,
                        1,
                        1111203,
                        1,
                        "SCADA_IDS: DNP3 - Unsolicited Response Storm",
                        2,
                        src,
                        dst,
                    )
                )


class _ScanWindow:
    """One source's portscan window: its start, the pairs touched, whether it alerted."""

    __slots__ = ("alerted", "pairs", "start_s")

    def __init__(self, start_s: float) -> None:
        self.start_s = start_s
        self.pairs: set[str] = set()
        self.alerted = False


def _crcs_check(frame: bytes) -> bool:
    """True when ``frame``'s size matches its LENGTH and every data-block CRC checks.

    (Its header CRC is part of the 13 octets :meth:`Ids.inspect_frame` matches.)
    """
    n_user = frame[2] - 5 if len(frame) > 2 else -1
    if n_user < 0 or len(frame) != frame_size(n_user):
        return False
    return strip_block_crcs(frame, n_user, 10) is not None


def fast_alert_lines(alerts: Iterable[Alert]) -> list[str]:
    """Fast-alert lines of several alerts."""
    return [a.to_fast_alert() for a in alerts]
