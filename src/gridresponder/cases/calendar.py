"""The calendar every part of GridResponder shares: hours, days, seasons and the data split.

Day numbering follows :mod:`gridresponder.cases.profiles` (the RTS-79 year): day 0 is the
Monday of week 1; days run 0–363 (52 weeks of 7 days); week ``w`` (1-based) is days
``7(w-1) .. 7w-1``. An hour ``h`` is 0–23.

Seasons (RTS-79): winter = weeks 1–8 and 44–52, summer = 18–30, spring/fall = 9–17 and
31–43; in year order that is five contiguous *season runs* (:data:`SEASON_RUNS`).

**The split** (train / validation / test) assigns whole weeks, in contiguous blocks, within
each season run: the last ``round(15 %)`` (at least one) weeks of a run are test, the same
number before them validation, the rest train — so inside a run the validation block always
separates train from test (it is the guard on that side, and a cheap one: it is used). The
runs alternate in orientation (train|validation|test, then test|validation|train, ...) so
that across a season boundary test weeks meet test weeks and train weeks meet train weeks:
no test week has a training week next to it anywhere in days 0–363. The one contact left is
across the year's wrap (week 52 is test, week 1 is train), which are not consecutive days in
the numbering and differ in weekly peak (95.2 % vs 86.2 %); no guard weeks are spent. Result:

======== ============ ============ ============ ============ ============
split    winter 1–8   spring 9–17  summer 18–30 fall 31–43   winter 44–52
======== ============ ============ ============ ============ ============
train    1–6          11–17        18–26        35–43        44–50
validate 7            10           27–28        33–34        51
test     8            9            29–30        31–32        52
======== ============ ============ ============ ============ ============

38 train weeks (266 days), 7 validation weeks (49 days), 7 test weeks (49 days). Every season
has days in each split; the heaviest weeks are held out (week 51, the annual peak, is
validation; week 52, 95.2 %, is test), so test also asks whether a policy extrapolates a little
past the training loads.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from types import MappingProxyType
from typing import Literal

from gridresponder.errors import InputError

#: Hours in a day (one env step, one engine decision per hour).
HOURS = 24
#: Days in the RTS-79 year (52 weeks).
N_DAYS = 364
#: Days in a week.
WEEK_DAYS = 7
#: Weeks in the RTS-79 year.
N_WEEKS = N_DAYS // WEEK_DAYS

Split = Literal["train", "validation", "test"]
Season = Literal["winter", "summer", "spring_fall"]
#: The split names, in order.
SPLIT_NAMES: tuple[Split, ...] = ("train", "validation", "test")
#: Share of each season run's weeks held out for validation, and again for test (rounded,
#: at least one week each).
HOLDOUT_FRACTION = 0.15


@dataclass(frozen=True, slots=True)
class SeasonRun:
    """A contiguous run of weeks of one season and how its weeks are split.

    Attributes:
        season: ``winter``, ``summer`` or ``spring_fall``.
        first_week: first week of the run (1-based, inclusive).
        last_week: last week of the run (inclusive).
        test_first: the run is laid out test|validation|train instead of train|validation|test.
    """

    season: Season
    first_week: int
    last_week: int
    test_first: bool

    @property
    def weeks(self) -> range:
        """The run's week numbers."""
        return range(self.first_week, self.last_week + 1)

    @property
    def n_holdout_weeks(self) -> int:
        """Weeks in each of the run's validation and test blocks."""
        return max(1, round(HOLDOUT_FRACTION * len(self.weeks)))

    def split_of_week(self, week: int) -> Split:
        """The split of ``week`` (a week of this run)."""
        k = self.n_holdout_weeks
        pos = week - self.first_week if self.test_first else self.last_week - week
        if pos < k:
            return "test"
        return "validation" if pos < 2 * k else "train"


#: The year's season runs in week order; orientations alternate (see the module docstring).
SEASON_RUNS: tuple[SeasonRun, ...] = (
    SeasonRun("winter", 1, 8, test_first=False),
    SeasonRun("spring_fall", 9, 17, test_first=True),
    SeasonRun("summer", 18, 30, test_first=False),
    SeasonRun("spring_fall", 31, 43, test_first=True),
    SeasonRun("winter", 44, 52, test_first=False),
)


def week_of(day: int) -> int:
    """The 1-based week of ``day``.

    Raises:
        InputError: day outside 0..363.
    """
    if isinstance(day, bool) or not isinstance(day, int) or not 0 <= day < N_DAYS:
        msg = f"day must be an integer in 0..{N_DAYS - 1}, got {day!r}"
        raise InputError(msg)
    return day // WEEK_DAYS + 1


def run_of_week(week: int) -> SeasonRun:
    """The season run holding ``week``.

    Raises:
        InputError: week outside 1..52.
    """
    for run in SEASON_RUNS:
        if run.first_week <= week <= run.last_week:
            return run
    msg = f"week must be in 1..{N_WEEKS}, got {week!r}"
    raise InputError(msg)


def split_of(day: int) -> Split:
    """The split (``train``, ``validation`` or ``test``) that ``day`` belongs to.

    Raises:
        InputError: day outside 0..363.
    """
    week = week_of(day)
    return run_of_week(week).split_of_week(week)


def _days(split: Split) -> tuple[int, ...]:
    return tuple(d for d in range(N_DAYS) if split_of(d) == split)


#: Days the agents train on (sorted).
TRAIN_DAYS: tuple[int, ...] = _days("train")
#: Days for model selection and tuning (sorted): never trained on.
VALIDATION_DAYS: tuple[int, ...] = _days("validation")
#: Days for the final evaluation (sorted): never trained on, never tuned on.
TEST_DAYS: tuple[int, ...] = _days("test")
#: Split name → its days.
SPLITS: Mapping[str, tuple[int, ...]] = MappingProxyType(
    {"train": TRAIN_DAYS, "validation": VALIDATION_DAYS, "test": TEST_DAYS}
)


def days_of(split: str) -> tuple[int, ...]:
    """The sorted days of the split named ``split``.

    Raises:
        InputError: an unknown split name.
    """
    if split not in SPLITS:
        msg = f"unknown split {split!r} (known: {', '.join(SPLIT_NAMES)})"
        raise InputError(msg)
    return SPLITS[split]


def spread_days(split: str, n: int) -> tuple[int, ...]:
    """``n`` days of ``split`` spread evenly over it (so over its seasons), in order.

    Every figure measured on "N days of a split" uses this selection.

    Raises:
        InputError: an unknown split, or ``n`` outside 1..len(split).
    """
    pool = days_of(split)
    if not 1 <= n <= len(pool):
        msg = f"--days must be in 1..{len(pool)} for the {split} split, got {n}"
        raise InputError(msg)
    if n == 1:
        return (pool[0],)
    step = (len(pool) - 1) / (n - 1)
    return tuple(pool[round(k * step)] for k in range(n))
