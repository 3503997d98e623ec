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
policy, else ``greedy``). With ``policy="agent"`` no search runs: the candidates are (1) and
``hold`` (every device stays), so the hour costs one policy forward pass and one predicted
power flow per candidate, and a plan the model predicts to be worse than doing nothing is
never sent. The candidate kept is the hour's ``policy_used``. Ties keep the earlier candidate
(the policy's own plan first).

The policy is the case's shipped one (``agents/pretrained/<case>.zip``) or, with ``model``, a
trained model of the user's own (a ``.zip`` or a run folder: ``gridresponder train --out``).

The observation (the env's, :mod:`gridresponder.cases.observation`): the *estimated* bus
voltages, the device settings and SoC as reported, the hour, and, when the policy observes
them, per device reachability (its last poll answered), RTT in the terms of the DoS channel
the policies trained on (its healthy RTT, or its timeout for a poll that timed out: the
wire's own RTTs, sub-millisecond on loopback and tens of ms on the simulated network, are a
distribution the policy never saw, and live and simulated runs must decide alike), the age
of its values in whole hours as in training (0 when this poll answered, else 1 + the run of
earlier hours the engine found it unreachable: its hour records, which a resumed run
restores; the wire's own ages are wall-clock seconds in live mode), and the breaker status
of every branch.
"""

from __future__ import annotations

import math
from collections.abc import Collection, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import numpy.typing as npt

from gridresponder.cases import Case
from gridresponder.cases.observation import ObservationLayout
from gridresponder.cases.registry import is_spec_file
from gridresponder.cyber.channel import DosChannel
from gridresponder.errors import InputError
from gridresponder.policy import LoadedPolicy, load_policy
from gridresponder.policy.loaded import case_policy_path
from gridresponder.respond.plan import GreedyPlanner
from gridresponder.respond.reading import CyberReading, GridReading, settings_of, with_settings

#: The channel the case policies were trained on: its RTTs are what the policy knows (a
#: healthy transaction's and the timeout), so the engine reports a poll to it in those terms.
_TRAINED = DosChannel()

_S_PER_H = 3600.0

#: Engine policies (``run --policy``): ``auto`` is ``pretrained`` where a policy is at hand
#: (the case ships one, or ``--model`` names one), else ``greedy``; ``agent`` is the policy
#: without the search (module docstring).
ENGINE_POLICIES = ("auto", "pretrained", "agent", "greedy")


def engine_policy_path(case_name: str, policy: str, model: str = "") -> Path | None:
    """The trained policy file ``policy`` means for the case (None: the planner alone).

    Args:
        case_name: the case: a shipped name or a spec file's path.
        policy: one of :data:`ENGINE_POLICIES`.
        model: a model ``.zip`` or run folder to use instead of the case's shipped policy
            ("": the shipped one).

    Raises:
        InputError: an unknown policy; ``model`` with ``greedy``; a ``model`` that is not a
            file; ``pretrained`` or ``agent`` where no policy is at hand.
    """
    if policy not in ENGINE_POLICIES:
        known = ", ".join(ENGINE_POLICIES)
        raise InputError(f"unknown engine policy {policy!r} (known: {known})")
    if model and policy == "greedy":
        raise InputError("--model names a trained policy, which --policy greedy never uses")
    if policy == "greedy":
        return None
    if model:
        given = Path(model) / "model.zip" if Path(model).is_dir() else Path(model)
        if not given.is_file():
            raise InputError(f"model file not found: {given}")
        return given
    path = None if is_spec_file(case_name) else case_policy_path(case_name)  # a file ships none
    if path is None and policy in ("pretrained", "agent"):
        msg = (f"no trained policy is shipped for case {case_name}: give --model, or use "
               "--policy greedy or auto")  # fmt: skip
        raise InputError(msg)
    return path


def check_engine_policy(case: Case, policy: str, model: str = "", *, given: str = "") -> None:
    """Fail now if ``policy`` and ``model`` cannot drive the engine on ``case``.

    Loads the policy (about a second) and checks it acts on ``case``'s devices and buses.
    ``given`` is the case as the user named it (a spec file's path; "": ``case.name``), as
    the engine will look its policy up.

    Raises:
        InputError: as :func:`engine_policy_path`, or a model for another case or an
            unreadable one.
    """
    path = engine_policy_path(given or case.name, policy, model)
    if path is not None:
        load_policy(path).obs_layout(case)


@dataclass(frozen=True, slots=True)
class HourDecision:
    """The hour's chosen changes and where they came from.

    Attributes:
        changes: device → new setting (capacitor 0/1, tap position, battery MW), only the
            devices that change.
        policy: ``pretrained``, ``pretrained+greedy``, ``greedy`` or ``hold``.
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
        search: run the greedy search (candidates 2 and 3); False: the policy's plan against
            ``hold`` only (``policy="agent"``).

    Raises:
        InputError: ``search=False`` without a policy.
    """

    def __init__(
        self,
        case: Case,
        planner: GreedyPlanner,
        policy: LoadedPolicy | None,
        *,
        search: bool = True,
    ) -> None:
        if policy is None and not search:
            raise InputError("an engine without the greedy search needs a trained policy")
        self.case = case
        self.planner = planner
        self.policy = policy
        self.search = search
        self._layout: ObservationLayout | None = None if policy is None else policy.obs_layout(case)

    def policy_observation(
        self,
        hour: int,
        vm_pu: npt.NDArray[np.float64],
        grid: GridReading,
        cyber: CyberReading,
        history: Sequence[Collection[str]] = (),
    ) -> npt.NDArray[np.float32]:
        """The trained policy's observation from what arrived (module docstring).

        Args:
            hour: the hour the decision controls, 0..23.
            vm_pu: (n_bus,) estimated voltages, p.u. (NaN entries read as 1.0).
            grid: the hour's physical reading.
            cyber: the hour's cyber reading.
            history: the devices found unreachable in each earlier hour of the day, in order
                (the engine's hour records): a device that timed out now has values as old
                as its run of unreachable hours plus this one.
        """
        assert self._layout is not None
        lay, c, names = self._layout, self.case, self.case.devices.names
        vm = np.where(np.isfinite(vm_pu), vm_pu, 1.0)
        s = grid.settings
        comms = {}
        if lay.comms:
            down = [cyber.device_timed_out.get(n, True) for n in names]
            comms = {
                "reachable": [0.0 if d else 1.0 for d in down],
                "rtt_ms": [_TRAINED.timeout_ms if d else _TRAINED.rtt_ms for d in down],
                "age_s": [
                    _S_PER_H * _hours_down(n, history) if d else 0.0
                    for n, d in zip(names, down, strict=True)
                ],  # fmt: skip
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
        history: Sequence[Collection[str]] = (),
    ) -> HourDecision:
        """The hour's best candidate plan for the ``free`` devices (module docstring).

        ``history``: as :meth:`policy_observation`'s.
        """
        c, planner, current = self.case, self.planner, grid.settings
        base = settings_of(c, current)
        cands: list[tuple[str, dict[str, float]]] = []
        if self.policy is not None:
            obs = self.policy_observation(hour, vm_pu, grid, cyber, history)
            reachable = {n: n in free for n in c.devices.names}
            proposal = self.policy.act(obs, base, reachable)
            mine = {n: v for n, v in proposal.items() if n in free}
            mine = _clip_batteries(c, mine, planner.battery_limits(grid.soc))
            cands.append(("pretrained", mine))
            if not self.search:
                cands.append(("hold", {}))
            else:
                start = with_settings(c, current, mine)
                refined = planner.plan(current, grid.soc, free, start=start)
                # plan() names only what differs from ``current``: a policy change the search
                # undid is back at its current value
                undone = {n: base[n] for n in mine if n not in refined}
                cands.append(("pretrained+greedy", {**undone, **refined}))
        if self.search:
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


def _hours_down(name: str, history: Sequence[Collection[str]]) -> int:
    """Hours ``name``'s values have aged if it timed out now: 1 + its run of earlier ones."""
    run = 0
    for down in reversed(history):
        if name not in down:
            break
        run += 1
    return run + 1


def _clip_batteries(
    case: Case, changes: Mapping[str, float], limits: Mapping[str, tuple[float, float]]
) -> dict[str, float]:
    """``changes`` with battery set-points inside what the reported SoC allows this hour."""
    out = dict(changes)
    for name, (lo, hi) in limits.items():
        if name in out:
            out[name] = min(max(out[name], lo), hi)
    return out
