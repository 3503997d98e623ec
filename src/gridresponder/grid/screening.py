"""N-1 / N-2 contingency screening ranked by voltage-violation severity.

Every outage of a line, transformer or in-service generator (and, at order 2, every pair) is
solved with the warm-started engine at one operating point, and ranked the way the paper
picked UC1/UC2 (the most severe voltage violations): diverged or islanded first, then the sum
of per-unit band violations, the number of violated buses and of overloaded branches.
lightsim2grid's batch ``ContingencyAnalysisCPP`` covers branch outages only; generator outages
are part of the screen, so it runs on :class:`~gridresponder.grid.PowerFlow` (20–40 µs a case).
"""

from __future__ import annotations

import itertools
from collections.abc import Callable, Iterable
from dataclasses import dataclass

import numpy as np

from gridresponder.cases import Case
from gridresponder.errors import InputError
from gridresponder.grid.powerflow import PowerFlow
from gridresponder.grid.setpoints import Setpoints


@dataclass(frozen=True, slots=True)
class OutageElement:
    """One element a contingency takes out: ``id`` like ``"Line 6-7"``, ``"Gen 22"``."""

    id: str
    element: str
    index: int


@dataclass(frozen=True, slots=True)
class ContingencyResult:
    """Severity of one contingency (voltages in p.u.)."""

    id: str
    elements: tuple[OutageElement, ...]
    converged: bool
    islanded: bool
    violation_sum_pu: float
    violated_buses: int
    overloads: int
    max_loading_percent: float
    vm_min_pu: float
    vm_max_pu: float

    def sort_key(self) -> tuple[int, float, int, int, str]:
        """Most severe first (diverged or islanded, then by violation)."""
        return (
            int(self.converged),
            -self.violation_sum_pu,
            -self.violated_buses,
            -self.overloads,
            self.id,
        )

    def to_dict(self) -> dict[str, object]:
        """JSON-friendly view (NaN → null)."""

        def f(x: float) -> float | None:
            return float(x) if np.isfinite(x) else None

        return {
            "id": self.id,
            "elements": [e.id for e in self.elements],
            "converged": self.converged,
            "islanded": self.islanded,
            "violation_sum_pu": f(self.violation_sum_pu),
            "violated_buses": self.violated_buses,
            "overloads": self.overloads,
            "max_loading_percent": f(self.max_loading_percent),
            "vm_min_pu": f(self.vm_min_pu),
            "vm_max_pu": f(self.vm_max_pu),
        }


def outage_elements(case: Case) -> tuple[OutageElement, ...]:
    """Every in-service line, transformer and generator, named as in results."""
    pf_names = PowerFlow.branch_names(case)
    net = case.net
    out = []
    for (kind, idx), name in pf_names.items():
        if net[kind].in_service.at[idx]:
            out.append(OutageElement(name, kind, idx))
    for idx, row in net.gen.iterrows():
        if row.in_service:
            out.append(OutageElement(f"Gen {int(row.bus) + 1}", "gen", int(idx)))
    return tuple(out)


def parse_contingency(case: Case, cid: str) -> tuple[OutageElement, ...]:
    """Elements of a contingency id: element ids joined by ``+`` (``"Gen 22+OLTC 24-3"``).

    Raises:
        InputError: an id that names no element of the case.
    """
    by_id = {e.id.lower(): e for e in outage_elements(case)}
    parts = [p.strip().lower() for p in cid.split("+") if p.strip()]
    missing = [p for p in parts if p not in by_id]
    if not parts or missing:
        msg = (
            f"unknown contingency '{cid}' for {case.name} (ids look like "
            f"'{next(iter(by_id.values())).id}'; see 'gridresponder contingencies')"
        )
        raise InputError(msg)
    return tuple(by_id[p] for p in parts)


def base_setpoints(case: Case, load_scale: float) -> Setpoints:
    """Devices at neutral, loads and dispatch scaled by ``load_scale``.

    Raises:
        InputError: a non-positive load scale.
    """
    if not load_scale > 0:
        msg = f"load scale must be > 0, got {load_scale}"
        raise InputError(msg)
    sp = Setpoints.neutral(case)
    return sp.with_(
        load_p_mw=sp.load_p_mw * load_scale,
        load_q_mvar=sp.load_q_mvar * load_scale,
        gen_p_mw=sp.gen_p_mw * load_scale,
        sgen_p_mw=sp.sgen_p_mw * load_scale,
    )


def screen(
    case: Case,
    *,
    order: int = 1,
    load_scale: float = 1.0,
    progress: Callable[[int, int], None] | None = None,
) -> list[ContingencyResult]:
    """Solve every N-``order`` outage and return them, most severe first.

    Args:
        case: the case (devices at neutral).
        order: 1 (N-1) or 2 (N-1 and N-2 pairs).
        load_scale: multiplier on base loads and dispatch.
        progress: called with (done, total) every 64 contingencies.

    Raises:
        InputError: order outside {1, 2}.
    """
    if order not in (1, 2):
        msg = f"order must be 1 or 2, got {order}"
        raise InputError(msg)
    elements = outage_elements(case)
    combos: list[tuple[OutageElement, ...]] = [(e,) for e in elements]
    if order == 2:
        combos += list(itertools.combinations(elements, 2))
    return screen_combos(case, combos, load_scale=load_scale, progress=progress)


def screen_combos(
    case: Case,
    combos: Iterable[tuple[OutageElement, ...]],
    *,
    load_scale: float = 1.0,
    progress: Callable[[int, int], None] | None = None,
) -> list[ContingencyResult]:
    """Solve the given contingencies (the unit of work a distributed screen hands out)."""
    combos = list(combos)
    pf = PowerFlow(case, validate=False)
    base = base_setpoints(case, load_scale)
    lo, hi = case.spec.vm_min_pu, case.spec.vm_max_pu
    results = []
    for k, combo in enumerate(combos):
        sp = base.with_(outages=frozenset((e.element, e.index) for e in combo))
        r = pf.solve(sp)
        if r.converged:
            vm = r.vm_pu
            excess = np.maximum(vm - hi - 1e-6, 0) + np.maximum(lo - 1e-6 - vm, 0)
            load = r.loading_percent
            res = ContingencyResult(
                "+".join(e.id for e in combo),
                combo,
                True,
                False,
                float(excess.sum()),
                int(np.count_nonzero(excess)),
                int(np.count_nonzero(load > 100.0)),
                float(load.max()),
                float(vm.min()),
                float(vm.max()),
            )
        else:
            nan = float("nan")
            res = ContingencyResult(
                "+".join(e.id for e in combo),
                combo,
                False,
                r.islanded,
                float("inf"),
                case.n_bus,
                0,
                nan,
                nan,
                nan,
            )
        results.append(res)
        if progress is not None and (k % 64 == 63 or k == len(combos) - 1):
            progress(k + 1, len(combos))
    results.sort(key=ContingencyResult.sort_key)
    return results
