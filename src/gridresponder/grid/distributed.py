"""Contingency screening on Ray: the same screen, split into batches across workers.

Ray is an optional extra (``pip install .[ray]``). Each task builds its own engine for the
case and solves one batch of contingencies with
:func:`~gridresponder.grid.screening.screen_combos`; the batches are merged and ranked exactly
as the local screen ranks them, so both executors return identical results.
"""

from __future__ import annotations

import itertools
import logging
from typing import Any

from gridresponder.cases import Case
from gridresponder.errors import InputError
from gridresponder.grid.screening import (
    ContingencyResult,
    OutageElement,
    outage_elements,
    screen_combos,
)

logger = logging.getLogger(__name__)


def require_ray() -> Any:
    """Import Ray or fail with a one-line error naming the extra to install.

    Raises:
        InputError: Ray is not installed.
    """
    try:
        import ray
    except ImportError:
        msg = "the ray executor needs Ray: pip install 'gridresponder[ray]'"
        raise InputError(msg) from None
    return ray


def _batches(
    combos: list[tuple[OutageElement, ...]], n_batches: int
) -> list[list[tuple[OutageElement, ...]]]:
    size = max(1, -(-len(combos) // n_batches))
    return [combos[i : i + size] for i in range(0, len(combos), size)]


def screen_ray(
    case: Case,
    *,
    order: int = 1,
    load_scale: float = 1.0,
    address: str | None = None,
    n_batches: int | None = None,
) -> list[ContingencyResult]:
    """Screen every N-``order`` outage on Ray; identical results to ``screen(...)``.

    Args:
        case: the case.
        order: 1 or 2.
        load_scale: multiplier on base loads and dispatch.
        address: a running cluster (``ray://host:10001`` or ``auto``); None starts a local
            Ray with this machine's CPUs (and shuts it down afterwards).
        n_batches: batches to split into (default: 4 per available CPU).

    Raises:
        InputError: Ray missing, or an order outside {1, 2}.
    """
    if order not in (1, 2):
        msg = f"order must be 1 or 2, got {order}"
        raise InputError(msg)
    ray = require_ray()
    elements = outage_elements(case)
    combos: list[tuple[OutageElement, ...]] = [(e,) for e in elements]
    if order == 2:
        combos += list(itertools.combinations(elements, 2))
    started_here = not ray.is_initialized()
    if started_here:
        # address=None: a new local instance, never some other cluster found on the machine
        ray.init(address=address or "local", include_dashboard=False, log_to_driver=False)
    try:
        cpus = int(ray.cluster_resources().get("CPU", 1))
        batches = _batches(combos, n_batches or 4 * cpus)

        @ray.remote
        def _task(batch: list[tuple[OutageElement, ...]]) -> list[ContingencyResult]:
            return screen_combos(case, batch, load_scale=load_scale)

        parts = ray.get([_task.remote(b) for b in batches])
        logger.info("screened %d contingencies in %d Ray tasks", len(combos), len(batches))
    finally:
        if started_here:
            ray.shutdown()
    results = [r for part in parts for r in part]
    results.sort(key=ContingencyResult.sort_key)
    return results
