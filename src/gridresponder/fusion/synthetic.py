"""A synthetic feature table with a known structure (tests, benchmarks, CLI demos).

It is *not* grid data: stable states scatter around a fixed operating point; unstable states
(the attacked hours of the ``uc*`` scenarios) have a voltage sag on a few buses of size
``physical_shift_pu`` and a DoS-like RTT (about 130 ms, a share timing out at 5 s). With a
small ``physical_shift_pu`` the physical features barely separate the classes and the RTT
does, which is the paper's "fusion helps" situation.

:func:`make_synthetic_v2_table` builds a schema-v2 table (``cause``, ``violating``,
``onset``, breaker statuses, estimator and ``cy_*`` columns) from independent cyber and
physical event processes plus benign confounders, the situation issue 15 asks the analysis
to measure.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt
import pandas as pd

from gridresponder.errors import InputError
from gridresponder.fusion.features import (
    RTT_COLUMN,
    TIMEOUT_COLUMN,
    FeatureSpec,
    cause_labels,
    stability_labels,
)

TIMEOUT_MS = 5000.0


def make_synthetic_table(
    *,
    spec: FeatureSpec | None = None,
    n_days: int = 4,
    scenarios: tuple[str, ...] = ("normal", "uc1", "uc2"),
    hours: int = 24,
    physical_shift_pu: float = 0.06,
    timeout_share: float = 0.1,
    seed: int = 0,
) -> pd.DataFrame:
    """Build a feature table of ``len(scenarios) * n_days * hours`` rows.

    Args:
        spec: feature spec; default the RTS-24 shape (24 buses, 38 branches: 87 features).
        n_days: days per scenario (each scenario-day is one ``group``).
        scenarios: scenario names; every name other than ``normal`` is attacked during
            hours 8..19 of each day (label 1 there).
        hours: hours per day (at most 24).
        physical_shift_pu: voltage sag on the first three buses in attacked hours, pu.
        timeout_share: share of attacked hours whose poll times out.
        seed: seeds the generator.

    Returns:
        A table that passes :func:`~gridresponder.fusion.features.validate_table`.
    """
    spec = spec or FeatureSpec.from_counts(24, 38)
    rng = np.random.default_rng(seed)
    n_bus, n_br = len(spec.buses), len(spec.branches)
    va_base = rng.normal(-8.0, 6.0, n_bus)
    i_base = rng.uniform(0.1, 0.6, n_br)
    blocks: list[pd.DataFrame] = []
    for s_idx, scen in enumerate(scenarios):
        uc_level = s_idx if scen != "normal" else 0
        for day in range(n_days):
            h = np.arange(hours)
            n = h.size
            attacked = (scen != "normal") & (h >= 8) & (h < 20)
            load = 0.8 + 0.2 * np.sin(np.pi * h / 24.0)[:, None]
            vm = 1.0 + rng.normal(0.0, 0.008, (n, n_bus)) - 0.01 * (load - 0.8)
            vm[attacked, :3] -= physical_shift_pu * (1.0 + 0.2 * uc_level)
            va = va_base * load + rng.normal(0.0, 0.5, (n, n_bus))
            i_ka = i_base * load + rng.normal(0.0, 0.01, (n, n_br))
            rtt = rng.lognormal(np.log(15.0), 0.2, n)
            rtt[attacked] = rng.normal(135.0, 15.0, int(attacked.sum())).clip(90.0)
            timed_out = attacked & (rng.random(n) < timeout_share)
            rtt[timed_out] = TIMEOUT_MS
            block = pd.DataFrame(
                {
                    "scenario": scen,
                    "day": day,
                    "hour": h,
                    "group": f"{scen}/d{day}",
                    "label": attacked.astype(np.int64),
                }
            )
            feats = np.hstack([vm, va, i_ka, rtt[:, None]])
            fdf = pd.DataFrame(feats, columns=list(spec.cyber_physical_columns))
            fdf[TIMEOUT_COLUMN] = timed_out.astype(np.int64)
            blocks.append(pd.concat([block, fdf], axis=1))
    out = pd.concat(blocks, ignore_index=True)
    out[RTT_COLUMN] = out[RTT_COLUMN].astype(float)
    return out


#: The v2 synthetic table's IDS rules (sid → what fires it).
V2_IDS_RULES: dict[str, str] = {
    "1000001": "SYN flood",
    "1000002": "port scan",
    "1000003": "control from a non-master address",
    "1000004": "unsolicited response from an unexpected source",
}
_CYBER_KINDS = ("dos", "scan", "injection_rejected", "spoofed_unsolicited")
_PHYSICAL_KINDS = ("outage", "load_loss")
_CP_KINDS = ("injection_trip", "dos_during_contingency")
_BENIGN_KINDS = ("congestion", "restart", "maintenance", "dropout")
#: One day's hourly cyber arrays, column name → (hours,) values.
_Arrays = dict[str, npt.NDArray[np.float64]]


def v2_spec(n_bus: int = 8, n_branch: int = 10) -> FeatureSpec:
    """The v2 synthetic table's spec: breaker statuses, estimator and ``cy_*`` columns."""
    base = FeatureSpec.from_counts(n_bus, n_branch)
    physical = tuple(f"closed_{b}" for b in base.branches) + (
        "se_converged",
        "se_chi2_ratio",
        "se_max_nres",
        "se_flagged",
    )
    cyber = (
        "cy_rtt_median_ms",
        "cy_timeouts",
        "cy_retries",
        "cy_iin_restart",
        "cy_unsolicited",
        *(f"cy_ids_{sid}" for sid in V2_IDS_RULES),
        "cy_ids_p1",
        "cy_ids_p2",
        "cy_ids_p3",
        "cy_frames_fc_01",
        "cy_frames_fc_05",
        "cy_frames_foreign",
        "cy_packets",
        "cy_octets",
    )
    return FeatureSpec(base.buses, base.branches, physical, cyber)


def _window(rng: np.random.Generator, hours: int) -> tuple[npt.NDArray[np.bool_], int]:
    start = int(rng.integers(1, max(2, hours - 3)))
    dur = int(rng.integers(2, 6))
    h = np.arange(hours)
    return (h >= start) & (h < start + dur), start


def _cyber_effect(
    kind: str, m: npt.NDArray[np.bool_], c: _Arrays, rng: np.random.Generator
) -> None:
    """Write one cyber event's trace into the hourly cyber arrays ``c`` at hours ``m``."""
    k = int(m.sum())
    if kind == "dos":
        c["rtt_ms"][m] = rng.uniform(150.0, 600.0, k)
        lost = m & (rng.random(m.size) < 0.3)
        c["rtt_ms"][lost] = TIMEOUT_MS
        c["rtt_timed_out"][lost] = 1
        c["cy_timeouts"][m] += rng.poisson(5.0, k)
        c["cy_retries"][m] += rng.poisson(8.0, k)
        c["cy_ids_1000001"][m] += 1 + rng.poisson(20.0, k)
        c["cy_packets"][m] += rng.uniform(5e4, 2e5, k)
    elif kind == "scan":
        c["cy_ids_1000002"][m] += 1 + rng.poisson(5.0, k)
        c["cy_frames_foreign"][m] += 1 + rng.poisson(30.0, k)
        c["cy_packets"][m] += rng.uniform(1e3, 4e3, k)
    elif kind in ("injection_rejected", "injection_trip"):
        c["cy_ids_1000003"][m] += 1 + rng.poisson(1.0, k)
        c["cy_frames_fc_05"][m] += 1 + rng.poisson(2.0, k)
        c["cy_frames_foreign"][m] += 1 + rng.poisson(2.0, k)
    else:  # spoofed unsolicited responses
        c["cy_unsolicited"][m] += 10 + rng.poisson(10.0, k)
        c["cy_ids_1000004"][m] += 1 + rng.poisson(3.0, k)


def _benign_effect(
    kind: str, m: npt.NDArray[np.bool_], c: _Arrays, rng: np.random.Generator
) -> None:
    """A confounder: looks like trouble on the wire, but no attack (cause stays none)."""
    k = int(m.sum())
    if kind == "congestion":
        c["rtt_ms"][m] = rng.uniform(40.0, 150.0, k)
        c["cy_retries"][m] += rng.poisson(3.0, k)
        c["cy_packets"][m] += rng.uniform(1e4, 5e4, k)
    elif kind == "restart":
        first = np.flatnonzero(m)[0]
        c["cy_iin_restart"][first] = 1
        c["cy_unsolicited"][first] += 5
        c["cy_timeouts"][first] += 1
    elif kind == "maintenance":
        c["cy_frames_fc_01"][m] += rng.poisson(500.0, k)
        c["cy_packets"][m] += rng.uniform(2e3, 8e3, k)
        c["cy_ids_1000002"][m] += rng.random(k) < 0.3  # the asset inventory trips the scan rule
    else:  # telemetry dropout
        c["rtt_ms"][m] = TIMEOUT_MS
        c["rtt_timed_out"][m] = 1
        c["cy_timeouts"][m] += 2


def make_synthetic_v2_table(
    *,
    spec: FeatureSpec | None = None,
    n_days: int = 60,
    scenarios: tuple[str, ...] = ("mixed",),
    hours: int = 24,
    p_cyber: float = 0.35,
    p_physical: float = 0.35,
    p_cyber_physical: float = 0.2,
    p_benign: float = 0.3,
    p_heavy_load: float = 0.2,
    seed: int = 0,
) -> pd.DataFrame:
    """A v2 table (``cause``, ``violating``, ``onset``) with independent event processes.

    Every scenario-day draws, independently: a cyber event (DoS, scan, rejected injection,
    spoofed unsolicited responses: cyber columns only), a physical event (a line outage:
    its breaker opens, flows shift, voltages sag; or a load loss: no cyber trace), a
    cyber-physical event (an injection that trips a breaker, or a DoS during an outage;
    physical events hit the first three branches and buses),
    each benign confounder (congestion, an outstation restart, maintenance traffic, a
    telemetry dropout: cyber columns, cause none) and a heavy-load day (low voltages that
    may violate, cause none). Each event lasts 2..5 hours. So physical-only features cannot
    tell a cyber event from none (nor cyber-physical from physical), and fused ones can.

    Args:
        spec: a spec with :func:`v2_spec`'s extra columns (default ``v2_spec()``).
        n_days: scenario-days per scenario (each is one ``group``).
        scenarios: scenario names (the draws do not depend on them).
        hours: hours per day (5..24).
        p_cyber: chance of a cyber event per day.
        p_physical: chance of a physical event per day.
        p_cyber_physical: chance of a cyber-physical event per day.
        p_benign: chance of each benign confounder per day.
        p_heavy_load: chance of a heavy-load day.
        seed: seeds the generator.

    Returns:
        A table that passes :func:`~gridresponder.fusion.features.validate_table`; ``onset``
        marks the first hour of each cyber, physical or cyber-physical event.
    """
    spec = spec or v2_spec()
    if not 5 <= hours <= 24:
        raise InputError(f"hours must lie in 5..24, got {hours}")
    rng = np.random.default_rng(seed)
    n_bus, n_br = len(spec.buses), len(spec.branches)
    vm_base = rng.uniform(0.975, 1.03, n_bus)
    va_base = rng.normal(-8.0, 6.0, n_bus)
    i_base = rng.uniform(0.1, 0.6, n_br)
    max_i_ka = i_base * 1.6
    blocks: list[pd.DataFrame] = []
    h = np.arange(hours)
    for scen in scenarios:
        for day in range(n_days):
            heavy = rng.random() < p_heavy_load
            load = (1.25 if heavy else 0.9) + 0.15 * np.sin(np.pi * h / 24.0)
            vm = vm_base - 0.06 * (load[:, None] - 0.9) + rng.normal(0.0, 0.004, (hours, n_bus))
            va = va_base * load[:, None] + rng.normal(0.0, 0.5, (hours, n_bus))
            i_ka = i_base * load[:, None] + rng.normal(0.0, 0.01, (hours, n_br))
            closed = np.ones((hours, n_br))
            c: _Arrays = {
                "rtt_ms": rng.lognormal(np.log(15.0), 0.2, hours),
                "rtt_timed_out": np.zeros(hours),
            }
            for col in spec.cyber_extras:
                c[col] = np.zeros(hours)
            c["cy_timeouts"] += rng.poisson(0.02, hours)
            c["cy_retries"] += rng.poisson(0.1, hours)
            c["cy_unsolicited"] += rng.poisson(0.2, hours)
            c["cy_frames_fc_01"] += rng.poisson(120.0, hours)
            c["cy_frames_fc_05"] += rng.poisson(0.3, hours)
            c["cy_frames_foreign"] += rng.poisson(0.05, hours)
            c["cy_packets"] += rng.normal(5000.0, 200.0, hours)
            active = {k: np.zeros(hours, dtype=bool) for k in ("cy", "ph", "cp")}
            onset = np.zeros(hours, dtype=np.int64)
            for family, p, kinds in (
                ("cy", p_cyber, _CYBER_KINDS),
                ("ph", p_physical, _PHYSICAL_KINDS),
                ("cp", p_cyber_physical, _CP_KINDS),
            ):
                if rng.random() >= p:
                    continue
                kind = str(rng.choice(kinds))
                m, start = _window(rng, hours)
                active[family] |= m
                onset[start] = 1
                if family != "ph":
                    _cyber_effect("dos" if kind.startswith("dos") else kind, m, c, rng)
                weak = np.arange(min(3, n_br))  # the branches (and buses) events hit
                if kind == "load_loss":  # a feeder drops out: its flows fall, voltages rise
                    vm[np.ix_(m, weak[weak < n_bus])] += 0.03
                    i_ka[np.ix_(m, weak)] *= 0.4
                elif family != "cy":  # an outage, tripped or not
                    br = int(rng.choice(weak))
                    closed[m, br] = 0.0
                    i_ka[m] *= 1.3
                    i_ka[m, br] = 0.0
                    vm[np.ix_(m, weak[weak < n_bus])] -= rng.uniform(0.02, 0.05)
            for kind in _BENIGN_KINDS:
                if rng.random() < p_benign:
                    _benign_effect(kind, _window(rng, hours)[0], c, rng)
            for sid, prio in (("1000001", 2), ("1000002", 3), ("1000003", 1), ("1000004", 2)):
                c[f"cy_ids_p{prio}"] += c[f"cy_ids_{sid}"]
            c["cy_rtt_median_ms"] = np.minimum(c["rtt_ms"], 400.0) * rng.uniform(0.6, 0.9, hours)
            c["cy_octets"] = c["cy_packets"] * rng.uniform(55.0, 70.0, hours)
            violating = stability_labels(
                vm,
                i_ka,
                max_i_ka=max_i_ka,
                converged=np.ones(hours, bool),
                channel_lost=np.zeros(hours, bool),
            )
            cause = cause_labels(active["cy"], active["ph"], active["cp"])
            nres = np.abs(rng.normal(0.0, 1.0, (hours, 3))).max(axis=1) + 1.0
            physical = {
                **dict(zip(spec.vm_columns, (vm + rng.normal(0, 0.002, vm.shape)).T, strict=True)),
                **dict(zip(spec.va_columns, va.T, strict=True)),
                **dict(zip(spec.i_columns, i_ka.T, strict=True)),
                **dict(zip(spec.closed_columns, closed.T.astype(np.int64), strict=True)),
                "se_converged": np.ones(hours, dtype=np.int64),
                "se_chi2_ratio": rng.chisquare(20.0, hours) / 20.0,
                "se_max_nres": nres,
                "se_flagged": (nres > 3.5).astype(np.int64),
            }
            meta = {
                "scenario": scen,
                "day": day,
                "hour": h,
                "group": f"{scen}/d{day}",
                "label": (cause != 0).astype(np.int64),
                "cause": cause,
                "violating": violating,
                "onset": onset,
            }
            cyber = {col: c[col] for col in spec.cyber_columns}
            blocks.append(
                pd.DataFrame(
                    {
                        **meta,
                        **physical,
                        **cyber,
                        TIMEOUT_COLUMN: c[TIMEOUT_COLUMN].astype(np.int64),
                    }
                )
            )
    return pd.concat(blocks, ignore_index=True)
