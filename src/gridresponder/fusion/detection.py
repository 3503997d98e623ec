"""Event-level view of a binary detector: false alarms per event-free day, detection delay.

Both come from a detector's pooled *out-of-fold* abnormal flags on a v2 table
(:func:`~gridresponder.fusion.detectors.detector_oof`), so no row is scored by a model that
saw its scenario-day.

**False alarm.** A row flagged abnormal while its cause is ``none`` (the issue's definition,
the same as the engine's ``false_alerts``): quiet hours of a day that also has an event count,
as do benign-event hours (congestion, restarts, heavy load). ``false_alarms_per_day`` divides
their number by the *event-free exposure in days*: the sum over scenario-days of the share of
their rows whose cause is ``none`` (a 24-row day with a 6-hour event adds 0.75). On a table
of whole event-free days this is plainly false alarms per event-free day, so the target
"at most 1 false alarm per 20 event-free days" reads ``false_alarms_per_day <= 0.05``; unlike
counting only the days with no event at all, it cannot hide false alarms in the quiet hours
of event days.

**Delay.** For each event onset (a row with ``onset == 1`` whose ``label`` is abnormal; the
onset of a benign event, cause ``none``, is no detection target), the hours from the onset
row to the first row at or after it, in the same scenario-day and while that day is still
abnormal (label 1, uninterrupted), that the detector flagged: 0 when the onset hour itself is
flagged. An event that ends (or whose day ends) before any flag is *missed*. The median and
maximum are over the detected events; None when none was detected.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
import pandas as pd

from gridresponder.errors import InputError
from gridresponder.fusion.metrics import precision_recall_f1

logger = logging.getLogger(__name__)


@dataclass(frozen=True, slots=True)
class DetectionScores:
    """Event-level scores of one detector on one feature set (module docstring).

    Attributes:
        precision: row-level eq. (1) precision of the abnormal class.
        recall: row-level recall.
        f1: row-level F1.
        false_alarms: rows flagged abnormal while the cause is none.
        event_free_days: the event-free exposure, days (sum of none-row shares per day).
        false_alarms_per_day: ``false_alarms / event_free_days`` (None without exposure).
        delays_hours: hours to detection of each detected event, in table order.
        events: event onsets scored.
        missed: onsets never flagged while their event lasted.
    """

    precision: float
    recall: float
    f1: float
    false_alarms: int
    event_free_days: float
    false_alarms_per_day: float | None
    delays_hours: tuple[int, ...]
    events: int
    missed: int

    @property
    def delay_hours_median(self) -> float | None:
        """Median hours to detection over the detected events (None: none detected)."""
        return float(np.median(self.delays_hours)) if self.delays_hours else None

    @property
    def delay_hours_max(self) -> int | None:
        """Largest hours to detection over the detected events (None: none detected)."""
        return max(self.delays_hours) if self.delays_hours else None

    def to_dict(self) -> dict[str, float | int | None]:
        """The report block: the issue's three keys, then the counts behind them."""
        return {
            "false_alarms_per_day": self.false_alarms_per_day,
            "delay_hours_median": self.delay_hours_median,
            "delay_hours_max": self.delay_hours_max,
            "events": self.events,
            "missed": self.missed,
            "false_alarms": self.false_alarms,
            "event_free_days": self.event_free_days,
            "precision": self.precision,
            "recall": self.recall,
            "f1": self.f1,
        }


def event_delays(df: pd.DataFrame, flagged: npt.ArrayLike) -> tuple[tuple[int, ...], int, int]:
    """Hours to detection per event onset (module docstring).

    Args:
        df: a v2 table (``group``, ``hour``, ``label``, ``onset``).
        flagged: (n,) 0/1 predicted abnormal, aligned with ``df``'s rows.

    Returns:
        ``(delays of the detected events in table order, events, missed)``.
    """
    f = np.asarray(flagged).reshape(-1).astype(bool)
    if f.size != len(df):
        raise InputError(f"flags need {len(df)} rows, got {f.size}")
    if "onset" not in df.columns:
        raise InputError("detection delays need a v2 table with an 'onset' column")
    delays: list[int] = []
    events = missed = 0
    order = np.lexsort((df["hour"].to_numpy(), pd.factorize(df["group"])[0]))
    grp = df["group"].to_numpy()[order]
    hour = df["hour"].to_numpy(np.int64)[order]
    lab = df["label"].to_numpy(np.int64)[order] == 1
    ons = df["onset"].to_numpy(np.int64)[order] == 1
    fl = f[order]
    starts = [int(i) for i in np.flatnonzero(ons & lab)]
    for i in sorted(starts, key=lambda k: order[k]):
        events += 1
        j = i
        while j < grp.size and grp[j] == grp[i] and lab[j]:
            if fl[j]:
                delays.append(int(hour[j] - hour[i]))
                break
            j += 1
        else:
            missed += 1
    return tuple(delays), events, missed


def detection_scores(df: pd.DataFrame, flagged: npt.ArrayLike) -> DetectionScores:
    """False alarms, delays and row-level scores of (n,) abnormal flags on a v2 table."""
    if "cause" not in df.columns:
        raise InputError("detection scores need a v2 table with a 'cause' column")
    f = np.asarray(flagged).reshape(-1).astype(np.int64)
    delays, events, missed = event_delays(df, f)
    none = df["cause"].to_numpy(np.int64) == 0
    false_alarms = int(np.sum(none & (f == 1)))
    share = pd.Series(none, index=df.index).groupby(df["group"].to_numpy()).mean()
    exposure = float(share.sum())
    per_day = false_alarms / exposure if exposure > 0 else None
    s = precision_recall_f1(df["label"].to_numpy(np.int64), f)
    logger.info(
        "detection: %d false alarms over %.1f event-free days, %d/%d events missed",
        false_alarms,
        exposure,
        missed,
        events,
    )
    return DetectionScores(
        s.precision, s.recall, s.f1, false_alarms, exposure, per_day, delays, events, missed
    )
