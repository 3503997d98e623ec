"""``gridresponder sweep``: a grid of train + evaluate jobs on a process pool or on Ray."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Annotated, Any

import typer
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn
from rich.table import Table

from gridresponder.cli import checks
from gridresponder.cli._common import console, err_console, print_json


def _f(v: Any) -> str:
    return "–" if isinstance(v, float) and math.isnan(v) else f"{v:.4g}"


def sweep(
    config: Annotated[Path, typer.Option("--config", help="sweep TOML ([sweep], [train])")],
    out: Annotated[Path, typer.Option("--out", help="sweep folder (restart-safe)")],
    executor: Annotated[str, typer.Option("--executor", help="local (default) or ray")] = "local",
    address: Annotated[
        str | None, typer.Option("--address", help="Ray cluster HOST:PORT (with --executor ray)")
    ] = None,
    workers: Annotated[
        int | None, typer.Option("--workers", help="parallel jobs (default: CPU count)")
    ] = None,
    json_out: Annotated[bool, typer.Option("--json", help="print one JSON object")] = False,
) -> None:
    """Train and evaluate every job of a sweep; write results.csv, results.md, summary.png."""
    checks.input_file("--config", config)
    checks.output_dir("--out", out)
    if workers is not None:
        checks.count("--workers", workers)
    from gridresponder.agents.executors import make_executor
    from gridresponder.agents.sweep import load_sweep, run_sweep

    spec = load_sweep(config)
    ex = make_executor(executor, workers=workers, address=address)
    progress = Progress(
        TextColumn("[bold]sweep"), BarColumn(), MofNCompleteColumn(), TimeElapsedColumn(),
        TextColumn("{task.description}"),
        console=err_console, transient=True, disable=not err_console.is_terminal,
    )  # fmt: skip
    with progress, ex:
        task = progress.add_task("", total=len(spec.jobs))

        def on_job(job: Any, status: str) -> None:
            if status != "retry":
                progress.advance(task, 1)
            progress.update(task, description=f"{status} {job.id}")

        report = run_sweep(spec, out, ex, on_job=on_job)
    summary = {
        "out": str(report.out_dir),
        "executor": executor,
        "jobs": len(report.rows),
        "executed": report.executed,
        "skipped": report.skipped,
        "failed": report.failed,
        "wall_s": round(report.wall_s, 2),
        "results_csv": str(report.out_dir / "results.csv"),
        "rows": list(report.rows),
        "aggregates": list(report.aggregates),
    }
    if json_out:
        print_json(summary)
        return
    table = Table("configuration", "seeds", "mean_reward", "violations", "max_dev_pu",
                  "train_wall_s", "failed", title=f"sweep {config.name}")  # fmt: skip
    for a in report.aggregates:
        label = f"{a['case']}/{a['scenario']} {a['algo']} {'rid' if a['rid'] else 'full'}"
        table.add_row(
            label, str(a["n_seeds"]),
            *(f"{_f(a[m + '_mean'])} ± {_f(a[m + '_std'])}"
              for m in ("mean_reward", "violations", "max_dev_pu", "train_wall_s")),
            str(a["n_failed"]),
        )  # fmt: skip
    console.print(table)
    for r in report.rows:
        if r["failed"]:
            console.print(f"[red]failed[/red] {r['id']}: {r['failed']}")
    console.print(
        f"{len(report.rows)} jobs ({report.executed} run, {report.skipped} reused, "
        f"{report.failed} failed) in {report.wall_s:.1f} s → {report.out_dir / 'results.csv'}"
    )


def register(app: typer.Typer) -> None:
    """Add the ``sweep`` command to the app."""
    app.command("sweep")(sweep)
