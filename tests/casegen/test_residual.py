"""Step 3c: reactors where the greedy search leaves a bus above the band (casegen.residual)."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from gridresponder.casegen import placement as pl
from gridresponder.casegen import residual as rs
from gridresponder.cases.registry import case_from_spec
from gridresponder.cases.scenarios import get_scenario
from gridresponder.cases.spec import CapacitorSpec, CaseSpec, ProfileSpec
from gridresponder.grid.powerflow import PowerFlow

#: case14 with every generator held at 1.065 pu: at light load its load buses run high
GENS = ((1, 1.065), (2, 1.065), (3, 1.065), (6, 1.065), (8, 1.065))
BARE = CaseSpec(name="case14", base="case14", vm_setpoints=GENS, profile=ProfileSpec(0.4, 0.8, 0.0))
#: one capacitor, which a search at high voltage leaves off
SPEC = replace(BARE, capacitors=(CapacitorSpec("Capacitor 14", 14, 10.0),))
DAY = 4
KW = {"q_max_mvar": 50.0, "probe_mvar": 10.0}


@pytest.fixture(scope="module")
def normal():  # type: ignore[no-untyped-def]
    return get_scenario("case14", "normal")


def test_the_residual_is_the_excess_the_search_leaves_off_the_generators(normal) -> None:  # type: ignore[no-untyped-def]
    res = rs.greedy_residual(SPEC, (DAY,), normal)
    case = case_from_spec(SPEC)
    pos = {int(b): k for k, b in enumerate(case.bus_numbers)}
    regulated = [pos[b] for b, _ in GENS]
    assert res.days == (DAY,)
    assert (res.excess_pu[regulated] == 0).all() and res.excess_pu.max() > 0.005
    high = res.excess_pu > 0
    assert (res.when[high, 0] == DAY).all() and (res.when[~high] == -1).all()
    # independently: the search keeps the capacitor off, so the hours are the no-control
    # hours, solved by placement's own power flows (excess above the band: margin 0)
    nc = pl.no_control(case, (DAY,), normal, 0.0)
    free = np.ones(case.n_bus, dtype=bool)
    free[regulated] = False
    np.testing.assert_allclose(res.excess_pu[free], nc.excess_pu[free], atol=1e-6)  # band tol
    # and the hour of each bus's largest excess is an hour where the solve gives that excess
    k = int(np.argmax(res.excess_pu))
    sp = pl.hour_setpoints(case, DAY, int(res.when[k, 1]), normal)
    vm = PowerFlow(case).solve(sp).vm_pu
    assert vm[k] - case.spec.band.vm_max_pu == pytest.approx(res.excess_pu[k], abs=1e-9)


def test_its_reactors_sit_where_it_leaves_a_bus_high_and_pull_it_down(normal) -> None:  # type: ignore[no-untyped-def]
    placed = rs.residual_reactors(BARE, SPEC, (DAY,), 2, scenario=normal, **KW)
    reactors = placed.reactors
    assert 1 <= len(reactors) <= 2 and placed.excess_pu > 0.005 and placed.probed[0] == DAY
    assert all(r.q_mvar < 0 and r.name == f"Reactor {r.bus}" for r in reactors)
    before = rs.greedy_residual(SPEC, (DAY,), normal)
    case = case_from_spec(SPEC)
    pos = {int(b): k for k, b in enumerate(case.bus_numbers)}
    assert all(before.excess_pu[pos[r.bus]] > 0 for r in reactors)
    after = rs.greedy_residual(replace(SPEC, capacitors=SPEC.capacitors + reactors), (DAY,), normal)
    assert after.excess_pu.max() < before.excess_pu.max() - 0.005
    # a bus that has a reactor gets no second one: a token reactor at the highest bus moves
    # the search's residual by nothing, and the next reactors go elsewhere
    top = int(case.bus_numbers[int(np.argmax(before.excess_pu))])
    token = CapacitorSpec(f"Reactor {top}", top, -0.01)
    again = rs.residual_reactors(
        BARE, replace(SPEC, capacitors=(*SPEC.capacitors, token)), (DAY,), 2, scenario=normal,
        **KW,
    )  # fmt: skip
    assert again.reactors and top not in {r.bus for r in again.reactors}


def test_no_reactor_left_to_place_runs_no_search(normal, monkeypatch) -> None:  # type: ignore[no-untyped-def]
    def boom(*_a: object, **_k: object) -> None:
        raise AssertionError("searched")

    monkeypatch.setattr(rs, "greedy_residual", boom)
    assert rs.residual_reactors(BARE, SPEC, (DAY,), 0, scenario=normal, **KW).reactors == ()


def test_an_hour_that_diverges_without_the_devices_places_nothing(normal, monkeypatch) -> None:  # type: ignore[no-untyped-def]
    from gridresponder.errors import InputError

    def diverges(*_a: object, **_k: object) -> None:
        raise InputError("case14: the probed no-control hour diverges")

    monkeypatch.setattr(pl, "dv_dq", diverges)
    assert rs.residual_reactors(BARE, SPEC, (DAY,), 2, scenario=normal, **KW).reactors == ()
