"""Device-level aggregation, RL-space reductions and the JSON report of a case-level RID.

Split out of :mod:`gridresponder.rid.case_rid` (which builds Ψ); everything here works on
named results only.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from dataclasses import asdict
from typing import Any, TypeVar

from gridresponder.cases import Case
from gridresponder.rid.analysis import RidDelta, RidResult
from gridresponder.rid.psi import PsiMatrix
from gridresponder.rid.situation import CaseRidResult, RidSettings

T = TypeVar("T")


def _unique(items: Iterable[T]) -> tuple[T, ...]:
    return tuple(dict.fromkeys(items))


def device_roles(
    res: RidResult, device_of: Mapping[str, str]
) -> dict[str, tuple[str, ...] | tuple[tuple[str, ...], ...]]:
    """Device-level roles of a channel-level result (RID.md §2.5).

    Essential devices come in the pivot order of their first essential channel; the other
    lists follow Ψ's column order.

    Returns:
        ``essential``, ``critical``, ``redundant``, ``ineffective`` (device tuples) and
        ``groups`` (CSG of the effective channels, by device; a device with two channels
        may sit in two groups).
    """
    order = _unique(device_of[c] for c in res.controller_names)
    essential = _unique(device_of[c] for c in res.essential)
    crit = set(res.devices.critical)
    ineff_ch = set(res.ineffective)
    chans = res.devices.channels
    ineffective = tuple(d for d in order if all(c in ineff_ch for c in chans[d]))
    redundant = tuple(d for d in order if d not in essential and d not in ineffective)
    groups = _unique(
        tuple(_unique(device_of[c] for c in g if c not in ineff_ch))
        for g in res.groups
        if any(c not in ineff_ch for c in g)
    )
    return {
        "essential": essential,
        "critical": tuple(d for d in order if d in crit),
        "redundant": redundant,
        "ineffective": ineffective,
        "groups": groups,
    }


def reductions(
    n_devices: int, n_bus: int, n_branch: int, n_states: int, n_acting: int
) -> tuple[float, float]:
    """Action- and state-space reduction in percent (definitions in :class:`CaseRidResult`).

    Args:
        n_devices: devices (one action each) of the full env.
        n_bus: buses (one |V| each) of the full observation.
        n_branch: branches (one flow each) of the full observation.
        n_states: monitored states m (rows of Ψ) kept in the reduced observation.
        n_acting: acting devices (actions, and device states observed).

    Returns:
        ``(action_space_reduction_percent, state_space_reduction_percent)``.
    """
    full_obs = n_bus + n_branch + n_devices
    act = 100.0 * (1.0 - n_acting / n_devices) if n_devices else 0.0
    obs = 100.0 * (1.0 - (n_states + n_acting) / full_obs) if full_obs else 0.0
    return act, obs


def assemble(
    case: Case,
    scenario: str,
    hour: int,
    mode: str,
    settings: RidSettings,
    psi: PsiMatrix,
    res: RidResult,
    dos: RidDelta | None,
    unreachable: Sequence[str],
    severity: Sequence[float],
    state_buses: Sequence[tuple[int, ...]],
) -> CaseRidResult:
    """Build the frozen :class:`CaseRidResult` from the channel-level RID."""
    dev = psi.devices
    roles = device_roles(res, dev)
    essential = roles["essential"]
    gens = {f"Generator {b}" for b in settings.controllable_gens}
    n_devices = len(case.devices.names) + len(gens)
    n_branch = len(case.net.line) + len(case.net.trafo)
    act, obs = reductions(n_devices, case.n_bus, n_branch, len(res.state_names), len(essential))
    return CaseRidResult(
        case=case.name,
        scenario=scenario,
        hour=hour,
        mode=mode,
        settings=settings,
        psi=psi,
        result=res,
        dos=dos,
        unreachable=tuple(unreachable),
        essential=essential,  # type: ignore[arg-type]
        critical=roles["critical"],  # type: ignore[arg-type]
        redundant=roles["redundant"],  # type: ignore[arg-type]
        ineffective=roles["ineffective"],  # type: ignore[arg-type]
        groups=roles["groups"],  # type: ignore[arg-type]
        fully_controllable=res.fully_controllable,
        states=res.state_names,
        state_buses=tuple(state_buses),
        acting=essential,  # type: ignore[arg-type]
        n_devices=n_devices,
        n_bus=case.n_bus,
        n_branch=n_branch,
        action_space_reduction_percent=act,
        state_space_reduction_percent=obs,
        severity_by_hour=tuple(severity),
    )


def _dos_report(r: CaseRidResult) -> dict[str, Any]:
    out: dict[str, Any] = {"unreachable": list(r.unreachable), "lost": [], "lost_channels": []}
    d = r.dos
    if d is None:
        return out
    dev = r.psi.devices
    before = device_roles(d.before, dev)
    after = device_roles(d.after, dev)
    ess_b, ess_a = set(before["essential"]), set(after["essential"])
    crit_b, crit_a = set(before["critical"]), set(after["critical"])
    order = list(_unique(dev.values()))

    def srt(s: set[Any]) -> list[str]:
        return sorted(s, key=order.index)

    out.update(
        lost=list(_unique(dev[c] for c in d.lost)),
        lost_channels=list(d.lost),
        rank_before=d.rank_before,
        rank_after=d.rank_after,
        controllability_lost=d.controllability_lost,
        before={"essential": list(before["essential"]), "critical": list(before["critical"])},
        redundant_to_essential=srt(ess_a - ess_b),
        essential_to_critical=srt((ess_b - crit_b) & crit_a),
        newly_critical=srt(crit_a - crit_b),
    )
    return out


def case_rid_report(r: CaseRidResult) -> dict[str, Any]:
    """The JSON-ready dict of ``gridresponder rid --case ... --json`` (device names)."""
    res = r.result
    return {
        "case": r.case,
        "scenario": r.scenario,
        "hour": r.hour,
        "mode": r.mode,
        "essential": list(r.essential),
        "critical": list(r.critical),
        "redundant": list(r.redundant),
        "ineffective": list(r.ineffective),
        "groups": [list(g) for g in r.groups],
        "fully_controllable": r.fully_controllable,
        "states": list(r.states),
        "sensitivity": {
            "states": list(r.psi.state_names),
            "channels": list(r.psi.controller_names),
            "devices": [r.psi.devices[c] for c in r.psi.controller_names],
            "values": [[float(f"{v:.4g}") for v in row] for row in r.psi.psi],
        },
        "rank": res.rank,
        "acting": list(r.acting),
        "action_space_reduction_percent": round(r.action_space_reduction_percent, 2),
        "state_space_reduction_percent": round(r.state_space_reduction_percent, 2),
        "dos": _dos_report(r),
        "channels": {
            "essential": list(res.essential),
            "critical": list(res.critical),
            "ineffective": list(res.ineffective),
            "substitutes": {k: list(v) for k, v in res.substitutes.items()},
            "pivot_states": list(res.pivot_states),
        },
        "settings": {
            k: (list(v) if isinstance(v, tuple) else v) for k, v in asdict(r.settings).items()
        },
        "dimensions": {
            "devices": r.n_devices,
            "buses": r.n_bus,
            "branches": r.n_branch,
            "states": len(r.states),
            "acting": len(r.acting),
        },
        "severity_by_hour_pu": [round(s, 6) for s in r.severity_by_hour],
    }
