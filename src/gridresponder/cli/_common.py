"""Helpers shared by the CLI commands: JSON output, Rich console, progress."""

from __future__ import annotations

import json
import math
from typing import TYPE_CHECKING, Any

from rich.console import Console

if TYPE_CHECKING:
    from gridresponder.cases import Case

console = Console()
err_console = Console(stderr=True)


def _clean(obj: Any) -> Any:
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, dict):
        return {k: _clean(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [_clean(v) for v in obj]
    if hasattr(obj, "item") and callable(obj.item):  # numpy scalar
        return _clean(obj.item())
    return obj


def outstation_count(case: Case) -> int:
    """How many DNP3 outstations (so TCP ports, in live mode) the plant of ``case`` serves."""
    from gridresponder.cases.scada import ScadaSpec
    from gridresponder.cyber.points import build_point_map

    return len(build_point_map(ScadaSpec.of(case).device_rows()).outstations)


def print_json(obj: Any) -> None:
    """Print one JSON object on stdout and nothing else (NaN/inf → null)."""
    print(json.dumps(_clean(obj), indent=None, allow_nan=False))
