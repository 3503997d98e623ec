"""The hour's evidence row, from hand-built inputs with hand-counted expectations."""

from __future__ import annotations

import math

import numpy as np
import pytest

from gridresponder.cases import load_case
from gridresponder.cases.scada import ScadaSpec
from gridresponder.cyber.alerts import RULES
from gridresponder.cyber.channel import Telemetry
from gridresponder.cyber.ids import Alert
from gridresponder.cyber.master import TransactionRecord
from gridresponder.cyber.points import FIRST_OUTSTATION_ADDRESS, MASTER_ADDRESS
from gridresponder.cyber.traffic import TrafficSummary
from gridresponder.errors import InputError
from gridresponder.respond.estimate_types import DeviceSettings, StateEstimate
from gridresponder.respond.evidence import (
    TIMEOUT_FEATURE_MS,
    EvidenceBuilder,
    FeatureLayout,
    hour_records,
)
from gridresponder.respond.reading import GridReading

CASE = load_case("wscc9")


def _estimate(converged: bool = True) -> StateEstimate:
    n = len(CASE.bus_numbers)
    vm = np.linspace(0.96, 1.04, n) if converged else np.full(n, np.nan)
    return StateEstimate(
        converged=converged,
        vm_pu=vm,
        va_degree=np.linspace(-5.0, 0.0, n) if converged else np.full(n, np.nan),
        bus_p_mw=np.zeros(n),
        bus_q_mvar=np.zeros(n),
        out_of_service=frozenset(),
        n_measurements=30,
        chi2=12.0,
        chi2_threshold=24.0,
        normalized_residuals=(0.5, 2.5),
        flagged=("Bus 9 vm_pu",),
        median_normalized_residual=1.5,
        max_normalized_residual=2.5,
    )


def _grid(open_branches: frozenset[tuple[str, int]] = frozenset()) -> GridReading:
    settings = DeviceSettings((False,) * 2, (0,) * 3, (0.0,), (0.0,))
    return GridReading((), settings, (0.5,), open_branches, frozenset())


def _telemetry(rtts: dict[str, float], timed_out: set[str]) -> dict[str, Telemetry]:
    return {d: Telemetry(d, {}, 0.0, r, d in timed_out) for d, r in rtts.items()}


def _traffic(**kw: object) -> TrafficSummary:
    base: dict[str, object] = {
        "span_s": 3600.0,
        "frames_by_fc": {},
        "frames_by_source": {},
        "packets": 0,
        "octets": 0,
    }
    base.update(kw)
    return TrafficSummary(**base)  # type: ignore[arg-type]


def test_layout_columns_unique_and_ordered() -> None:
    lay = FeatureLayout.of(CASE)
    assert len(set(lay.columns)) == len(lay.columns)
    nb, nbr = len(CASE.bus_numbers), len(CASE.net.line) + len(CASE.net.trafo)
    assert lay.columns[0] == f"vm_pu_{CASE.bus_numbers[0]}"
    assert lay.columns[2 * nb + nbr] == f"closed_line_{CASE.net.line.index[0]}"
    assert lay.columns[-1] == "cy_uncommanded" and "rtt_timed_out" in lay.columns
    assert {f"cy_ids_{r.gid}_{r.sid}" for r in RULES} <= set(lay.columns)


def test_physical_part_from_estimate_and_breakers() -> None:
    b = EvidenceBuilder(CASE)
    lay = b.layout
    nbr = len(lay.branches)
    i_ka = np.arange(nbr, dtype=float) / 10
    i_ka[1] = np.nan
    cyber = [np.zeros(len(b.cyber_columns))]
    lines = [int(i) for i in CASE.net.line.index]
    opened = frozenset({("line", lines[2])})
    row = b.row(estimate=_estimate(), i_ka=i_ka, grid=_grid(opened), cyber=cyber, commanded={})
    col = dict(zip(lay.columns, row, strict=True))
    assert col[f"vm_pu_{lay.buses[-1]}"] == pytest.approx(1.04)
    assert col[f"va_degree_{lay.buses[0]}"] == pytest.approx(-5.0)
    assert col[f"i_ka_line_{lines[1]}"] == 0.0
    assert col[f"i_ka_line_{lines[3]}"] == pytest.approx(0.3)
    assert col[f"closed_line_{lines[2]}"] == 0.0 and col[f"closed_line_{lines[0]}"] == 1.0
    assert col["se_converged"] == 1.0 and col["se_chi2_ratio"] == pytest.approx(0.5)
    assert col["se_max_nres"] == pytest.approx(2.5) and col["se_flagged"] == 1.0
    diverged = b.row(estimate=_estimate(False), i_ka=i_ka, grid=_grid(), cyber=cyber, commanded={})
    d = dict(zip(lay.columns, diverged, strict=True))
    assert d["se_converged"] == 0.0 and d[f"vm_pu_{lay.buses[0]}"] == 0.0
    assert np.all(np.isfinite(diverged))


def test_cyber_part_counts() -> None:
    b = EvidenceBuilder(CASE)
    scada = ScadaSpec.of(CASE)
    first = {}
    for r in scada.rows:
        first.setdefault(r.outstation, r.device)
    stations = sorted(first)
    rtts = {first[o]: 20.0 + k for k, o in enumerate(stations)}
    slow, dead = first[stations[0]], first[stations[1]]
    rtts[slow] = 140.0
    tel = _telemetry(rtts, {dead})
    records = [
        TransactionRecord(stations[0], "read", 3600.0 * 5 + 1, 140.0, False, 2, 0x80, 0),
        TransactionRecord(stations[1], "read", 3600.0 * 5 + 2, 5000.0, True, 3, 0, 0),
        TransactionRecord(stations[2], "read", 3600.0 * 5 + 3, 21.0, False, 1, 0x40, 0),
    ]
    r0 = RULES[0]
    alerts = [
        Alert(3600.0 * 5 + 9, r0.gid, r0.sid, 1, "x", 1, "a", "b"),
        Alert(3600.0 * 5 + 9, r0.gid, r0.sid, 1, "x", 1, "a", "b"),
        Alert(3600.0 * 5 + 9, 999, 999, 1, "unknown rule", 3, "a", "b"),
    ]
    traffic = _traffic(
        frames_by_fc={0x01: 9, 0x81: 8, 0x82: 6, 0x22: 2},
        frames_by_source={MASTER_ADDRESS: 9, FIRST_OUTSTATION_ADDRESS: 14, 66: 2},
        packets=400,
        octets=12_000,
    )
    x = dict(zip(b.cyber_columns, b.cyber_part(tel, records, alerts, traffic), strict=True))
    assert x["rtt_ms"] == TIMEOUT_FEATURE_MS  # the timed-out poll counts as the timeout
    answered = sorted(v for d, v in rtts.items() if d != dead)
    assert x["cy_rtt_median_ms"] == pytest.approx(float(np.median(answered)))
    assert x["cy_timeouts"] == 1 and x["rtt_timed_out"] == 1
    assert x["cy_retries"] == 1 + 2
    assert x["cy_iin_restart"] == 1 and x["cy_iin_trouble"] == 1
    assert x[f"cy_ids_{r0.gid}_{r0.sid}"] == 2
    assert x["cy_ids_p1"] == 2 and x["cy_ids_p3"] == 1 and x["cy_ids_p2"] == 0
    assert x["cy_frames_fc_01"] == 9 and x["cy_frames_fc_82"] == 6
    assert x["cy_frames_fc_other"] == 2  # fc 0x22 is not counted on its own
    assert x["cy_frames_foreign"] == 2  # address 66 only
    assert x["cy_packets"] == 400 and x["cy_octets"] == 12_000


def test_quiet_hour_has_no_cyber_counts() -> None:
    b = EvidenceBuilder(CASE)
    tel = _telemetry({d: 15.0 for d in CASE.devices.names}, set())
    x = b.cyber_part(tel, [], [], _traffic())
    named = dict(zip(b.cyber_columns, x, strict=True))
    assert named["rtt_ms"] == 15.0 and named["cy_timeouts"] == 0
    assert sum(v for k, v in named.items() if k.startswith("cy_ids_")) == 0


def test_hour_records_window() -> None:
    recs = [
        TransactionRecord("a", "read", t, 1.0, False, 1) for t in (3599.9, 3600.0, 7199.0, 7200.0)
    ]
    assert [r.start_s for r in hour_records(recs, 1)] == [3600.0, 7199.0]


def test_row_checks_lengths() -> None:
    b = EvidenceBuilder(CASE)
    with pytest.raises(InputError, match="wrong length"):
        b.row(
            estimate=_estimate(), i_ka=np.zeros(2), grid=_grid(), cyber=[np.zeros(3)], commanded={}
        )
    assert not math.isnan(b.row(
        estimate=_estimate(), i_ka=np.zeros(len(b.layout.branches)), grid=_grid(),
        cyber=[np.zeros(len(b.cyber_columns))], commanded={},
    ).sum())  # fmt: skip


def test_memory_of_the_day() -> None:
    """Hours since each signal, from the day's cyber parts (hand-placed signals)."""
    b = EvidenceBuilder(CASE)
    cols = b.cyber_columns
    quiet = np.zeros(len(cols))
    foreign = quiet.copy()
    foreign[cols.index("cy_frames_foreign")] = 3
    alert = quiet.copy()
    alert[cols.index("cy_ids_any")] = 1
    parts = [quiet, foreign, quiet, alert, quiet, quiet]
    row = b.row(estimate=_estimate(), i_ka=np.zeros(len(b.layout.branches)), grid=_grid(),
                cyber=parts, commanded={})  # fmt: skip
    col = dict(zip(b.layout.columns, row, strict=True))
    assert col["cy_since_foreign_h"] == 4.0  # hour 1 seen from hour 5
    assert col["cy_since_alert_h"] == 2.0
    assert col["cy_since_p1_h"] == 24.0 and col["cy_since_timeout_h"] == 24.0
    now = b.row(estimate=_estimate(), i_ka=np.zeros(len(b.layout.branches)), grid=_grid(),
                cyber=[*parts, foreign], commanded={})  # fmt: skip
    assert dict(zip(b.layout.columns, now, strict=True))["cy_since_foreign_h"] == 0.0


def test_injection_shares() -> None:
    b = EvidenceBuilder(CASE)
    est = _estimate()
    n = len(CASE.bus_numbers)
    p = np.zeros(n)
    p[0], p[4], p[6] = 150.0, -90.0, -60.0
    est = StateEstimate(**{**{f: getattr(est, f) for f in est.__slots__}, "bus_p_mw": p})
    row = b.row(estimate=est, i_ka=np.zeros(len(b.layout.branches)), grid=_grid(),
                cyber=[np.zeros(len(b.cyber_columns))], commanded={})  # fmt: skip
    col = dict(zip(b.layout.columns, row, strict=True))
    bus = b.layout.buses
    assert col[f"se_p_share_{bus[0]}"] == pytest.approx(1.0)
    assert col[f"se_p_share_{bus[4]}"] == pytest.approx(-0.6)
    assert col[f"se_p_share_{bus[6]}"] == pytest.approx(-0.4)


def test_uncommanded_settings() -> None:
    """A device that reports other than its last delivered command is counted."""
    b = EvidenceBuilder(CASE)
    caps, taps = [x.name for x in CASE.capacitors], [x.name for x in CASE.oltcs]
    bat = CASE.batteries[0]
    settings = DeviceSettings((True, False), (2, 0, 0), (0.0,), (0.0,))
    commanded = {caps[0]: 1.0, caps[1]: 1.0, taps[0]: 5.0, taps[2]: 9.0, bat.name: 3.0}

    def count(soc: float) -> float:
        grid = GridReading((), settings, (soc,), frozenset(), frozenset({taps[2]}))
        row = b.row(estimate=_estimate(), i_ka=np.zeros(len(b.layout.branches)), grid=grid,
                    cyber=[np.zeros(len(b.cyber_columns))], commanded=commanded)  # fmt: skip
        return dict(zip(b.layout.columns, row, strict=True))["cy_uncommanded"]

    # caps[1] (off, commanded on), taps[0] (2, commanded 5) and the battery (0 MW, commanded
    # 3 MW of discharge it can deliver at half charge); taps[2] is stale, taps[1] was never
    # commanded
    assert count(0.5) == 3
    # an empty battery's controller delivers 0 MW of the 3 MW: that is no injection
    assert count(bat.soc_min) == 2
