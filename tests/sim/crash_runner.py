"""Run one day of the engine against the plant, SIGKILLing the process right after events.

Used by ``test_crash_resume.py`` as ``python crash_runner.py DB CASE SCENARIO DAY LIVE AUTO
[KILL ...]``. For each KILL in turn a child process (forked once the imports are done, so
that each costs only its own work) runs or resumes the day on the store DB and dies by
SIGKILL right after the transaction that wrote its event: KILL is ``kind@hour`` (the first
event of ``kind`` in ``hour``), ``#n`` (the transaction that brought the run's stored events
to at least ``n``) or ``finish`` (the engine finished the last hour; the day is not scored).
A last child runs the day to its end; the summary and the master's command frames (as the
plant saw them) are printed as JSON on the last line of stdout (not when the
last argument is ``--stop``: the store is left as the last kill left it). The exit code
is 1, with a line on stderr, when a child that should have been killed was not.
"""

from __future__ import annotations

import json
import os
import signal
import sys
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from gridresponder.cases import load_case
from gridresponder.respond.store import EventStore
from gridresponder.sim.run import RunConfig, run_day


def arm(spec: str) -> None:
    """Patch the store so that it kills the process after the transaction matching ``spec``."""
    orig_tx, orig_insert = EventStore._tx, EventStore._insert_event
    written: list[tuple[str, int]] = []

    def matches(conn: Any) -> bool:
        if spec.startswith("#"):
            n = conn.execute("SELECT count(*) FROM events").fetchone()[0]
            return bool(written) and n >= int(spec[1:])
        kind, hour = spec.split("@")
        return (kind, int(hour)) in written

    @contextmanager
    def tx(self: EventStore) -> Iterator[Any]:
        written.clear()
        with orig_tx(self) as conn:
            yield conn
        if written and matches(conn):
            sys.stdout.flush()
            os.kill(os.getpid(), signal.SIGKILL)

    def insert(
        self: EventStore,
        conn: Any,
        run_id: int,
        hour: int,
        kind: str,
        payload: Any,
        key: str | None = None,
    ) -> int:
        before = conn.total_changes
        out = orig_insert(self, conn, run_id, hour, kind, payload, key)
        if conn.total_changes > before:  # written now, not found from before the crash
            written.append((kind, int(hour)))
        return out

    if spec == "finish":  # right after the last hour is finished, before the day is scored
        orig_finish = EventStore.finish_hour

        def finish(self: EventStore, run_id: int, hour: int, carry: Any, *, last: bool) -> None:
            orig_finish(self, run_id, hour, carry, last=last)
            if last:
                os.kill(os.getpid(), signal.SIGKILL)

        EventStore.finish_hour = finish  # type: ignore[method-assign]
        return
    EventStore._tx = tx  # type: ignore[method-assign]
    EventStore._insert_event = insert  # type: ignore[method-assign]


def child(db: Path, cfg: RunConfig, kill: str | None) -> None:
    """Run (or resume) the day in this process, armed to die after ``kill``; never returns."""
    code = 0
    try:
        if kill is not None:
            arm(kill)
        store = EventStore.open(db)
        result = run_day(cfg, store)
        if kill is None:
            print(json.dumps({"summary": result.summary.to_dict(), "frames": result.frames}))
        else:
            print(f"{kill}: the day ended without that event", file=sys.stderr)
            code = 3
    except BaseException as exc:  # report, then leave without running the parent's code
        print(f"{kill}: {type(exc).__name__}: {exc}", file=sys.stderr)
        code = 4
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(code)


def main() -> None:
    db, case, scenario, day, live, auto, *kills = sys.argv[1:]
    finish = not kills or kills[-1] != "--stop"
    kills = kills if finish else kills[:-1]
    cfg = RunConfig(
        case=case,
        scenario=scenario,
        day=int(day),
        live=live == "1",
        auto_apply=auto == "1",
    )
    load_case(case)  # built once here, inherited by every child
    for kill in [*kills, None] if finish else kills:
        pid = os.fork()
        if pid == 0:
            child(Path(db), cfg, kill)
        _, status = os.waitpid(pid, 0)
        killed = os.WIFSIGNALED(status) and os.WTERMSIG(status) == signal.SIGKILL
        if kill is not None and not killed:
            print(f"{kill}: not killed (status {status})", file=sys.stderr)
            sys.exit(1)
        if kill is None and not (os.WIFEXITED(status) and os.WEXITSTATUS(status) == 0):
            print(f"the final run failed (status {status})", file=sys.stderr)
            sys.exit(1)


if __name__ == "__main__":
    main()
