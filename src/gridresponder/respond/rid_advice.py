"""RID for the control centre: roles at the *estimated* operating point, without what it lost.

The engine runs RID (:func:`gridresponder.rid.situation.rid_at_point`) on a pandapower power
flow of its own model at the hour's estimated operating point, with the branches its breaker
telemetry reports open taken out, and drops the devices its master could not reach (the loss
analysis of RID.md §6). Results are cached per (open branches, unreachable devices): the
situation changes rarely, the operating point every hour.
"""

from __future__ import annotations

import logging
from collections.abc import Collection
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from gridresponder.cases import Case
from gridresponder.errors import InputError
from gridresponder.respond.estimate_types import DeviceSettings
from gridresponder.respond.model import GridModel
from gridresponder.rid.case_report import case_rid_report
from gridresponder.rid.situation import CaseRidResult, RidSettings, point_of, rid_at_point

logger = logging.getLogger(__name__)

#: A situation: the branches reported open and the devices found unreachable.
SituationKey = tuple[frozenset[tuple[str, int]], frozenset[str]]
#: Role names in the order a device takes the strongest one.
_ROLES = ("ineffective", "redundant", "essential", "critical")


@dataclass(frozen=True, slots=True)
class RidAdvice:
    """What RID tells the engine about one situation.

    Attributes:
        acting: devices RID keeps (essential, critical ⊆ essential); empty when RID failed.
        roles: device → role (``critical``, ``essential``, ``redundant``, ``ineffective``).
        sensitivity: device → largest normalised |Ψ| entry over the monitored states.
        report: the JSON-ready RID report (None when RID failed).
        fresh: computed now (False: from the cache).
    """

    acting: frozenset[str]
    roles: dict[str, str] = field(default_factory=dict)
    sensitivity: dict[str, float] = field(default_factory=dict)
    report: dict[str, Any] | None = None
    fresh: bool = False


def device_sensitivity(res: CaseRidResult) -> dict[str, float]:
    """Device → max |Ψ| over its channels and the states, each block scaled to its max."""
    psi = np.abs(np.asarray(res.psi.psi, dtype=float))
    if psi.size == 0:
        return {}
    kinds = np.array([s.kind for s in res.psi.states])
    for kind in ("v", "flow"):
        rows = kinds == kind
        scale = float(np.max(psi[rows], initial=0.0))
        if scale > 0:
            psi[rows] /= scale
    out: dict[str, float] = {}
    for j, name in enumerate(res.psi.controller_names):
        dev = res.psi.devices.get(name, name)
        out[dev] = max(out.get(dev, 0.0), float(np.max(psi[:, j], initial=0.0)))
    return out


class RidAdvisor:
    """Cached RID of the control centre's situations (see the module docstring).

    Args:
        case: the case (its ``[rid]`` modelling choices, not a scenario's).
    """

    def __init__(self, case: Case) -> None:
        self.case = case
        self.settings = RidSettings.from_spec(case.spec.rid.for_scenario(""))
        self._cache: dict[SituationKey, RidAdvice] = {}

    def entries(self) -> tuple[tuple[SituationKey, RidAdvice], ...]:
        """The cached situations and their advice (an engine resumes from them)."""
        return tuple(self._cache.items())

    def restore(self, entries: Collection[tuple[SituationKey, RidAdvice]]) -> None:
        """Cache ``entries`` (what :meth:`entries` returned, e.g. before a crash)."""
        self._cache = {key: advice for key, advice in entries}

    def advise(
        self,
        model: GridModel,
        settings: DeviceSettings,
        open_branches: Collection[tuple[str, int]],
        unreachable: Collection[str],
    ) -> RidAdvice:
        """RID now, or the cached result for the same topology and reachability."""
        key: SituationKey = (frozenset(open_branches), frozenset(unreachable))
        hit = self._cache.get(key)
        if hit is not None:
            return RidAdvice(hit.acting, hit.roles, hit.sensitivity, hit.report, fresh=False)
        advice = self._compute(model, settings, unreachable)
        self._cache[key] = advice
        return advice

    def _compute(
        self, model: GridModel, settings: DeviceSettings, unreachable: Collection[str]
    ) -> RidAdvice:
        net = model.solved_net(settings)
        if net is None:
            logger.warning("RID: the model's power flow at the estimate diverged")
            return RidAdvice(frozenset(), fresh=True)
        try:
            res = rid_at_point(
                self.case, point_of(self.case, 0, net), self.settings, unreachable, label="estimate"
            )
        except (InputError, ValueError, np.linalg.LinAlgError) as exc:
            logger.warning("RID failed at the estimate: %s", exc)
            return RidAdvice(frozenset(), fresh=True)
        roles: dict[str, str] = {}
        for role, names in zip(
            _ROLES, (res.ineffective, res.redundant, res.essential, res.critical), strict=True
        ):
            for n in names:
                roles[n] = role
        return RidAdvice(
            frozenset(res.acting),
            roles,
            device_sensitivity(res),
            case_rid_report(res),
            fresh=True,
        )
