"""What the event store's mixins need from :class:`~gridresponder.respond.store.EventStore`.

The store is split by concept (runs and events, plans, the outbox, operators); each mixin
builds on the connection, transaction and event primitives that ``EventStore`` implements.
"""

from __future__ import annotations

import sqlite3
from contextlib import AbstractContextManager
from typing import Any


class StoreBase:
    """The primitives every store mixin uses (implemented by ``EventStore``)."""

    def _conn(self) -> sqlite3.Connection:
        """This thread's connection."""
        raise NotImplementedError

    def _tx(self) -> AbstractContextManager[sqlite3.Connection]:
        """One ``BEGIN IMMEDIATE`` transaction."""
        raise NotImplementedError

    def _one(self, sql: str, args: tuple[Any, ...] = ()) -> sqlite3.Row | None:
        """The first row of a query (None if none)."""
        raise NotImplementedError

    def _insert_event(
        self,
        conn: sqlite3.Connection,
        run_id: int,
        hour: int,
        kind: str,
        payload: Any,
        key: str | None = None,
    ) -> int:
        """Insert an event in the transaction ``conn`` (once per ``key``); its id."""
        raise NotImplementedError


__all__ = ["StoreBase"]
