"""The calendar every part of GridResponder shares: hours in a day, days in the year.

Day numbering follows :mod:`gridresponder.cases.profiles` (the RTS-79 year): day 0 is the
Monday of week 1; days run 0–363 (52 weeks of 7 days). An hour ``h`` is 0–23.
"""

from __future__ import annotations

#: Hours in a day (one env step, one engine decision per hour).
HOURS = 24
#: Days in the RTS-79 year (52 weeks).
N_DAYS = 364
#: Days in a week.
WEEK_DAYS = 7
