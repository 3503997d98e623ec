"""State evaluation: is the grid normal, what kind of disturbance, and what it has caused.

:func:`assess_step` turns one step's :class:`StepEvidence` into a :class:`StateAssessment`.
It is rule-based, pure and fast (tens of µs on a 24-bus step; :func:`bench_assess`).

Rules (thresholds in :class:`AssessConfig`):

* **Cyber evidence** — any of: an IDS alert; a device poll/command that timed out; a device
  RTT at or above ``rtt_anomaly_ms``; an unreachable controller (listed in the evidence or
  implied by a timeout of that device).
* **Physical evidence** — any of: a bus voltage outside [``vm_min_pu``, ``vm_max_pu``]; a
  branch loading above ``loading_max_percent``; a diverged power flow; a topology change
  (outaged elements listed in the evidence).
* **Disturbance class** — ``"cyber_physical"`` with both kinds of evidence, ``"cyber"`` or
  ``"physical"`` with one, ``"none"`` with neither.
* **Abnormal** iff there is any evidence *or* the detector probability is at or above
  ``detector_threshold``. A detector-only alarm is abnormal with class ``"none"`` (the rules
  cannot say which domain) and a reason says so.
* **Cause** — with a detector, its four-way cause of the hour (``cause``): unlike the rules'
  class it is learned from fused evidence (:mod:`gridresponder.datasets`), so benign
  look-alikes and event-free heavy-load violations are cause ``"none"``.
* **Consequences** — the violated buses (1-based number, vm_pu), the overloaded branches
  (name, loading %), the unreachable controllers, the slow devices, and
  ``controllability_lost = rank_after < rank_before`` when both RID ranks are given (False
  otherwise). After a diverged power flow the voltages and loadings are not physical, so no
  violation or overload is listed (divergence itself is the physical evidence).
"""

from __future__ import annotations

import logging
import math
import time
from collections import Counter
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np
import numpy.typing as npt

from gridresponder.band import VM_TOL_PU, VoltageBand
from gridresponder.errors import InputError
from gridresponder.fusion.features import CAUSES

logger = logging.getLogger(__name__)

DisturbanceClass = Literal["none", "cyber", "physical", "cyber_physical"]
#: The classes of a disturbance: the fusion datasets' four causes, in their order.
DISTURBANCE_CLASSES: tuple[str, ...] = CAUSES


@dataclass(frozen=True, slots=True)
class AssessConfig:
    """Thresholds of the state-evaluation rules.

    Attributes:
        vm_min_pu: lowest normal bus voltage, per unit.
        vm_max_pu: highest normal bus voltage, per unit.
        vm_tol_pu: band tolerance, p.u. (a PV bus held exactly at 1.05 is in band; the same
            1e-6 as the power-flow results and the env).
        loading_max_percent: a branch above this loading (% of rating) is overloaded.
        rtt_anomaly_ms: a device RTT at or above this is a cyber anomaly, ms (normal WAN
            RTT is 10-30 ms, a flooded link 125-165 ms; DNP3.md §C.5).
        detector_threshold: detector probability at or above which the state is abnormal.
    """

    vm_min_pu: float = 0.95
    vm_max_pu: float = 1.05
    vm_tol_pu: float = VM_TOL_PU
    loading_max_percent: float = 100.0
    rtt_anomaly_ms: float = 100.0
    detector_threshold: float = 0.5

    def __post_init__(self) -> None:
        if not 0.0 < self.vm_min_pu < self.vm_max_pu:
            msg = f"need 0 < vm_min_pu < vm_max_pu, got {self.vm_min_pu}, {self.vm_max_pu}"
            raise InputError(msg)
        if self.loading_max_percent <= 0 or self.rtt_anomaly_ms <= 0:
            raise InputError("loading_max_percent and rtt_anomaly_ms must be > 0")
        if not 0.0 < self.detector_threshold <= 1.0:
            msg = f"detector_threshold must be in (0, 1], got {self.detector_threshold}"
            raise InputError(msg)

    @property
    def band(self) -> VoltageBand:
        """The normal voltage band: ``[vm_min_pu, vm_max_pu]`` with ``vm_tol_pu``."""
        return VoltageBand(self.vm_min_pu, self.vm_max_pu, self.vm_tol_pu)


@dataclass(frozen=True, slots=True, eq=False)
class StepEvidence:
    """Everything state evaluation sees at one step.

    Attributes:
        hour: hour of the day (0..23) or the step index.
        bus_numbers: (n_bus,) 1-based bus numbers.
        vm_pu: (n_bus,) bus voltage magnitudes, per unit.
        branch_names: (n_branch,) branch names.
        loading_percent: (n_branch,) branch loadings, % of rating.
        converged: False when the AC power flow diverged.
        ids_alerts: one ``(sid, msg)`` pair per IDS alert raised this step.
        device_timed_out: device → True when its last poll/command timed out.
        device_rtt_ms: device → RTT of its last transaction, ms.
        unreachable_controllers: controllers known to be uncontrollable this step.
        outaged_elements: elements out of service (topology change), e.g. ``"trafo 3-24"``.
        detector_probability: the online detector's probability that the hour is abnormal, if
            run.
        detector_cause: the online detector's four-way cause (``DISTURBANCE_CLASSES``), if run.
        rank_before: RID controllability rank with every controller, if known.
        rank_after: RID rank without the unreachable controllers, if known.
    """

    hour: int
    bus_numbers: tuple[int, ...]
    vm_pu: npt.NDArray[np.float64]
    branch_names: tuple[str, ...]
    loading_percent: npt.NDArray[np.float64]
    converged: bool = True
    ids_alerts: tuple[tuple[int, str], ...] = ()
    device_timed_out: Mapping[str, bool] = field(default_factory=dict)
    device_rtt_ms: Mapping[str, float] = field(default_factory=dict)
    unreachable_controllers: tuple[str, ...] = ()
    outaged_elements: tuple[str, ...] = ()
    detector_probability: float | None = None
    detector_cause: str | None = None
    rank_before: int | None = None
    rank_after: int | None = None


@dataclass(frozen=True, slots=True)
class AlertSummary:
    """IDS alerts of one rule at one step: ``sid``, ``msg`` and how many fired."""

    sid: int
    msg: str
    count: int


@dataclass(frozen=True, slots=True)
class StateAssessment:
    """The verdict on one step (see the module docstring for the rules).

    Attributes:
        hour: the step's hour.
        status: ``"normal"`` or ``"abnormal"``.
        disturbance: ``"none"``, ``"cyber"``, ``"physical"`` or ``"cyber_physical"``.
        cyber_evidence: True if any cyber rule fired.
        physical_evidence: True if any physical rule fired.
        violated_buses: ``(bus_number, vm_pu)`` of every bus outside the band.
        overloaded_branches: ``(name, loading_percent)`` of every overloaded branch.
        unreachable_controllers: sorted controllers that cannot be commanded.
        slow_devices: ``(device, rtt_ms)`` with an anomalous RTT (timed-out ones included).
        outaged_elements: elements out of service.
        converged: the power flow converged.
        controllability_lost: the RID rank dropped (``rank_after < rank_before``).
        rank_before: RID rank with every controller (None if unknown).
        rank_after: RID rank without the unreachable ones (None if unknown).
        alerts: alert counts per ``sid``, most frequent first.
        n_alerts: total IDS alerts.
        detector_probability: the detector's probability (None if not run).
        cause: the detector's four-way cause of the hour (None if not run): ``"none"``,
            ``"cyber"``, ``"physical"`` or ``"cyber_physical"``. Unlike ``disturbance`` (which
            rules fired) it tells an attack from a benign look-alike (congestion, a restart)
            and a heavy-load violation (cause none) from a contingency, as far as the fused
            evidence allows.
        reasons: one human-readable line per fired rule.
    """

    hour: int
    status: Literal["normal", "abnormal"]
    disturbance: DisturbanceClass
    cyber_evidence: bool
    physical_evidence: bool
    violated_buses: tuple[tuple[int, float], ...]
    overloaded_branches: tuple[tuple[str, float], ...]
    unreachable_controllers: tuple[str, ...]
    slow_devices: tuple[tuple[str, float], ...]
    outaged_elements: tuple[str, ...]
    converged: bool
    controllability_lost: bool
    rank_before: int | None
    rank_after: int | None
    alerts: tuple[AlertSummary, ...]
    n_alerts: int
    detector_probability: float | None
    reasons: tuple[str, ...]
    cause: str | None = None

    @property
    def is_abnormal(self) -> bool:
        """True when ``status == "abnormal"``."""
        return self.status == "abnormal"

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dict (for the event store, the HMI and ``--json``)."""
        return {
            "hour": self.hour,
            "status": self.status,
            "disturbance": self.disturbance,
            "cyber_evidence": self.cyber_evidence,
            "physical_evidence": self.physical_evidence,
            "violated_buses": [{"bus": b, "vm_pu": v} for b, v in self.violated_buses],
            "overloaded_branches": [
                {"branch": n, "loading_percent": p} for n, p in self.overloaded_branches
            ],
            "unreachable_controllers": list(self.unreachable_controllers),
            "slow_devices": [{"device": d, "rtt_ms": r} for d, r in self.slow_devices],
            "outaged_elements": list(self.outaged_elements),
            "converged": self.converged,
            "controllability_lost": self.controllability_lost,
            "rank_before": self.rank_before,
            "rank_after": self.rank_after,
            "alerts": [{"sid": a.sid, "msg": a.msg, "count": a.count} for a in self.alerts],
            "n_alerts": self.n_alerts,
            "detector_probability": self.detector_probability,
            "cause": self.cause,
            "reasons": list(self.reasons),
        }


def _check(ev: StepEvidence) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float64]]:
    vm = np.asarray(ev.vm_pu, dtype=np.float64).reshape(-1)
    loading = np.asarray(ev.loading_percent, dtype=np.float64).reshape(-1)
    if vm.size != len(ev.bus_numbers):
        msg = f"{vm.size} bus voltages for {len(ev.bus_numbers)} bus numbers"
        raise InputError(msg)
    if loading.size != len(ev.branch_names):
        msg = f"{loading.size} branch loadings for {len(ev.branch_names)} branch names"
        raise InputError(msg)
    if ev.converged and not (np.all(np.isfinite(vm)) and np.all(np.isfinite(loading))):
        raise InputError("a converged step has NaN or infinite voltages/loadings")
    p = ev.detector_probability
    if p is not None and not (math.isfinite(p) and 0.0 <= p <= 1.0):
        msg = f"detector probability must be in [0, 1], got {p}"
        raise InputError(msg)
    if ev.detector_cause is not None and ev.detector_cause not in DISTURBANCE_CLASSES:
        msg = f"detector cause {ev.detector_cause!r} is not one of {DISTURBANCE_CLASSES}"
        raise InputError(msg)
    if (ev.rank_before is None) != (ev.rank_after is None):
        raise InputError("give both RID ranks (rank_before, rank_after) or neither")
    return vm, loading


def assess_step(evidence: StepEvidence, config: AssessConfig | None = None) -> StateAssessment:
    """Evaluate one step with the rules of the module docstring.

    Args:
        evidence: the step's cyber and physical evidence.
        config: rule thresholds; default :class:`AssessConfig()`.

    Returns:
        The frozen :class:`StateAssessment`.
    """
    cfg = config or AssessConfig()
    ev = evidence
    vm, loading = _check(ev)
    reasons: list[str] = []

    # physical evidence
    violated: tuple[tuple[int, float], ...] = ()
    overloaded: tuple[tuple[str, float], ...] = ()
    if ev.converged:
        bad_v = np.flatnonzero(cfg.band.violated(vm))
        violated = tuple((int(ev.bus_numbers[i]), float(vm[i])) for i in bad_v)
        bad_b = np.flatnonzero(loading > cfg.loading_max_percent)
        overloaded = tuple((ev.branch_names[i], float(loading[i])) for i in bad_b)
    else:
        reasons.append("power flow diverged")
    if violated:
        worst = max(violated, key=lambda bv: abs(bv[1] - 1.0))
        reasons.append(
            f"{len(violated)} bus voltage(s) outside [{cfg.vm_min_pu}, {cfg.vm_max_pu}] pu"
            f" (worst bus {worst[0]}: {worst[1]:.3f} pu)"
        )
    if overloaded:
        worst_b = max(overloaded, key=lambda nb: nb[1])
        reasons.append(
            f"{len(overloaded)} branch(es) above {cfg.loading_max_percent:g} %"
            f" (worst {worst_b[0]}: {worst_b[1]:.1f} %)"
        )
    outaged = tuple(ev.outaged_elements)
    if outaged:
        reasons.append(f"topology change: {', '.join(outaged)} out of service")
    physical = bool(violated or overloaded or outaged or not ev.converged)

    # cyber evidence
    counts = Counter(ev.ids_alerts)
    alerts = tuple(
        AlertSummary(int(sid), msg, n)
        for (sid, msg), n in sorted(counts.items(), key=lambda kv: (-kv[1], kv[0][0]))
    )
    n_alerts = len(ev.ids_alerts)
    if n_alerts:
        reasons.append(
            f"{n_alerts} IDS alert(s): "
            + "; ".join(f"[{a.sid}] {a.msg} x{a.count}" for a in alerts)
        )
    timed_out = sorted(d for d, t in ev.device_timed_out.items() if t)
    if timed_out:
        reasons.append(f"timed out: {', '.join(timed_out)}")
    slow = tuple(
        (d, float(r)) for d, r in sorted(ev.device_rtt_ms.items()) if r >= cfg.rtt_anomaly_ms
    )
    slow_only = [f"{d} ({r:.0f} ms)" for d, r in slow if d not in timed_out]
    if slow_only:
        reasons.append(f"RTT >= {cfg.rtt_anomaly_ms:g} ms: {', '.join(slow_only)}")
    unreachable = tuple(sorted(set(ev.unreachable_controllers) | set(timed_out)))
    if unreachable:
        reasons.append(f"unreachable controllers: {', '.join(unreachable)}")
    cyber = bool(n_alerts or timed_out or slow or unreachable)

    # consequences
    lost = (
        ev.rank_before is not None and ev.rank_after is not None and ev.rank_after < ev.rank_before
    )
    if lost:
        reasons.append(f"controllability lost: RID rank {ev.rank_before} -> {ev.rank_after}")

    p = ev.detector_probability
    detector_alarm = p is not None and p >= cfg.detector_threshold
    disturbance: DisturbanceClass
    if cyber and physical:
        disturbance = "cyber_physical"
    elif cyber:
        disturbance = "cyber"
    elif physical:
        disturbance = "physical"
    else:
        disturbance = "none"
    if detector_alarm:
        line = f"detector probability {p:.3f} >= {cfg.detector_threshold:g}"
        if ev.detector_cause is not None:
            line += f", cause {ev.detector_cause}"
        elif disturbance == "none":
            line += " with no rule evidence: disturbance type undetermined"
        reasons.append(line)
    abnormal = cyber or physical or detector_alarm
    return StateAssessment(
        hour=int(ev.hour),
        status="abnormal" if abnormal else "normal",
        disturbance=disturbance,
        cyber_evidence=cyber,
        physical_evidence=physical,
        violated_buses=violated,
        overloaded_branches=overloaded,
        unreachable_controllers=unreachable,
        slow_devices=slow,
        outaged_elements=outaged,
        converged=bool(ev.converged),
        controllability_lost=bool(lost),
        rank_before=ev.rank_before,
        rank_after=ev.rank_after,
        alerts=alerts,
        n_alerts=n_alerts,
        detector_probability=None if p is None else float(p),
        reasons=tuple(reasons),
        cause=ev.detector_cause,
    )


def bench_assess(n_bus: int = 24, n_branch: int = 38, *, repeats: int = 2000) -> float:
    """Mean µs per :func:`assess_step` on a 24-bus-sized abnormal step.

    The step has three violated buses, one overloaded branch, one timed-out device, a slow
    one, five IDS alerts, an outage, a detector probability and RID ranks (benchmark only;
    tests never assert time).
    """
    rng = np.random.default_rng(0)
    vm = rng.normal(1.0, 0.01, n_bus)
    vm[:3] = 0.93
    loading = rng.uniform(20.0, 80.0, n_branch)
    loading[0] = 112.0
    ev = StepEvidence(
        hour=12,
        bus_numbers=tuple(range(1, n_bus + 1)),
        vm_pu=vm,
        branch_names=tuple(f"line {k}" for k in range(n_branch)),
        loading_percent=loading,
        ids_alerts=((5000001, "TCP SYN flood attack detected"),) * 5,
        device_timed_out={"Battery 1": True, "Battery 2": False, "Capacitor 1": False},
        device_rtt_ms={"Battery 1": 5000.0, "Battery 2": 140.0, "Capacitor 1": 15.0},
        outaged_elements=("trafo 3-24",),
        detector_probability=0.9,
        rank_before=6,
        rank_after=5,
    )
    assess_step(ev)
    t0 = time.perf_counter()
    for _ in range(repeats):
        assess_step(ev)
    us = (time.perf_counter() - t0) / repeats * 1e6
    logger.debug("assess_step: %.1f us per step", us)
    return float(us)
