"""Where sweep jobs run: a local process pool or Ray tasks, behind one small interface.

Both executors take a picklable top-level function and a list of arguments and yield one
:class:`Outcome` per argument *as the jobs finish* (not in submission order). A job that
raises is an outcome with a one-line ``error``, never an exception out of the executor, so a
failure cannot take a sweep down.

* :class:`LocalExecutor`: :class:`concurrent.futures.ProcessPoolExecutor` with the ``spawn``
  start method (a fresh interpreter per worker: no forked torch/OpenMP state), ``workers``
  processes (default: this machine's CPU count).
* :class:`RayExecutor`: each job a Ray task with ``num_cpus=1`` on a running cluster
  (``address``) or on a local Ray started here (``workers`` CPUs) and shut down on exit.
  Ray is optional: without it, :func:`~gridresponder.grid.distributed.require_ray` raises a
  one-line :class:`~gridresponder.errors.InputError`.
"""

from __future__ import annotations

import logging
import multiprocessing
import os
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass
from types import TracebackType
from typing import Any, Protocol

from gridresponder.errors import InputError
from gridresponder.grid.distributed import require_ray
from gridresponder.threads import limit_threads

logger = logging.getLogger(__name__)

EXECUTORS = ("local", "ray")


@dataclass(frozen=True)
class Outcome:
    """What one job gave back.

    Attributes:
        index: the job's position in the submitted list.
        value: the function's return value (None when it failed).
        error: the failure as one line (``Type: message``), None on success.
    """

    index: int
    value: Any
    error: str | None


def one_line(exc: BaseException) -> str:
    """``Type: message`` on one line (whitespace collapsed, at most 300 characters)."""
    text = " ".join(str(exc).split())
    line = f"{type(exc).__name__}: {text}" if text else type(exc).__name__
    return line if len(line) <= 300 else line[:297] + "..."


class Executor(Protocol):
    """Runs ``fn`` over ``items``; a context manager owning its workers."""

    name: str
    workers: int

    def __enter__(self) -> Executor: ...  # noqa: D105

    def __exit__(  # noqa: D105
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None: ...

    def map(self, fn: Callable[[Any], Any], items: Sequence[Any]) -> Iterator[Outcome]:
        """Yield one :class:`Outcome` per item as the jobs finish."""
        ...


class LocalExecutor:
    """Jobs in a local ``spawn`` process pool.

    Args:
        workers: processes (default: ``os.cpu_count()``).
    """

    name = "local"

    def __init__(self, workers: int | None = None) -> None:
        self.workers = workers or os.cpu_count() or 1
        if self.workers < 1:
            raise InputError(f"--workers must be >= 1, got {self.workers}")
        self._pool: ProcessPoolExecutor | None = None

    def _new_pool(self) -> ProcessPoolExecutor:
        ctx = multiprocessing.get_context("spawn")
        return ProcessPoolExecutor(
            max_workers=self.workers, mp_context=ctx, initializer=limit_threads
        )

    def __enter__(self) -> LocalExecutor:
        """Start the pool (the worker processes spawn lazily, on the first jobs)."""
        self._pool = self._new_pool()
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        """Shut the pool down (cancelling queued jobs on an interrupt)."""
        if self._pool is not None:
            self._pool.shutdown(wait=True, cancel_futures=exc is not None)
            self._pool = None

    def map(self, fn: Callable[[Any], Any], items: Sequence[Any]) -> Iterator[Outcome]:
        """Yield one :class:`Outcome` per item as the jobs finish.

        A worker process that dies (e.g. killed for memory) breaks the pool: its jobs and
        the jobs still queued become failed outcomes and the next ``map`` gets a new pool.
        """
        if self._pool is None:
            raise RuntimeError("LocalExecutor.map outside its 'with' block")
        futures: dict[Future[Any], int] = {self._pool.submit(fn, x): i for i, x in enumerate(items)}
        pending = set(futures)
        broken = False
        while pending:
            done, pending = wait(pending, return_when=FIRST_COMPLETED)
            for fut in done:
                try:
                    yield Outcome(futures[fut], fut.result(), None)
                except BrokenProcessPool as exc:
                    broken = True
                    yield Outcome(futures[fut], None, one_line(exc) or "worker process died")
                except Exception as exc:  # the job's own failure: data, not a crash
                    yield Outcome(futures[fut], None, one_line(exc))
        if broken:
            self._pool.shutdown(wait=False)
            self._pool = self._new_pool()


class RayExecutor:
    """Jobs as Ray tasks (``num_cpus=1`` each).

    Args:
        address: a running cluster (``HOST:PORT``, ``ray://HOST:10001`` or ``auto``); None
            starts a local Ray with ``workers`` CPUs (and shuts it down on exit). A Ray
            already initialised in this process (e.g. by a test) is used as it is.
        workers: CPUs of the local Ray this starts (default: ``os.cpu_count()``); with
            ``address``, the most tasks in flight at once (default: no limit beyond the
            cluster's CPUs).
    """

    name = "ray"

    def __init__(self, address: str | None = None, workers: int | None = None) -> None:
        self._ray = require_ray()
        self.address = address
        self._limit = workers
        self.workers = workers or os.cpu_count() or 1
        if self.workers < 1:
            raise InputError(f"--workers must be >= 1, got {self.workers}")
        self._started_here = False

    def __enter__(self) -> RayExecutor:
        """Connect to (or start) Ray."""
        ray = self._ray
        if not ray.is_initialized():
            kwargs: dict[str, Any] = {"include_dashboard": False, "log_to_driver": False}
            if self.address is None:  # "local": a private Ray, even beside a `ray start` one
                kwargs.update(address="local", num_cpus=self.workers)
            where = f"Ray at {self.address}" if self.address else "a local Ray"
            try:
                ray.init(**({"address": self.address} | kwargs))
            except (ConnectionError, RuntimeError, ValueError) as exc:
                raise InputError(f"cannot reach {where}: {one_line(exc)}") from None
            self._started_here = True
        cpus = int(ray.cluster_resources().get("CPU", 1))
        self.workers = min(self._limit, cpus) if self._limit else cpus
        logger.info("Ray: %d CPUs, %d tasks in flight at most", cpus, self.workers)
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        """Shut down the Ray this executor started (a cluster keeps running)."""
        if self._started_here:
            self._ray.shutdown()
            self._started_here = False

    def map(self, fn: Callable[[Any], Any], items: Sequence[Any]) -> Iterator[Outcome]:
        """Yield one :class:`Outcome` per item as the tasks finish (``workers`` in flight)."""
        ray = self._ray
        remote = ray.remote(num_cpus=1, max_retries=0)(fn)
        queue = list(enumerate(items))
        refs: dict[Any, int] = {}
        while queue or refs:
            while queue and len(refs) < self.workers:
                i, x = queue.pop(0)
                refs[remote.remote(x)] = i
            done, _ = ray.wait(list(refs), num_returns=1)
            for ref in done:
                i = refs.pop(ref)
                try:
                    yield Outcome(i, ray.get(ref), None)
                except ray.exceptions.RayTaskError as exc:  # the job raised
                    cause = getattr(exc, "cause", None)
                    yield Outcome(i, None, one_line(cause) if cause is not None else one_line(exc))
                except ray.exceptions.RayError as exc:  # the worker died, the node went away
                    yield Outcome(i, None, one_line(exc))


def make_executor(name: str, *, workers: int | None = None, address: str | None = None) -> Executor:
    """The executor called ``name`` (``local`` or ``ray``).

    Raises:
        InputError: an unknown name, ``--address`` without Ray, Ray missing, bad workers.
    """
    if name == "local":
        if address is not None:
            raise InputError("--address needs --executor ray")
        return LocalExecutor(workers)
    if name == "ray":
        return RayExecutor(address, workers)
    raise InputError(f"unknown executor '{name}' (choose from {', '.join(EXECUTORS)})")
