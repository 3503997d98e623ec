"""Agent commands: ``train``, ``evaluate`` (against the baselines), ``reproduce`` (figures)."""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Annotated

import typer
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn
from rich.table import Table

from gridresponder.cli._common import console, err_console, print_json
from gridresponder.errors import InputError


def train(
    out: Annotated[Path, typer.Option("--out", help="run folder (runs/NAME)")],
    case: Annotated[str | None, typer.Option("--case", help="case name")] = None,
    scenario: Annotated[str | None, typer.Option("--scenario", help="scenario name")] = None,
    algo: Annotated[str | None, typer.Option("--algo", help="ppo, a2c or maskable-ppo")] = None,
    rid: Annotated[bool | None, typer.Option("--rid/--no-rid", help="RID-reduced env")] = None,
    comms: Annotated[str | None, typer.Option("--comms", help="auto, ideal, dos, dnp3")] = None,
    config: Annotated[Path | None, typer.Option("--config", help="TOML overrides")] = None,
    resume: Annotated[bool, typer.Option("--resume", help="continue from a checkpoint")] = False,
    total_steps: Annotated[int | None, typer.Option("--total-steps", help="env steps")] = None,
    seed: Annotated[int | None, typer.Option("--seed", help="seed")] = None,
    json_out: Annotated[bool, typer.Option("--json", help="print one JSON object")] = False,
) -> None:
    """Train a Volt-Var agent (SB3 on CPU); logs, checkpoints and the model go to --out."""
    from gridresponder.agents.config import load_config
    from gridresponder.agents.train import train as run_train

    if resume:
        if config is not None:
            raise InputError("--resume reads the run's own config.toml: drop --config")
        base: Path | None = out / "config.toml"
        if not base.is_file():  # type: ignore[union-attr]
            raise InputError(f"nothing to resume in {out} (no config.toml)")
    else:
        base = config
    cfg = load_config(
        base, case=case, scenario=scenario, algo=algo, rid=rid, comms=comms,
        total_steps=total_steps, seed=seed,
    )  # fmt: skip
    command = "gridresponder " + " ".join(sys.argv[1:])
    result = run_train(cfg, out, resume=resume, progress=err_console.is_terminal, command=command)
    summary = {
        "out": str(result.out_dir),
        "model": str(result.model_path),
        "num_timesteps": result.num_timesteps,
        "wall_time_s": round(result.wall_time_s, 2),
        "steps_per_s": round(result.steps_per_s, 1),
        "resumed_from_steps": result.resumed_from_steps,
    }
    if json_out:
        print_json(summary)
        return
    console.print(
        f"trained {cfg.algo} on {cfg.case}/{cfg.scenario}{' (RID)' if cfg.rid else ''}: "
        f"{result.num_timesteps} steps in {result.wall_time_s:.1f} s → {result.model_path}"
    )


def evaluate(
    model: Annotated[str, typer.Option("--model", help="model .zip, run folder or 'pretrained'")],
    case: Annotated[str, typer.Option("--case", help="case name")],
    scenario: Annotated[str, typer.Option("--scenario", help="scenario name")] = "normal",
    days: Annotated[int, typer.Option("--days", help="held-out days spread over the year")] = 20,
    seed: Annotated[int, typer.Option("--seed", help="day i is reset with seed + i")] = 0,
    json_out: Annotated[bool, typer.Option("--json", help="print one JSON object")] = False,
) -> None:
    """Evaluate a trained agent and the baselines on the same held-out days."""
    from gridresponder.agents.baselines import POLICY_NAMES
    from gridresponder.agents.evaluate import METRICS
    from gridresponder.agents.evaluate_agent import evaluate_agent

    progress = Progress(
        TextColumn("[bold]evaluate"), BarColumn(), MofNCompleteColumn(), TimeElapsedColumn(),
        console=err_console, transient=True, disable=not err_console.is_terminal,
    )  # fmt: skip
    with progress:
        task = progress.add_task("days", total=(1 + len(POLICY_NAMES)) * days)
        result = evaluate_agent(
            model, case, scenario, days, seed, progress=lambda n: progress.advance(task, n)
        )
    if json_out:
        print_json(result)
        return
    table = Table("policy", *METRICS, title=f"{case} / {scenario}, {days} held-out days")
    for name, m in result["policies"].items():
        table.add_row(name, *(f"{m[k]:.4g}" for k in METRICS))
    console.print(table)


def reproduce(
    out: Annotated[Path, typer.Option("--out", help="folder for PNGs and summary.md")],
    quick: Annotated[bool, typer.Option("--quick", help="reduced budget (CI)")] = False,
    json_out: Annotated[bool, typer.Option("--json", help="print one JSON object")] = False,
) -> None:
    """Reproduce the paper's RL figures (3, 4, 7, 8, 9) and a Markdown summary."""
    from gridresponder.agents.reproduce import reproduce as run_reproduce

    result = run_reproduce(out, quick=quick, progress=err_console.is_terminal)
    if json_out:
        print_json(result)
        return
    console.print(f"wrote {len(result['figures'])} figures and {result['summary']}")


def register(app: typer.Typer) -> None:
    """Add the agent commands to the app."""
    app.command("train")(train)
    app.command("evaluate")(evaluate)
    app.command("reproduce")(reproduce)
