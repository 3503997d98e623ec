"""Step 3c of ``cases generate``: reactors where the greedy search itself leaves a bus high.

Step 3b covers the buses that the no-control day takes above the band. A bus can also be
driven there by the control: the capacitors the search switches in for the rest of the grid
lift an unloaded stub that no tap or capacitor can pull back down (case300's bus 186, a 66 kV
stub with a constant-Q negative load, peaks at 1.042 pu with no control and at 1.056 under the
greedy search). So, with the round's devices placed, the greedy search (a yardstick that sees
the true state) runs the **tune** days, and the buses without a generator that it leaves above
the band get reactors by the same dV/dQ cover, sized to that excess, at the hour of the
largest one. The check days stay unseen: the feasibility check that follows is still measured
on days no step placed by.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from gridresponder.agents.yardsticks import make_yardstick
from gridresponder.casegen import placement as pl
from gridresponder.cases.calendar import HOURS
from gridresponder.cases.registry import case_from_spec
from gridresponder.cases.scenarios import Scenario
from gridresponder.cases.spec import CapacitorSpec, CaseSpec
from gridresponder.env.voltvar import VoltVarEnv
from gridresponder.errors import InputError

log = logging.getLogger(__name__)


@dataclass(frozen=True, slots=True)
class GreedyResidual:
    """What the greedy search leaves above the band on some days, at the buses no generator holds.

    Attributes:
        days: the days searched.
        excess_pu: (n_bus,) each bus's largest excess above the band's top, p.u. (0 where
            none, and at regulated buses).
        when: (n_bus, 2) the (day, hour) of that largest excess ((-1, -1) where none).
    """

    days: tuple[int, ...]
    excess_pu: npt.NDArray[np.float64]
    when: npt.NDArray[np.int64]


@dataclass(frozen=True, slots=True)
class ResidualReactors:
    """Step 3c's result: the reactors and the evidence they were placed by.

    Attributes:
        reactors: the new reactors (empty when none were placed).
        excess_pu: the largest excess among the buses they could go to, p.u.
        probed: the (day, hour) of that excess, where dV/dQ was probed.
    """

    reactors: tuple[CapacitorSpec, ...] = ()
    excess_pu: float = 0.0
    probed: tuple[int, int] = (-1, -1)


def greedy_residual(spec: CaseSpec, days: tuple[int, ...], scenario: Scenario) -> GreedyResidual:
    """Run the greedy search on ``days`` with ``spec``'s devices and record what it leaves."""
    case = case_from_spec(spec)
    env = VoltVarEnv(case, scenario, comms="ideal")
    greedy = make_yardstick("greedy")
    regulated = pl.regulated_buses(case)
    free = np.array([int(b) not in regulated for b in case.bus_numbers])
    band = case.spec.band
    excess = np.zeros(case.n_bus)
    when = np.full((case.n_bus, 2), -1, dtype=np.int64)
    for day in days:
        obs, _ = env.reset(seed=day, options={"day": day})
        greedy.reset(env)
        for hour in range(HOURS):
            obs, _, term, trunc, _ = env.step(greedy.act(obs, env))
            vm = env.solved_vm_pu
            if vm is not None:  # above the band as the env counts it (its tolerance)
                over = np.where(free & band.above(vm), vm - band.vm_max_pu, 0.0)
                higher = over > excess
                excess[higher] = over[higher]
                when[higher] = (day, hour)
            if term or trunc:
                break
    return GreedyResidual(days, excess, when)


def residual_reactors(
    bare: CaseSpec,
    spec: CaseSpec,
    days: tuple[int, ...],
    n_max: int,
    *,
    q_max_mvar: float,
    probe_mvar: float,
    scenario: Scenario,
) -> ResidualReactors:
    """Step 3c: at most ``n_max`` more reactors over what the greedy search leaves on ``days``.

    The candidates are the buses without a generator or a reactor that the search leaves
    above the band; their drops per MVAr absorbed are probed at the hour of the largest such
    excess, with no devices (as step 3b's). Where that hour diverges without the devices,
    nothing is placed (logged): the step only adds to a round, it never fails one.

    Args:
        bare: the round's spec without devices (set-points applied).
        spec: the round's spec with its devices (step 3b's reactors included).
        days: the tune days.
        n_max: most reactors to add (the reactors left of ``n_reactors``).
        q_max_mvar: the largest reactor, MVAr.
        probe_mvar: the probe's size, MVAr (> 0).
        scenario: ``normal``.
    """
    if n_max <= 0:
        return ResidualReactors()
    res = greedy_residual(spec, days, scenario)
    case = case_from_spec(bare)
    have = {c.bus for c in spec.capacitors if c.q_mvar < 0}
    open_ = np.array([int(b) not in have for b in case.bus_numbers])
    need = np.where(open_, res.excess_pu, 0.0)
    cands = tuple(int(b) for k, b in enumerate(case.bus_numbers) if need[k] > 0)
    if not cands:
        return ResidualReactors()
    top = int(np.argmax(need))
    day, hour = (int(x) for x in res.when[top])
    try:
        drop = pl.dv_dq(bare, cands, pl.hour_setpoints(case, day, hour, scenario), -probe_mvar)
    except InputError as exc:
        log.warning("step 3c: %s; no reactors placed", exc)
        return ResidualReactors()
    reactors = pl.place_reactors(cands, drop, need, case.bus_numbers, n_max, q_max_mvar=q_max_mvar)
    return ResidualReactors(reactors, float(need[top]), (day, hour))
