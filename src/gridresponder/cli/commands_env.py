"""Environment commands: ``baseline`` (evaluate the baseline policies on held-out days)."""

from __future__ import annotations

from typing import Annotated

import typer
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn
from rich.table import Table

from gridresponder.cli import checks
from gridresponder.cli._common import console, err_console, print_json
from gridresponder.errors import InputError

_CHOICES = ("noop", "rule", "greedy", "all")


def baseline(
    case: Annotated[str, typer.Option("--case", help="case name (wscc9, ieee24, ...)")],
    scenario: Annotated[str, typer.Option("--scenario", help="scenario name")] = "normal",
    policy: Annotated[str, typer.Option("--policy", help="noop, rule, greedy or all")] = "all",
    days: Annotated[int, typer.Option("--days", help="held-out days spread over the year")] = 5,
    seed: Annotated[int, typer.Option("--seed", help="day i is reset with seed + i")] = 0,
    json_out: Annotated[bool, typer.Option("--json", help="print one JSON object")] = False,
) -> None:
    """Evaluate baseline policies on the Volt-Var env: per-day averages of reward and violations."""
    from gridresponder.agents.baselines import POLICY_NAMES
    from gridresponder.agents.evaluate import METRICS, evaluate_policies

    if policy not in _CHOICES:
        msg = f"unknown policy '{policy}' (choose from {', '.join(_CHOICES)})"
        raise InputError(msg)
    checks.count("--days", days)
    checks.seed("--seed", seed)
    names = list(POLICY_NAMES) if policy == "all" else [policy]
    progress = Progress(
        TextColumn("[bold]baseline"),
        BarColumn(),
        MofNCompleteColumn(),
        TimeElapsedColumn(),
        console=err_console,
        transient=True,
        disable=not err_console.is_terminal,
    )
    with progress:
        task = progress.add_task("days", total=len(names) * days)
        result = evaluate_policies(
            case, scenario, names, days, seed, progress=lambda n: progress.advance(task, n)
        )
    if json_out:
        print_json(result)
        return
    table = Table("policy", *METRICS, title=f"{case} / {scenario}, {days} held-out days")
    for name, m in result["policies"].items():
        table.add_row(name, *(f"{m[k]:.4g}" for k in METRICS))
    console.print(table)


def register(app: typer.Typer) -> None:
    """Add the env commands to the app."""
    app.command("baseline")(baseline)
