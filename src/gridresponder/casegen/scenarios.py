"""Scenario files for a generated case: its worst N-1 outages and DoS on its critical devices.

* ``n1-<branch>``: the ``n_outages`` most severe line or transformer outages of the N-1
  screening (:func:`gridresponder.grid.screening.screen`) at the profile's peak load with the
  devices at neutral, among those that converge without islanding, from 06:00 to the end of
  the day.
* ``dos-<device>``: a DoS from 06:00 on each of the ``n_dos`` devices RID ranks first for the
  case's normal day (:func:`gridresponder.rid.rid_for_case`): its critical devices, then its
  essential ones in pivot order.
"""

from __future__ import annotations

import re

from gridresponder.cases import Case
from gridresponder.cases.scenarios import DeviceUnreachable, Outage, Scenario
from gridresponder.grid.screening import screen
from gridresponder.rid.case_rid import rid_for_case

#: Onset of every generated event (the morning ramp).
ONSET_HOUR = 6


def _slug(text: str) -> str:
    return re.sub(r"[^a-z0-9]+", "-", text.lower()).strip("-")


def worst_outages(case: Case, n: int) -> tuple[Scenario, ...]:
    """The ``n`` most severe branch outages at peak load, as scenarios (module docstring)."""
    results = screen(case, order=1, load_scale=case.spec.profile.load_max)
    out: list[Scenario] = []
    for r in results:
        if len(out) >= n:
            break
        (e,) = r.elements
        if not r.converged or r.islanded or e.element not in ("line", "trafo"):
            continue
        t = case.net[e.element]
        ends = ("from_bus", "to_bus") if e.element == "line" else ("hv_bus", "lv_bus")
        buses = (int(t.at[e.index, ends[0]]) + 1, int(t.at[e.index, ends[1]]) + 1)
        desc = (
            f"N-1: {e.id} out from {ONSET_HOUR:02d}:00 (screened at peak load: "
            f"{r.violated_buses} buses outside the band, {r.violation_sum_pu:.3f} pu in all)."
        )
        event = Outage(e.element, buses, start_hour=ONSET_HOUR)  # type: ignore[arg-type]
        out.append(Scenario(f"n1-{_slug(e.id)}", desc, (event,)))
    return tuple(out)


def critical_dos(case: Case, n: int) -> tuple[Scenario, ...]:
    """A DoS on each of the ``n`` devices RID ranks first (module docstring)."""
    r = rid_for_case(case, "normal")
    ranked = [*r.critical, *(d for d in r.essential if d not in r.critical)]
    devices = [d for d in ranked if d in case.devices.names][:n]
    return tuple(
        Scenario(
            f"dos-{_slug(d)}",
            f"DoS on {d}'s outstation from {ONSET_HOUR:02d}:00 (RID: "
            f"{'critical' if d in r.critical else 'essential'} at hour {r.hour}).",
            (DeviceUnreachable(d, start_hour=ONSET_HOUR),),
        )
        for d in devices
    )
