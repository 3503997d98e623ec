"""The field outlives the control centre: a journal of what the plant was asked, and its replay.

In the field, devices keep their state when the control centre's process dies. Our plant
lives in the same process as the engine, so :class:`FieldJournal` keeps, next to the event
store, every operation the plant went through (the hours begun and ended, and every poll,
send, IDS drain and tap drain that reached it, each written *before* it is carried out). A
run resumed after a crash rebuilds the plant and replays the journal (:func:`replay`): the plant is
deterministic for a given sequence of operations, so it is exactly where the crash left it,
including the commands whose outcome the control centre never recorded. The engine is then
handed the same master wire, journaled again (:class:`JournaledWire`).

This is simulation plumbing of the orchestration layer; the control centre never reads it.
"""

from __future__ import annotations

import fcntl
import json
import logging
import os
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import IO, Any, Protocol

from gridresponder.cyber.channel import CommandOutcome, Telemetry
from gridresponder.cyber.ids import Alert
from gridresponder.cyber.master import TransactionRecord
from gridresponder.cyber.traffic import TrafficSummary
from gridresponder.errors import InputError
from gridresponder.respond.reading import MasterWire

logger = logging.getLogger(__name__)


class HourDriver(Protocol):
    """What moves the plant's hours (a :class:`~gridresponder.plant.Plant` or a live one)."""

    def begin_hour(self, hour: int) -> None:
        """Start ``hour``."""
        ...

    def end_hour(self) -> Any:
        """End the hour begun last."""
        ...


def journal_path(store_path: Path, run_id: int) -> Path:
    """Where the field journal of a run of the store at ``store_path`` lives."""
    return store_path.with_name(f"{store_path.name}.run{run_id}.field.jsonl")


class FieldJournal:
    """An append-only JSON-lines file of plant operations, flushed and synced per line.

    Opening it takes an exclusive lock on it for as long as the process keeps it open, so
    that two processes never drive one run.

    Args:
        path: the file (created, or appended to).

    Raises:
        InputError: another process holds the journal.
    """

    def __init__(self, path: Path) -> None:
        self.path = path
        fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_APPEND, 0o600)
        try:  # one process per run: the lock goes with the process, however it ends
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            os.close(fd)
            raise InputError(
                f"another process is running this run now (its field journal {path} is locked)"
            ) from None
        self._file: IO[str] = os.fdopen(fd, "a", encoding="utf-8")

    def record(self, op: Mapping[str, Any]) -> None:
        """Append one operation (before it is carried out)."""
        self._file.write(json.dumps(dict(op), separators=(",", ":")) + "\n")
        self._file.flush()
        os.fsync(self._file.fileno())

    def close(self) -> None:
        """Close the file."""
        self._file.close()

    @staticmethod
    def read(path: Path) -> list[dict[str, Any]]:
        """The operations in ``path``; an unterminated last line (cut by a crash) is dropped.

        Raises:
            InputError: the file is missing or a complete line is not JSON.
        """
        try:
            text = path.read_text(encoding="utf-8")
        except OSError as exc:
            raise InputError(f"field journal {path}: {exc.strerror}") from None
        lines = text.split("\n")
        if lines and lines[-1]:
            logger.warning("field journal %s: dropping a line cut by a crash", path)
        ops = []
        for k, line in enumerate(lines[:-1]):
            try:
                ops.append(dict(json.loads(line)))
            except ValueError:
                raise InputError(f"field journal {path}: line {k + 1} is not JSON") from None
        return ops


class JournaledWire:
    """A master wire that journals each operation before handing it on (a ``MasterWire``)."""

    __slots__ = ("_journal", "_wire")

    def __init__(self, wire: MasterWire, journal: FieldJournal) -> None:
        self._wire = wire
        self._journal = journal

    def poll(self) -> dict[str, Telemetry]:
        """Journal, then poll every outstation."""
        self._journal.record({"op": "poll"})
        return dict(self._wire.poll())

    def send(self, commands: Mapping[str, float]) -> dict[str, CommandOutcome]:
        """Journal, then send the commands."""
        self._journal.record({"op": "send", "commands": {k: float(v) for k, v in commands.items()}})
        return dict(self._wire.send(commands))

    def drain_alerts(self) -> list[Alert]:
        """Journal, then drain the IDS alerts."""
        self._journal.record({"op": "drain"})
        return list(self._wire.drain_alerts())

    def traffic(self) -> TrafficSummary:
        """Journal, then drain the network tap's counts."""
        self._journal.record({"op": "traffic"})
        return self._wire.traffic()

    @property
    def records(self) -> list[TransactionRecord]:
        """The master's transaction log (a read: nothing to journal)."""
        return list(self._wire.records)


class JournaledHours:
    """Begins and ends the plant's hours, journaling each first."""

    def __init__(self, driver: HourDriver, journal: FieldJournal) -> None:
        self._driver = driver
        self._journal = journal

    def begin_hour(self, hour: int) -> None:
        """Journal, then begin ``hour``."""
        self._journal.record({"op": "begin", "hour": int(hour)})
        self._driver.begin_hour(hour)

    def end_hour(self) -> None:
        """Journal, then end the hour."""
        self._journal.record({"op": "end"})
        self._driver.end_hour()


def replay(ops: Iterable[Mapping[str, Any]], driver: HourDriver, wire: MasterWire) -> None:
    """Carry out ``ops`` again on a fresh plant (its hours through ``driver``, the rest ``wire``).

    Raises:
        InputError: an operation this module does not write.
    """
    n = 0
    for op in ops:
        kind = op.get("op")
        if kind == "begin":
            driver.begin_hour(int(op["hour"]))
        elif kind == "end":
            driver.end_hour()
        elif kind == "poll":
            wire.poll()
        elif kind == "send":
            wire.send({str(k): float(v) for k, v in op["commands"].items()})
        elif kind == "drain":
            wire.drain_alerts()
        elif kind == "traffic":
            wire.traffic()
        else:
            raise InputError(f"field journal: unknown operation {kind!r}")
        n += 1
    logger.info("field journal: %d operations replayed", n)


__all__ = [
    "FieldJournal",
    "HourDriver",
    "JournaledHours",
    "JournaledWire",
    "journal_path",
    "replay",
]
