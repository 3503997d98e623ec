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


@dataclass(frozen=True, slots=True)
class GreedyResidual:
    """What the greedy search leaves above the band on some days, at the buses no generator holds.

    Attributes:
        days: the days searched.
        excess_pu: (n_bus,) the largest excess above the band's top, p.u. (0 where none, and
            at regulated buses).
        highest: (day, hour) of the largest of them.
    """

    days: tuple[int, ...]
    excess_pu: npt.NDArray[np.float64]
    highest: tuple[int, int]


def greedy_residual(spec: CaseSpec, days: tuple[int, ...], scenario: Scenario) -> GreedyResidual:
    """Run the greedy search on ``days`` with ``spec``'s devices and record what it leaves."""
    case = case_from_spec(spec)
    env = VoltVarEnv(case, scenario, comms="ideal")
    greedy = make_yardstick("greedy")
    regulated = pl.regulated_buses(case)
    free = np.array([int(b) not in regulated for b in case.bus_numbers])
    top_pu = case.spec.band.vm_max_pu
    excess = np.zeros(case.n_bus)
    highest, highest_pu = (days[0], 0), 0.0
    for day in days:
        obs, _ = env.reset(seed=day, options={"day": day})
        greedy.reset(env)
        for hour in range(HOURS):
            obs, _, term, trunc, _ = env.step(greedy.act(obs, env))
            vm = env.solved_vm_pu
            if vm is not None:
                over = np.where(free, vm - top_pu, 0.0)
                excess = np.maximum(excess, over)
                if float(over.max()) > highest_pu:
                    highest, highest_pu = (day, hour), float(over.max())
            if term or trunc:
                break
    return GreedyResidual(days, excess, highest)


def residual_reactors(
    bare: CaseSpec,
    spec: CaseSpec,
    days: tuple[int, ...],
    n_max: int,
    *,
    q_max_mvar: float,
    probe_mvar: float,
    scenario: Scenario,
) -> tuple[CapacitorSpec, ...]:
    """Step 3c: at most ``n_max`` more reactors over what the greedy search leaves on ``days``.

    Args:
        bare: the round's spec without devices (set-points applied).
        spec: the round's spec with its devices (step 3b's reactors included).
        days: the tune days.
        n_max: most reactors to add (the reactors left of ``n_reactors``).
        q_max_mvar: the largest reactor, MVAr.
        probe_mvar: the probe's size, MVAr (> 0).
        scenario: ``normal``.

    Returns:
        The new reactors, at buses that have none yet (empty when ``n_max`` is 0 or the
        search leaves no unregulated bus above the band).
    """
    if n_max <= 0:
        return ()
    res = greedy_residual(spec, days, scenario)
    case = case_from_spec(bare)
    have = {c.bus for c in spec.capacitors if c.q_mvar < 0}
    cands = tuple(
        int(b)
        for k, b in enumerate(case.bus_numbers)
        if res.excess_pu[k] > 0 and int(b) not in have
    )
    if not cands:
        return ()
    sp = pl.hour_setpoints(case, *res.highest, scenario)
    drop = pl.dv_dq(bare, cands, sp, -probe_mvar)
    return pl.place_reactors(
        cands, drop, res.excess_pu, case.bus_numbers, n_max, q_max_mvar=q_max_mvar
    )
