"""The engine's hour decision: the case's trained policy, refined, kept only where it is best.

Every hour the estimate converged, :class:`HourDecider` makes up to three candidate plans on
the control centre's own model (:class:`~gridresponder.respond.model.GridModel`, at the
hour's estimated operating point) and keeps the one with the lowest predicted objective
(:meth:`GreedyPlanner.cost`: band excess first, then losses, switching and battery use):

1. ``pretrained`` — the case's one trained policy (``agents/pretrained/<case>.zip``) on the
   observation built from what arrived over the wire (:meth:`policy_observation`);
2. ``pretrained+greedy`` — the greedy planner's coordinate search started from (1);
3. ``greedy`` — the greedy planner from the reported settings.

With ``policy="greedy"`` only (3) is made (``auto``: ``pretrained`` where the case ships a
policy, else ``greedy``). The candidate kept is the hour's
``policy_used``. Ties keep the earlier candidate (the policy's own plan first).

The observation (the env's, :mod:`gridresponder.cases.observation`): the *estimated* bus
voltages, the device settings and SoC as reported, the hour, and, when the policy observes
them, per device reachability (its last poll answered), RTT and the age of its values as
the master holds them (all from the hour's journaled poll, so a resumed hour sees what the
first attempt saw), and the breaker status of every branch.
"""

from __future__ import annotations

import math
from collections.abc import Collection, Mapping
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import numpy.typing as npt

from gridresponder.cases import Case
from gridresponder.cases.observation import ObservationLayout
from gridresponder.errors import InputError
from gridresponder.policy import LoadedPolicy
from gridresponder.policy.loaded import case_policy_path
from gridresponder.respond.plan import GreedyPlanner
from gridresponder.respond.reading import CyberReading, GridReading, settings_of, with_settings

#: Engine policies (``run --policy``): ``auto`` is ``pretrained`` where the case ships a
#: policy, else ``greedy``.
ENGINE_POLICIES = ("auto", "pretrained", "greedy")


def engine_policy_path(case_name: str, policy: str) -> Path | None:
    """The trained policy file ``policy`` means for the case (None: the planner alone).

    Raises:
        InputError: an unknown policy, or ``pretrained`` where the case ships none.
    """
    if policy not in ENGINE_POLICIES:
        known = ", ".join(ENGINE_POLICIES)
        raise InputError(f"unknown engine policy {policy!r} (known: {known})")
    if policy == "greedy":
        return None
    path = case_policy_path(case_name)
    if path is None and policy == "pretrained":
        msg = f"no trained policy is shipped for case {case_name}: use --policy greedy or auto"
        raise InputError(msg)
    return path


@dataclass(frozen=True, slots=True)
class HourDecision:
    """The hour's chosen changes and where they came from.

    Attributes:
        changes: device → new setting (capacitor 0/1, tap position, battery MW), only the
            devices that change.
        policy: ``pretrained``, ``pretrained+greedy`` or ``greedy``.
        predicted_cost: the planner's objective of the chosen settings (lower is better).
    """

    changes: Mapping[str, float]
    policy: str
    predicted_cost: float


class HourDecider:
    """Candidate plans per hour, best by predicted objective (module docstring).

    Args:
        case: the case.
        planner: the greedy planner (its model holds the hour's operating point).
        policy: the case's trained policy, or None (greedy only).
    """

    def __init__(self, case: Case, planner: GreedyPlanner, policy: LoadedPolicy | None) -> None:
        self.case = case
        self.planner = planner
        self.policy = policy
        self._layout: ObservationLayout | None = None if policy is None else policy.obs_layout(case)

    def policy_observation(
        self,
        hour: int,
        vm_pu: npt.NDArray[np.float64],
        grid: GridReading,
        cyber: CyberReading,
    ) -> npt.NDArray[np.float32]:
        """The trained policy's observation from what arrived (module docstring).

        Args:
            hour: the hour the decision controls, 0..23.
            vm_pu: (n_bus,) estimated voltages, p.u. (NaN entries read as 1.0).
            grid: the hour's physical reading.
            cyber: the hour's cyber reading.
        """
        assert self._layout is not None
        lay, c, names = self._layout, self.case, self.case.devices.names
        vm = np.where(np.isfinite(vm_pu), vm_pu, 1.0)
        s = grid.settings
        comms = {}
        if lay.comms:
            comms = {
                "reachable": [0.0 if cyber.device_timed_out.get(n, False) else 1.0 for n in names],
                "rtt_ms": [cyber.device_rtt_ms.get(n, math.inf) for n in names],
                "age_s": [cyber.device_age_s.get(n, math.inf) for n in names],
            }
        topo = {"open_branches": grid.open_branches, "case": c} if lay.topology else {}
        return lay.build(
            vm, [int(x) for x in s.cap_on], list(s.tap_pos),
            [o.tap_min for o in c.oltcs], [o.tap_max for o in c.oltcs],
            list(grid.soc), float(hour), **comms, **topo,  # type: ignore[arg-type]
        )  # fmt: skip

    def decide(
        self,
        hour: int,
        vm_pu: npt.NDArray[np.float64],
        grid: GridReading,
        cyber: CyberReading,
        free: Collection[str],
    ) -> HourDecision:
        """The hour's best candidate plan for the ``free`` devices (module docstring)."""
        c, planner, current = self.case, self.planner, grid.settings
        base = settings_of(c, current)
        cands: list[tuple[str, dict[str, float]]] = []
        if self.policy is not None:
            obs = self.policy_observation(hour, vm_pu, grid, cyber)
            reachable = {n: n in free for n in c.devices.names}
            proposal = self.policy.act(obs, base, reachable)
            mine = {n: v for n, v in proposal.items() if n in free}
            mine = _clip_batteries(c, mine, planner.battery_limits(grid.soc))
            cands.append(("pretrained", mine))
            start = with_settings(c, current, mine)
            refined = planner.plan(current, grid.soc, free, start=start)
            # plan() names only what differs from ``current``: a policy change the search
            # undid is back at its current value
            undone = {n: base[n] for n in mine if n not in refined}
            cands.append(("pretrained+greedy", {**undone, **refined}))
        cands.append(("greedy", planner.plan(current, grid.soc, free)))
        best: HourDecision | None = None
        for name, changes in cands:
            cost = planner.cost(current, with_settings(c, current, changes))
            if best is None or cost < best.predicted_cost - 1e-12:
                real = {
                    n: v for n, v in changes.items() if not math.isclose(v, base[n], abs_tol=1e-9)
                }
                best = HourDecision(real, name, cost)
        assert best is not None
        return best


def _clip_batteries(
    case: Case, changes: Mapping[str, float], limits: Mapping[str, tuple[float, float]]
) -> dict[str, float]:
    """``changes`` with battery set-points inside what the reported SoC allows this hour."""
    out = dict(changes)
    for name, (lo, hi) in limits.items():
        if name in out:
            out[name] = min(max(out[name], lo), hi)
    return out
