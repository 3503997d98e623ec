"""Hourly load profiles from the IEEE RTS-79 load model.

The published model (IEEE RTS Task Force, 1979, Tables 1–3; shipped as
``cases/data/rts79_load_model.json``) gives the load of every hour of a 364-day year as
``weekly peak × daily peak × hourly factor`` (% of the annual peak). Following the paper, the
yearly series is normalized to [0, 1] (min–max over the whole year) and mapped onto a
case-specific load-multiplier range ``[load_min, load_max]`` (``[profile]`` in the case spec),
chosen so that with no control the case sees under-voltage at heavy load and over-voltage at
light load. The paper's "three random loads initialized hourly for each bus" is the per-bus,
per-hour factor ``U[1 - bus_variation, 1 + bus_variation]`` drawn from a seeded Generator.

Day numbering: day 0 is the Monday of week 1 (first week of January); days run 0–363.
Seasons as in the model: winter = weeks 1–8 and 44–52, summer = 18–30, spring/fall = the rest.
"""

from __future__ import annotations

import functools
import json
from dataclasses import dataclass
from importlib import resources

import numpy as np
import numpy.typing as npt

from gridresponder.cases.calendar import HOURS, N_DAYS
from gridresponder.cases.spec import ProfileSpec
from gridresponder.errors import InputError

_WEEKDAYS = ("monday", "tuesday", "wednesday", "thursday", "friday", "saturday", "sunday")


@dataclass(frozen=True, slots=True)
class DayProfile:
    """Load multipliers of one day.

    Attributes:
        day: day of the year, 0–363.
        system: (24,) normalized system load, [0, 1].
        multiplier: (24,) system load multiplier applied to the case's base loads.
        bus_factors: (24, n_load) per-load random factors (1.0 with no variation).
    """

    day: int
    system: npt.NDArray[np.float64]
    multiplier: npt.NDArray[np.float64]
    bus_factors: npt.NDArray[np.float64]

    def load_scale(self, hour: int) -> npt.NDArray[np.float64]:
        """(n_load,) total scale of each load at ``hour``: multiplier × per-load factor."""
        return self.multiplier[hour] * self.bus_factors[hour]


def season_of_week(week: int) -> str:
    """``winter``, ``summer`` or ``spring_fall`` for a 1-based week number."""
    if week <= 8 or week >= 44:
        return "winter"
    if 18 <= week <= 30:
        return "summer"
    return "spring_fall"


@functools.lru_cache(maxsize=1)
def _model() -> dict[str, object]:
    text = (resources.files("gridresponder.cases") / "data" / "rts79_load_model.json").read_text()
    return json.loads(text)  # type: ignore[no-any-return]


@functools.lru_cache(maxsize=1)
def yearly_load_pct() -> npt.NDArray[np.float64]:
    """(364, 24) load of every hour of the year as % of the annual peak (RTS-79)."""
    m = _model()
    weekly = np.asarray(m["weekly_peak_pct_of_annual"], dtype=float)
    daily = m["daily_peak_pct_of_weekly"]
    hourly = m["hourly_pct_of_daily_peak"]
    assert isinstance(daily, dict) and isinstance(hourly, dict)
    out = np.empty((N_DAYS, HOURS))
    for day in range(N_DAYS):
        week = day // 7 + 1
        weekday = _WEEKDAYS[day % 7]
        kind = "weekend" if weekday in ("saturday", "sunday") else "weekday"
        hours = np.asarray(hourly[f"{season_of_week(week)}_{kind}"], dtype=float)
        out[day] = weekly[week - 1] * daily[weekday] * hours / 1e4
    return out


def normalized_day(day: int) -> npt.NDArray[np.float64]:
    """(24,) the day's load, min–max normalized over the whole year to [0, 1].

    Raises:
        InputError: day outside 0–363.
    """
    if not 0 <= day < N_DAYS:
        msg = f"day must be in 0..{N_DAYS - 1}, got {day}"
        raise InputError(msg)
    year = yearly_load_pct()
    lo, hi = year.min(), year.max()
    return np.asarray((year[day] - lo) / (hi - lo))


@dataclass(frozen=True, slots=True)
class LoadPerturbation:
    """Ranges of a day's load perturbation, drawn per day (robustness training, a test family).

    A drawn perturbation scales the day's multiplier by ``valley + (peak - valley) * u(h)``,
    where ``u`` is the day's own profile min–max normalized over its 24 hours (0 at the
    day's lightest hour, 1 at its heaviest): the peak hour is scaled by ``peak``, the valley
    hour by ``valley``, hours between linearly. The per-load variation becomes
    ``bus_variation`` (instead of the case's).

    Attributes:
        peak: (low, high) range of the peak-hour scale (e.g. 0.9..1.1).
        valley: (low, high) range of the valley-hour scale.
        bus_variation: (low, high) range of the per-load variation half-width.
    """

    peak: tuple[float, float] = (0.9, 1.1)
    valley: tuple[float, float] = (0.9, 1.1)
    bus_variation: tuple[float, float] = (0.0, 0.15)

    def __post_init__(self) -> None:
        for what, (lo, hi), top in (("peak", self.peak, 2.0), ("valley", self.valley, 2.0),
                                    ("bus_variation", self.bus_variation, 0.5)):  # fmt: skip
            if not 0.0 <= lo <= hi <= top:
                raise InputError(f"load perturbation {what}: need 0 <= low <= high <= {top}")


def day_profile(
    spec: ProfileSpec,
    day: int,
    n_load: int,
    rng: np.random.Generator | None = None,
    perturbation: LoadPerturbation | None = None,
) -> DayProfile:
    """The load multipliers of ``day`` for a case with ``n_load`` loads.

    Args:
        spec: the case's profile mapping.
        day: day of the year, 0–363.
        n_load: number of loads (rows of ``net.load``).
        rng: draws the per-load hourly variation (and the perturbation, first, when given);
            ``None`` gives no variation.
        perturbation: ranges of a perturbation drawn from ``rng`` (see
            :class:`LoadPerturbation`), or None.

    Raises:
        InputError: a perturbation without a generator to draw it.
    """
    x = normalized_day(day)
    mult = spec.load_min + (spec.load_max - spec.load_min) * x
    d = spec.bus_variation
    if perturbation is not None:
        if rng is None:
            raise InputError("a load perturbation needs a generator to draw it")
        peak = rng.uniform(*perturbation.peak)
        valley = rng.uniform(*perturbation.valley)
        d = float(rng.uniform(*perturbation.bus_variation))
        span = x.max() - x.min()
        u = (x - x.min()) / span if span > 0 else np.zeros_like(x)
        mult = mult * (valley + (peak - valley) * u)
    if rng is None or d == 0:
        factors = np.ones((HOURS, n_load))
    else:
        factors = rng.uniform(1.0 - d, 1.0 + d, size=(HOURS, n_load))
    return DayProfile(day, x, mult, factors)


def typical_winter_weekday() -> int:
    """A typical winter weekday: the Tuesday of week 2 (day 8)."""
    return 8
