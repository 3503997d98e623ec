"""One episode's operating conditions, precomputed at reset as plain per-hour lists.

Built from :class:`gridresponder.grid.operating.DayInjections` (the one formula for the
hours' loads and dispatch, which ``DayConditions`` uses too) but laid out for the hot loop:
``load_p_mw[h]`` is a Python list the power-flow engine consumes without conversion.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from gridresponder.cases.calendar import HOURS as HOURS  # re-exported: env.day.HOURS
from gridresponder.cases.calendar import TEST_DAYS as TEST_DAYS  # re-exported: env.day
from gridresponder.cases.calendar import TRAIN_DAYS, days_of, spread_days
from gridresponder.cases.profiles import N_DAYS
from gridresponder.cases.scenarios import ResolvedScenario
from gridresponder.errors import InputError
from gridresponder.grid import Setpoints
from gridresponder.grid.operating import DayInjections

# TRAIN_DAYS (the default days to sample) and TEST_DAYS (held out, for evaluation) are the
# split of gridresponder.cases.calendar: contiguous blocks of whole weeks in each season.


@dataclass(frozen=True, slots=True)
class DayArrays:
    """Per-hour conditions of one day (index = hour 0..23).

    Attributes:
        day: day of the year.
        load_p_mw: (24, n_load) active demand.
        load_q_mvar: (24, n_load) reactive demand.
        gen_p_mw: (24, n_gen) dispatch of ``net.gen`` rows.
        sgen_p_mw: (24, n_sgen) output of ``net.sgen`` rows.
        outages: (24,) elements out of service.
        unreachable: (24,) devices under DoS.
        injections: (24,) device → forced value.
    """

    day: int
    load_p_mw: list[list[float]]
    load_q_mvar: list[list[float]]
    gen_p_mw: list[list[float]]
    sgen_p_mw: list[list[float]]
    outages: tuple[frozenset[tuple[str, int]], ...]
    unreachable: tuple[frozenset[str], ...]
    injections: tuple[dict[str, float], ...]


def day_arrays(day: int, d: DayInjections, scenario: ResolvedScenario) -> DayArrays:
    """The day's :class:`DayInjections` as plain lists (what the step's hot path reads)."""
    return DayArrays(
        day,
        d.load_p_mw.tolist(),
        d.load_q_mvar.tolist(),
        d.gen_p_mw.tolist(),
        d.sgen_p_mw.tolist(),
        scenario.outages,
        scenario.unreachable,
        scenario.injections,
    )


def check_days(days: Sequence[int] | str | None) -> tuple[int, ...]:
    """Validated tuple of days to sample from.

    Args:
        days: days of the year, a split name (``"train"``, ``"validation"``, ``"test"``:
            :func:`gridresponder.cases.calendar.days_of`), or ``None`` for ``TRAIN_DAYS``.

    Raises:
        InputError: an unknown split, an empty set or a day outside 0..363.
    """
    if days is None:
        return TRAIN_DAYS
    if isinstance(days, str):
        return days_of(days)
    out = tuple(int(d) for d in days)
    if not out:
        msg = "days must name at least one day of the year"
        raise InputError(msg)
    bad = [d for d in out if not 0 <= d < N_DAYS]
    if bad:
        msg = f"days must be in 0..{N_DAYS - 1}, got {bad[:5]}"
        raise InputError(msg)
    return out


def evaluation_days(n: int) -> tuple[int, ...]:
    """``n`` test days spread evenly over :data:`TEST_DAYS` (``cases.calendar.spread_days``).

    Raises:
        InputError: ``n`` outside 1..len(TEST_DAYS).
    """
    return spread_days("test", n)


def setpoints_of(
    day: DayArrays, hour: int, tap: list[int], cap: list[int], battery_p_mw: list[float]
) -> Setpoints:
    """The :class:`Setpoints` of ``hour`` with these device states (batteries at Q = 0)."""
    return Setpoints(
        np.array(tap, dtype=np.int64),
        np.array(cap, dtype=bool),
        np.array(battery_p_mw, dtype=float),
        np.zeros(len(battery_p_mw)),
        np.array(day.load_p_mw[hour]),
        np.array(day.load_q_mvar[hour]),
        np.array(day.gen_p_mw[hour]),
        day.outages[hour],
        np.array(day.sgen_p_mw[hour]),
    )
