import pytest

from gridresponder.cases import calendar
from gridresponder.cases.calendar import (
    HOURS,
    N_DAYS,
    SPLITS,
    TEST_DAYS,
    TRAIN_DAYS,
    VALIDATION_DAYS,
    WEEK_DAYS,
    days_of,
    split_of,
)
from gridresponder.cases.profiles import season_of_week
from gridresponder.env import day as env_day
from gridresponder.errors import InputError

# The RTS-79 seasons, written out independently: (season, first week, last week).
RUNS = [
    ("winter", 1, 8),
    ("spring_fall", 9, 17),
    ("summer", 18, 30),
    ("spring_fall", 31, 43),
    ("winter", 44, 52),
]
ALL = {"train": TRAIN_DAYS, "validation": VALIDATION_DAYS, "test": TEST_DAYS}


def _weeks(days):
    return sorted({d // 7 + 1 for d in days})


def test_constants():
    assert (HOURS, N_DAYS, WEEK_DAYS) == (24, 364, 7)
    assert calendar.N_WEEKS == 52


def test_splits_are_sorted_disjoint_valid_and_cover_the_year():
    for days in ALL.values():
        assert isinstance(days, tuple) and list(days) == sorted(set(days)) and days
        assert all(isinstance(d, int) and 0 <= d < 364 for d in days)
    assert not set(TRAIN_DAYS) & set(VALIDATION_DAYS)
    assert not set(TRAIN_DAYS) & set(TEST_DAYS)
    assert not set(VALIDATION_DAYS) & set(TEST_DAYS)
    assert len(TRAIN_DAYS) + len(VALIDATION_DAYS) + len(TEST_DAYS) == 364
    assert dict(SPLITS) == ALL
    assert 0.65 <= len(TRAIN_DAYS) / 364 <= 0.8
    assert 0.1 <= len(TEST_DAYS) / 364 <= 0.2 and 0.1 <= len(VALIDATION_DAYS) / 364 <= 0.2


def test_splits_are_whole_weeks():
    for days in ALL.values():
        s = set(days)
        for d in days:
            monday = d - d % 7
            assert set(range(monday, monday + 7)) <= s


def test_each_split_is_one_contiguous_block_in_every_season_run():
    for split, days in ALL.items():
        weeks = set(_weeks(days))
        for season, a, b in RUNS:
            inside = sorted(w for w in weeks if a <= w <= b)
            assert inside, f"{split} has no week in {season} {a}-{b}"
            assert inside == list(range(inside[0], inside[-1] + 1)), (split, a, b, inside)


def test_every_season_has_days_in_each_split():
    for days in ALL.values():
        seasons = {season_of_week(w) for w in _weeks(days)}
        assert seasons == {"winter", "summer", "spring_fall"}


def test_season_runs_agree_with_profiles():
    runs = [(r.season, r.first_week, r.last_week) for r in calendar.SEASON_RUNS]
    assert runs == RUNS
    for season, a, b in RUNS:
        assert all(season_of_week(w) == season for w in range(a, b + 1))


def test_no_test_week_touches_a_training_week_within_the_year():
    train, test = set(_weeks(TRAIN_DAYS)), set(_weeks(TEST_DAYS))
    for w in test:
        assert w - 1 not in train and w + 1 not in train, w
    # inside a season run, validation sits between train and test
    for _, a, b in RUNS:
        order = [split_of(7 * (w - 1)) for w in range(a, b + 1)]
        collapsed = [s for k, s in enumerate(order) if k == 0 or order[k - 1] != s]
        assert collapsed in (["train", "validation", "test"], ["test", "validation", "train"])


def test_split_of_agrees_with_membership():
    for d in range(364):
        assert d in ALL[split_of(d)]
        assert sum(d in days for days in ALL.values()) == 1


@pytest.mark.parametrize("bad", [-1, 364, 3.0, True])
def test_split_of_rejects_bad_days(bad):
    with pytest.raises(InputError, match=r"day must be an integer in 0\.\.363"):
        split_of(bad)


def test_days_of():
    assert days_of("train") is TRAIN_DAYS and days_of("test") is TEST_DAYS
    assert days_of("validation") is VALIDATION_DAYS
    with pytest.raises(
        InputError, match=r"^unknown split 'tset' \(known: train, validation, test\)$"
    ):
        days_of("tset")


def test_the_env_uses_the_one_split():
    assert env_day.TRAIN_DAYS is TRAIN_DAYS and env_day.TEST_DAYS is TEST_DAYS
    assert env_day.check_days(None) is TRAIN_DAYS
    assert env_day.check_days("validation") == VALIDATION_DAYS
    assert env_day.check_days([3, 360]) == (3, 360)
    with pytest.raises(InputError, match="unknown split 'x'"):
        env_day.check_days("x")
    with pytest.raises(InputError, match="days must be in 0..363"):
        env_day.check_days([364])


def test_the_documented_weeks():
    r = lambda a, b: list(range(a, b + 1))  # noqa: E731
    assert _weeks(TRAIN_DAYS) == r(1, 6) + r(11, 17) + r(18, 26) + r(35, 43) + r(44, 50)
    assert _weeks(VALIDATION_DAYS) == [7, 10, 27, 28, 33, 34, 51]
    assert _weeks(TEST_DAYS) == [8, 9, 29, 30, 31, 32, 52]
    assert split_of(9) == "train" and split_of(359) == "test" and split_of(51) == "test"
