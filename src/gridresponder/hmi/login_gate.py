"""Bounded password checking: a login flood cannot starve the HMI's other requests.

scrypt costs ~50 ms of CPU and 16 MiB per check. :class:`LoginGate` runs at most
``concurrency`` checks at once on worker threads of their own (not the pool that serves
pages) and lets at most ``queue`` more wait; a login beyond that gets 503 at once.
"""

from __future__ import annotations

import asyncio
from collections.abc import Callable
from typing import TypeVar

import anyio
from fastapi import HTTPException

T = TypeVar("T")


class LoginGate:
    """At most ``concurrency`` password checks at once and ``queue`` waiting, per worker.

    Args:
        concurrency: checks that run at the same time.
        queue: checks that may wait for a slot; more are refused with 503.
    """

    def __init__(self, concurrency: int, queue: int) -> None:
        self.concurrency = concurrency
        self.queue = queue
        self.in_flight = 0
        self._limiter: anyio.CapacityLimiter | None = None
        self._loop: asyncio.AbstractEventLoop | None = None

    def _current_limiter(self) -> anyio.CapacityLimiter:
        loop = asyncio.get_running_loop()
        if self._limiter is None or self._loop is not loop:  # a new server (or test) loop
            self._limiter, self._loop = anyio.CapacityLimiter(self.concurrency), loop
        return self._limiter

    async def run(self, check: Callable[[], T]) -> T:
        """Run ``check`` (blocking: scrypt) on a gate thread and return its result.

        Raises:
            HTTPException: 503 (with ``Retry-After``) when the queue is full.
        """
        if self.in_flight >= self.concurrency + self.queue:
            raise HTTPException(
                status_code=503,
                detail="too many logins in progress; try again in a moment",
                headers={"Retry-After": "1"},
            )
        self.in_flight += 1
        try:
            return await anyio.to_thread.run_sync(check, limiter=self._current_limiter())
        finally:
            self.in_flight -= 1
