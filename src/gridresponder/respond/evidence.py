"""The hour's fused evidence row: what the control centre has, as named features.

One home for the feature row of an hour, used by the engine's online detector and by the
fusion datasets (:mod:`gridresponder.datasets`, which run the plant and call this on what the
control centre received, so a detector trained on a dataset sees exactly the engine's row).
Everything comes from the wire or from the control centre's own estimate:

===========================  =========================================================
columns                      from
===========================  =========================================================
``vm_pu_<bus>``              the WLS estimate, p.u. (0 when it did not converge)
``va_degree_<bus>``          the WLS estimate, degrees (0 when it did not converge)
``i_ka_<branch>``            the engine's model at the estimate, kA (0 when diverged)
``closed_<branch>``          the reported breaker status (1 closed, 0 reads open)
``se_converged``             the estimate converged (0/1)
``se_chi2_ratio``            J(x) / χ² critical value (0 without redundancy or estimate)
``se_max_nres``              largest normalized residual (0 without estimate)
``se_flagged``               measurements removed as bad data
``dev_<k>``                  device ``k``'s setting as reported (``case.devices`` order:
                             capacitor 0/1, tap position, battery MW)
``se_p_share_<bus>``         the estimated net active injection of the bus over the total
                             estimated load (a lost feeder or generator moves its share
                             whatever the day's load level)
``rtt_ms``                   largest poll RTT over the outstations, ms (a timeout counts
                             as the timeout)
``cy_rtt_median_ms``         median poll RTT over the outstations that answered, ms
``cy_timeouts``              outstations whose poll timed out
``cy_retries``               retries over the hour's transactions (attempts − 1)
``cy_iin_restart``           the hour's responses with IIN1.7 DEVICE_RESTART set
``cy_iin_trouble``           the hour's responses with any other IIN bit of trouble
                             (IIN1.6 device trouble, IIN2 bits)
``cy_ids_<gid>_<sid>``       IDS alerts of that rule (:data:`gridresponder.cyber.alerts.RULES`)
``cy_ids_p1``..``p3``        IDS alerts by priority (``cy_ids_any``: all of them)
``cy_frames_fc_<hex>``       frames on the network tap per DNP3 application function code
                             (:data:`TAP_FUNCTION_CODES`; the rest in ``cy_frames_fc_other``)
``cy_frames_foreign``        frames whose link source address is neither the master's nor
                             an outstation's nor an authorised workstation's
``cy_packets``               packets on the tap (SYNs and probes included)
``cy_octets``                octets on the tap
``cy_since_<signal>_h``      hours since the last hour of the day with that signal
                             (:data:`MEMORY_SIGNALS`: frames from a foreign address,
                             priority-1 alerts, any IDS alert, a timed-out poll), 0 this
                             hour, 24 when not yet today: the memory that ties an open
                             breaker to the injection that opened it hours ago
``rtt_timed_out``            any outstation's poll timed out (a flag, not a feature)
``cy_uncommanded``           devices whose fresh reported setting is not the last one the
                             control centre commanded and saw delivered (an injection that
                             took, a local operator); a battery counts when its power is
                             neither that command nor what its controller makes of it at the
                             reported state of charge; never-commanded devices do not count
===========================  =========================================================

Rows are ``(n_features,)`` float64 in :attr:`FeatureLayout.columns` order. The memory columns
are a function of the day's cyber parts so far (:meth:`EvidenceBuilder.cyber_part`, which the
engine journals), so a resumed engine rebuilds them exactly.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from gridresponder.cases import Case
from gridresponder.cases.battery import BatteryLimits, project_power_mw
from gridresponder.cases.scada import ScadaSpec
from gridresponder.cyber.alerts import RULES
from gridresponder.cyber.channel import Telemetry
from gridresponder.cyber.ids import Alert
from gridresponder.cyber.master import TransactionRecord
from gridresponder.cyber.points import (
    ENGINEERING_ADDRESS,
    FIRST_OUTSTATION_ADDRESS,
    MASTER_ADDRESS,
)
from gridresponder.cyber.traffic import TrafficSummary
from gridresponder.errors import InputError
from gridresponder.fusion.features import CAUSES
from gridresponder.respond.estimate_types import StateEstimate
from gridresponder.respond.reading import GridReading, settings_of

#: DNP3 application function codes counted one by one on the tap (READ, WRITE, SELECT,
#: OPERATE, DIRECT_OPERATE, COLD/WARM_RESTART, DISABLE_UNSOLICITED, RESPONSE, UNSOLICITED).
TAP_FUNCTION_CODES: tuple[int, ...] = (0x01, 0x02, 0x03, 0x04, 0x05, 0x0D, 0x0E, 0x15, 0x81, 0x82)
#: The RTT a timed-out poll counts as in ``rtt_ms``, ms (the simulated master's response
#: timeout; a live master with a shorter timeout still reports this, so rows agree).
TIMEOUT_FEATURE_MS = 5000.0
#: ``(name, cyber column, threshold)``: the hour has the signal when the column exceeds it.
MEMORY_SIGNALS: tuple[tuple[str, str, float], ...] = (
    ("foreign", "cy_frames_foreign", 0.0),
    ("p1", "cy_ids_p1", 0.0),
    ("alert", "cy_ids_any", 0.0),
    ("timeout", "cy_timeouts", 0.0),
)
#: The memory columns' value when the signal has not occurred yet today, hours.
MEMORY_NEVER_H = 24.0
#: A battery's reported power within this of a command holds it, MW (telemetry rounding).
BATTERY_READBACK_TOL_MW = 0.01
#: IIN1.7 DEVICE_RESTART.
IIN1_RESTART = 0x80
#: IIN1.6 DEVICE_TROUBLE.
IIN1_TROUBLE = 0x40


@dataclass(frozen=True, slots=True)
class DetectorVerdict:
    """An online detector's verdict on one hour's row.

    Attributes:
        p_abnormal: probability that the hour is abnormal (an event is active), [0, 1].
        cause: the most probable cause, one of ``gridresponder.fusion.features.CAUSES``
            (``none``, ``cyber``, ``physical``, ``cyber_physical``).
        cause_probabilities: (4,) probability of each cause, in that order.
    """

    p_abnormal: float
    cause: str
    cause_probabilities: tuple[float, ...]

    def __post_init__(self) -> None:
        if not (math.isfinite(self.p_abnormal) and 0.0 <= self.p_abnormal <= 1.0):
            raise InputError(f"detector probability must be in [0, 1], got {self.p_abnormal}")
        if self.cause not in CAUSES or len(self.cause_probabilities) != len(CAUSES):
            raise InputError(f"detector cause {self.cause!r} is not one of {CAUSES}")


def known_addresses(case: Case) -> frozenset[int]:
    """DNP3 link addresses the control centre knows (frames from others are foreign).

    They are its master's, the case's outstations' (in the SCADA spec's sorted order from
    ``FIRST_OUTSTATION_ADDRESS``) and the authorised engineering workstation's.
    """
    n_out = len(ScadaSpec.of(case).outstations)
    stations = range(FIRST_OUTSTATION_ADDRESS, FIRST_OUTSTATION_ADDRESS + n_out)
    return frozenset({MASTER_ADDRESS, ENGINEERING_ADDRESS, *stations})


def branch_labels(case: Case) -> tuple[str, ...]:
    """Branch labels of the columns: ``line_<index>``, then ``trafo_<index>``.

    The indices are pandapower's, in the order of the engine model's branches.
    """
    return tuple(f"line_{int(i)}" for i in case.net.line.index) + tuple(
        f"trafo_{int(i)}" for i in case.net.trafo.index
    )


def bus_labels(case: Case) -> tuple[str, ...]:
    """Bus labels of the columns: the case's 1-based bus numbers."""
    return tuple(str(int(b)) for b in case.bus_numbers)


@dataclass(frozen=True, slots=True)
class FeatureLayout:
    """The feature columns of one case (see the module docstring).

    Attributes:
        buses: bus labels.
        branches: branch labels (lines, then transformers).
        columns: every feature column, in row order.
    """

    buses: tuple[str, ...]
    branches: tuple[str, ...]
    columns: tuple[str, ...]

    @classmethod
    def of(cls, case: Case) -> FeatureLayout:
        """The layout of ``case``."""
        buses, branches = bus_labels(case), branch_labels(case)
        cols = [f"vm_pu_{b}" for b in buses] + [f"va_degree_{b}" for b in buses]
        cols += [f"i_ka_{b}" for b in branches] + [f"closed_{b}" for b in branches]
        cols += ["se_converged", "se_chi2_ratio", "se_max_nres", "se_flagged"]
        cols += [f"se_p_share_{b}" for b in buses]
        cols += [f"dev_{k}" for k in range(len(case.devices.names))]
        cols += ["rtt_ms", "cy_rtt_median_ms", "cy_timeouts", "cy_retries"]
        cols += ["cy_iin_restart", "cy_iin_trouble"]
        cols += [f"cy_ids_{r.gid}_{r.sid}" for r in RULES]
        cols += ["cy_ids_p1", "cy_ids_p2", "cy_ids_p3", "cy_ids_any"]
        cols += [f"cy_frames_fc_{fc:02x}" for fc in TAP_FUNCTION_CODES]
        cols += ["cy_frames_fc_other", "cy_frames_foreign", "cy_packets", "cy_octets"]
        cols += ["rtt_timed_out"]
        cols += [f"cy_since_{name}_h" for name, _, _ in MEMORY_SIGNALS]
        cols += ["cy_uncommanded"]
        return cls(buses, branches, tuple(cols))


class EvidenceBuilder:
    """Builds the hour's feature row of one case (one per engine or dataset run).

    Frames from a source address outside :func:`known_addresses` count in
    ``cy_frames_foreign``.

    Args:
        case: the case (buses, branches, SCADA spec; no scenario).
    """

    def __init__(self, case: Case) -> None:
        self.layout = FeatureLayout.of(case)
        self._index = {c: k for k, c in enumerate(self.layout.columns)}
        self._rule_col = {(r.gid, r.sid): self._index[f"cy_ids_{r.gid}_{r.sid}"] for r in RULES}
        self._branch_pos = {("line", int(i)): k for k, i in enumerate(case.net.line.index)} | {
            ("trafo", int(i)): len(case.net.line) + k for k, i in enumerate(case.net.trafo.index)
        }
        self._known = known_addresses(case)
        self._cyber_start = self._index["rtt_ms"]
        self._memory_start = self._index[f"cy_since_{MEMORY_SIGNALS[0][0]}_h"]
        self._signals = tuple(
            (self._index[col] - self._cyber_start, thr) for _, col, thr in MEMORY_SIGNALS
        )
        self._switched = tuple(x.name for x in case.capacitors) + tuple(x.name for x in case.oltcs)
        self._batteries = tuple((b.name, BatteryLimits.of(b)) for b in case.batteries)
        first = {r.outstation: r.device for r in reversed(ScadaSpec.of(case).rows)}
        self._station_device = tuple(first[o] for o in sorted(first))  # one device each

    @property
    def cyber_columns(self) -> tuple[str, ...]:
        """The columns :meth:`cyber_part` fills (``rtt_ms`` to ``rtt_timed_out``)."""
        return self.layout.columns[self._cyber_start : self._memory_start]

    def cyber_part(
        self,
        telemetry: Mapping[str, Telemetry],
        records: Sequence[TransactionRecord],
        alerts: Sequence[Alert],
        traffic: TrafficSummary,
    ) -> npt.NDArray[np.float64]:
        """The cyber columns of one hour (what the engine journals with its poll).

        Args:
            telemetry: the hour's poll, device → telemetry (one outstation's RTT is that of
                any of its devices).
            records: the master's transactions of the hour.
            alerts: the hour's IDS alerts.
            traffic: the network tap's counts over the hour.

        Returns:
            ``(len(cyber_columns),)`` values.
        """
        x = np.zeros(len(self.layout.columns))
        self._cyber(x, telemetry, records, alerts, traffic)
        return x[self._cyber_start : self._memory_start]

    def row(
        self,
        *,
        estimate: StateEstimate,
        i_ka: npt.NDArray[np.float64],
        grid: GridReading,
        cyber: Sequence[npt.NDArray[np.float64]],
        commanded: Mapping[str, float],
    ) -> npt.NDArray[np.float64]:
        """The ``(n_features,)`` row of one hour.

        Args:
            estimate: the hour's state estimate.
            i_ka: (n_branch,) branch currents of the engine's model at the estimate, kA
                (NaN: 0).
            grid: the hour's grid reading (its open breakers).
            cyber: the day's :meth:`cyber_part` of every hour so far, this hour's last.
            commanded: device → the setting the control centre expects it to report
                (:func:`expected_settings`).

        Raises:
            InputError: no cyber part, or ``cyber`` or ``i_ka`` of the wrong length.
        """
        nb, nbr = len(self.layout.buses), len(self.layout.branches)
        cur = np.asarray(i_ka, dtype=float).reshape(-1)
        width = self._memory_start - self._cyber_start
        if not cyber or any(np.size(c) != width for c in cyber) or cur.size != nbr:
            raise InputError("evidence row: i_ka or a cyber part has the wrong length")
        cy = np.asarray(cyber[-1], dtype=float).reshape(-1)
        x = np.zeros(len(self.layout.columns))
        ix = self._index
        if estimate.converged:
            x[0:nb] = np.nan_to_num(estimate.vm_pu)
            x[nb : 2 * nb] = np.nan_to_num(estimate.va_degree)
            x[ix["se_converged"]] = 1.0
            thr = estimate.chi2_threshold
            x[ix["se_chi2_ratio"]] = estimate.chi2 / thr if math.isfinite(thr) and thr > 0 else 0.0
            nres = estimate.max_normalized_residual
            x[ix["se_max_nres"]] = nres if math.isfinite(nres) else 0.0
            p_mw = np.nan_to_num(np.asarray(estimate.bus_p_mw, dtype=float))
            load_mw = float(-p_mw[p_mw < 0].sum())
            if load_mw > 0:
                share = ix[f"se_p_share_{self.layout.buses[0]}"]
                x[share : share + nb] = p_mw / load_mw
        x[ix["se_flagged"]] = len(estimate.flagged)
        st = grid.settings
        dev = ix["dev_0"] if "dev_0" in ix else 0
        values = [float(v) for v in (*st.cap_on, *st.tap_pos, *st.battery_p_mw)]
        x[dev : dev + len(values)] = values
        x[2 * nb : 2 * nb + nbr] = np.nan_to_num(cur)
        closed = np.ones(nbr)
        for key in grid.open_branches:
            pos = self._branch_pos.get(key)
            if pos is not None:
                closed[pos] = 0.0
        x[2 * nb + nbr : 2 * nb + 2 * nbr] = closed
        x[self._cyber_start : self._memory_start] = cy
        for k, (col, thr) in enumerate(self._signals):
            since = MEMORY_NEVER_H
            for age, part in enumerate(reversed(cyber)):
                if part[col] > thr:
                    since = float(min(age, MEMORY_NEVER_H))
                    break
            x[self._memory_start + k] = since
        x[ix["cy_uncommanded"]] = self._uncommanded(grid, commanded)
        return x

    def _uncommanded(self, grid: GridReading, commanded: Mapping[str, float]) -> int:
        st = grid.settings
        reported = dict(zip(self._switched, (*st.cap_on, *st.tap_pos), strict=True))
        n = sum(
            1
            for d, v in reported.items()
            if d in commanded and d not in grid.stale and abs(float(v) - commanded[d]) > 1e-6
        )
        for (name, lim), p_mw, soc in zip(self._batteries, st.battery_p_mw, grid.soc, strict=True):
            if name not in commanded or name in grid.stale:
                continue
            want = (commanded[name], project_power_mw(lim, soc, commanded[name]))
            n += all(abs(p_mw - w) > BATTERY_READBACK_TOL_MW for w in want)
        return n

    def _cyber(
        self,
        x: npt.NDArray[np.float64],
        telemetry: Mapping[str, Telemetry],
        records: Sequence[TransactionRecord],
        alerts: Sequence[Alert],
        traffic: TrafficSummary,
    ) -> None:
        ix = self._index
        polled = [telemetry[d] for d in self._station_device if d in telemetry]
        rtts = [TIMEOUT_FEATURE_MS if t.timed_out else float(t.rtt_ms) for t in polled]
        answered = sorted(float(t.rtt_ms) for t in polled if not t.timed_out)
        x[ix["rtt_ms"]] = max(rtts, default=0.0)
        x[ix["cy_rtt_median_ms"]] = float(np.median(answered)) if answered else TIMEOUT_FEATURE_MS
        n_out = sum(t.timed_out for t in polled)
        x[ix["cy_timeouts"]] = n_out
        x[ix["rtt_timed_out"]] = float(n_out > 0)
        x[ix["cy_retries"]] = sum(max(r.attempts - 1, 0) for r in records)
        x[ix["cy_iin_restart"]] = sum(bool(r.iin1 & IIN1_RESTART) for r in records)
        x[ix["cy_iin_trouble"]] = sum(bool(r.iin1 & IIN1_TROUBLE or r.iin2) for r in records)
        for a in alerts:
            col = self._rule_col.get((a.gid, a.sid))
            if col is not None:
                x[col] += 1
            if 1 <= a.priority <= 3:
                x[ix[f"cy_ids_p{a.priority}"]] += 1
        x[ix["cy_ids_any"]] = len(alerts)
        other = 0
        for fc, n in traffic.frames_by_fc.items():
            name = f"cy_frames_fc_{fc:02x}"
            if name in ix:
                x[ix[name]] += n
            else:
                other += n
        x[ix["cy_frames_fc_other"]] = other
        x[ix["cy_frames_foreign"]] = sum(
            n for a, n in traffic.frames_by_source.items() if a not in self._known
        )
        x[ix["cy_packets"]] = traffic.packets
        x[ix["cy_octets"]] = traffic.octets


def expected_settings(
    case: Case, readings: Sequence[GridReading], delivered: Sequence[Mapping[str, float]]
) -> dict[str, float]:
    """Device → the setting the control centre expects it to report now (``cy_uncommanded``).

    A device's first fresh reading of the day seeds it; every command the control centre
    saw delivered replaces it. Engine and datasets both derive it from their records, so a
    resumed engine gets it back exactly.

    Args:
        case: the case.
        readings: the day's grid readings, hour 0 to now (now last).
        delivered: per hour before now, device → value delivered after that hour's poll.
    """
    out: dict[str, float] = {}
    for k, g in enumerate(readings):
        for d, v in settings_of(case, g.settings).items():
            if d not in out and d not in g.stale:
                out[d] = float(v)
        if k < len(delivered) and k < len(readings) - 1:
            out.update({d: float(v) for d, v in delivered[k].items()})
    return out


def hour_records(records: Sequence[TransactionRecord], hour: int) -> tuple[TransactionRecord, ...]:
    """The transactions that started in ``hour`` (``3600·hour <= start_s < 3600·(hour + 1)``)."""
    lo, hi = 3600.0 * hour, 3600.0 * (hour + 1)
    return tuple(r for r in records if lo <= r.start_s < hi)


__all__ = [
    "TAP_FUNCTION_CODES",
    "DetectorVerdict",
    "MEMORY_SIGNALS",
    "TIMEOUT_FEATURE_MS",
    "EvidenceBuilder",
    "FeatureLayout",
    "branch_labels",
    "bus_labels",
    "expected_settings",
    "hour_records",
    "known_addresses",
]
