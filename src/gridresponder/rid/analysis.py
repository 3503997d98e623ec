"""RID by name: roles, groups, device-level roles and the DoS workflow (RID.md §6).

:func:`rid_analyze` is the entry point the env / agents / assess layers call with a labelled
Ψ; :func:`rid_after_loss` removes lost controllers (a DoS or an outage) and reports what
changed.
"""

from __future__ import annotations

import logging
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from gridresponder.rid.groups import DEFAULT_THRESHOLD, control_support_groups
from gridresponder.rid.matroid import RankOracle
from gridresponder.rid.roles import RoleResult, Tolerances, roles

logger = logging.getLogger(__name__)


def default_device(name: str) -> str:
    """Device of a channel name: the part before ``:`` (``"B1:P"`` -> ``"B1"``)."""
    return name.split(":")[0]


@dataclass(frozen=True)
class DeviceRoles:
    """Device-level roles for multi-channel devices (RID.md §2.5).

    Attributes:
        channels: device -> its channel names (column order).
        essential: devices with at least one channel in the canonical basis (sorted).
        critical: devices whose loss of ALL channels lowers the rank (sorted).
    """

    channels: dict[str, tuple[str, ...]]
    essential: tuple[str, ...]
    critical: tuple[str, ...]


@dataclass(frozen=True)
class RidResult:
    """RID of one labelled Ψ.

    Attributes:
        controller_names: the n controller (column) names.
        state_names: the m state (row) names.
        rank: numerical rank r.
        fully_controllable: ``r == m``.
        essential: canonical basis, pivot order.
        redundant: complement of ``essential`` (column order).
        critical: controllers in every basis (column order).
        ineffective: zero controllers (column order).
        substitutes: essential -> redundant substitutes.
        pivot_states: the equivalent controlled state of each essential controller.
        groups: control support groups (members and groups in column order).
        devices: device-level roles.
        mode: ``exact`` / ``practical``.
        tolerances: tolerances used.
        pivoting: ``complete`` / ``partial``.
        scaling: ``none`` / ``rows``.
        threshold: CSG threshold τ.
        roles: the index-level :class:`RoleResult`.
    """

    controller_names: tuple[str, ...]
    state_names: tuple[str, ...]
    rank: int
    fully_controllable: bool
    essential: tuple[str, ...]
    redundant: tuple[str, ...]
    critical: tuple[str, ...]
    ineffective: tuple[str, ...]
    substitutes: dict[str, tuple[str, ...]]
    pivot_states: tuple[str, ...]
    groups: tuple[tuple[str, ...], ...]
    devices: DeviceRoles
    mode: str
    tolerances: Tolerances
    pivoting: str
    scaling: str
    threshold: float
    roles: RoleResult = field(repr=False)


def _check_names(psi: NDArray[np.float64], cn: Sequence[str], sn: Sequence[str] | None) -> None:
    if psi.ndim != 2:
        raise ValueError(f"Ψ must be 2-D, got shape {psi.shape}")
    if len(cn) != psi.shape[1]:
        raise ValueError(f"{len(cn)} controller names for {psi.shape[1]} columns of Ψ")
    if len(set(cn)) != len(cn):
        raise ValueError("controller names must be unique")
    if sn is not None and len(sn) != psi.shape[0]:
        raise ValueError(f"{len(sn)} state names for {psi.shape[0]} rows of Ψ")


def _device_roles(
    res: RoleResult, names: Sequence[str], device_of: Mapping[str, str]
) -> DeviceRoles:
    channels: dict[str, list[str]] = {}
    for nm in names:
        channels.setdefault(device_of.get(nm, default_device(nm)), []).append(nm)
    pos = {nm: j for j, nm in enumerate(names)}
    ess = {names[j] for j in res.essential}
    crit = {names[j] for j in res.critical}
    oracle: RankOracle | None = None
    d_ess, d_crit = [], []
    for dev, chans in channels.items():
        if ess & set(chans):
            d_ess.append(dev)
        if len(chans) == 1:
            if chans[0] in crit:
                d_crit.append(dev)
            continue
        if not ess & set(chans):
            continue  # all channels redundant: the rest still spans (E avoids them)
        oracle = oracle or RankOracle(res.A, res.tolerances.rtol)
        keep = np.ones(len(names), dtype=bool)
        keep[[pos[c] for c in chans]] = False
        if oracle.rank(keep) < res.rank:
            d_crit.append(dev)
    return DeviceRoles(
        channels={d: tuple(c) for d, c in channels.items()},
        essential=tuple(sorted(d_ess)),
        critical=tuple(sorted(d_crit)),
    )


def rid_analyze(
    psi: NDArray[np.float64],
    controller_names: Sequence[str],
    state_names: Sequence[str] | None = None,
    *,
    mode: str = "exact",
    rtol: float | None = None,
    ztol: float | None = None,
    drop_rtol: float | None = None,
    pivoting: str = "complete",
    scaling: str = "none",
    threshold: float = DEFAULT_THRESHOLD,
    linkage: str = "single",
    signed: bool = False,
    devices: Mapping[str, str] | None = None,
) -> RidResult:
    """Roles, groups and device roles of a labelled Ψ.

    Args:
        psi: Ψ, shape (m states, n controllers), Δx = Ψ Δu.
        controller_names: n unique names (column order), e.g. ``"B1:Q"``.
        state_names: m names (row order); default ``"x0"``, ``"x1"``, ...
        mode: ``"exact"`` (default) or ``"practical"`` (AC sensitivities).
        rtol: rank tolerance override.
        ztol: zero-test override.
        drop_rtol: entry-drop override.
        pivoting: ``"complete"`` or ``"partial"``.
        scaling: ``"none"`` or ``"rows"``.
        threshold: CSG coupling threshold τ.
        linkage: CSG linkage (``single`` / ``complete`` / ``average``).
        signed: signed coupling index.
        devices: channel -> device map (default: name before ``:``).

    Returns:
        The named result.
    """
    arr = np.asarray(psi, dtype=np.float64)
    _check_names(arr, controller_names, state_names)
    cn = tuple(controller_names)
    sn = tuple(state_names) if state_names is not None else tuple(f"x{i}" for i in range(len(arr)))
    res = roles(
        arr, mode=mode, rtol=rtol, ztol=ztol, drop_rtol=drop_rtol, pivoting=pivoting,
        scaling=scaling,
    )  # fmt: skip
    tol = res.tolerances
    grp = control_support_groups(
        arr, threshold, method=linkage, signed=signed, rtol=tol.rtol, drop_rtol=tol.drop_rtol
    )
    return RidResult(
        controller_names=cn,
        state_names=sn,
        rank=res.rank,
        fully_controllable=res.fully_controllable,
        essential=tuple(cn[j] for j in res.essential),
        redundant=tuple(cn[j] for j in res.redundant),
        critical=tuple(cn[j] for j in res.critical),
        ineffective=tuple(cn[j] for j in res.ineffective),
        substitutes={cn[i]: tuple(cn[j] for j in s) for i, s in res.substitutes.items()},
        pivot_states=tuple(sn[i] for i in res.pivot_states),
        groups=tuple(tuple(cn[j] for j in g) for g in grp),
        devices=_device_roles(res, cn, devices or {}),
        mode=res.mode,
        tolerances=tol,
        pivoting=pivoting,
        scaling=scaling,
        threshold=threshold,
        roles=res,
    )


@dataclass(frozen=True)
class RidDelta:
    """What a loss of controllers changed (RID.md §6, DoS workflow).

    Attributes:
        lost: the lost channel names (device names expanded).
        before: RID with every controller.
        after: RID without the lost controllers.
        rank_before: r before.
        rank_after: r after.
        controllability_lost: ``rank_after < rank_before``.
        redundant_to_essential: redundant before, essential after.
        essential_to_critical: essential but not critical before, critical after.
        newly_critical: critical after but not before (any previous role).
    """

    lost: tuple[str, ...]
    before: RidResult
    after: RidResult
    rank_before: int
    rank_after: int
    controllability_lost: bool
    redundant_to_essential: tuple[str, ...]
    essential_to_critical: tuple[str, ...]
    newly_critical: tuple[str, ...]


def rid_after_loss(
    psi: NDArray[np.float64],
    controller_names: Sequence[str],
    lost: Iterable[str],
    state_names: Sequence[str] | None = None,
    *,
    devices: Mapping[str, str] | None = None,
    **kwargs: object,
) -> RidDelta:
    """Re-run RID after deleting the columns of the lost controllers.

    Args:
        psi: Ψ, shape (m, n).
        controller_names: n names.
        lost: channel names or device names (a device name removes all its channels).
        state_names: m names.
        devices: channel -> device map (default: name before ``:``).
        **kwargs: passed to :func:`rid_analyze` (mode, tolerances, scaling, ...).

    Returns:
        Before / after results and the role changes.

    Raises:
        ValueError: if a lost name is neither a channel nor a device.
    """
    arr = np.asarray(psi, dtype=np.float64)
    cn = list(controller_names)
    dev = {nm: (devices or {}).get(nm, default_device(nm)) for nm in cn}
    lost_set: set[str] = set()
    for nm in lost:
        chans = [c for c in cn if c == nm or dev[c] == nm]
        if not chans:
            raise ValueError(f"unknown controller or device {nm!r}")
        lost_set.update(chans)
    before = rid_analyze(arr, cn, state_names, devices=devices, **kwargs)  # type: ignore[arg-type]
    keep = [j for j, c in enumerate(cn) if c not in lost_set]
    after = rid_analyze(
        arr[:, keep], [cn[j] for j in keep], state_names, devices=devices, **kwargs  # type: ignore[arg-type]
    )  # fmt: skip
    red_b, ess_b, crit_b = set(before.redundant), set(before.essential), set(before.critical)
    ess_a, crit_a = set(after.essential), set(after.critical)
    order = {c: j for j, c in enumerate(cn)}

    def srt(s: set[str]) -> tuple[str, ...]:
        return tuple(sorted(s, key=order.__getitem__))

    delta = RidDelta(
        lost=srt(lost_set),
        before=before,
        after=after,
        rank_before=before.rank,
        rank_after=after.rank,
        controllability_lost=after.rank < before.rank,
        redundant_to_essential=srt(red_b & ess_a),
        essential_to_critical=srt((ess_b - crit_b) & crit_a),
        newly_critical=srt(crit_a - crit_b),
    )
    logger.info("RID after loss of %s: rank %d -> %d", delta.lost, before.rank, after.rank)
    return delta
