"""``gridresponder run``: the response pipeline over a day (the main job)."""

from __future__ import annotations

import threading
from pathlib import Path
from typing import Annotated, Any

import typer
from rich.table import Table

from gridresponder.cli._common import console, err_console, print_json


def run(
    case: Annotated[str, typer.Option(help="case name")] = "wscc9",
    scenario: Annotated[str, typer.Option(help="scenario name")] = "dos-battery1",
    day: Annotated[int, typer.Option(help="day of the year 0-363")] = 8,
    seed: Annotated[int, typer.Option(help="simulator seed")] = 0,
    auto_apply: Annotated[
        bool, typer.Option("--auto-apply", help="approve every recommendation")
    ] = False,
    db: Annotated[Path, typer.Option(help="SQLite event store")] = Path("gridresponder.sqlite"),
    report: Annotated[Path | None, typer.Option(help="report folder (HTML + PNG)")] = None,
    policy: Annotated[str, typer.Option(help="pretrained or search")] = "pretrained",
    hmi: Annotated[
        bool, typer.Option("--hmi", help="serve the operator HMI during the run")
    ] = False,
    port: Annotated[int, typer.Option(help="HMI port on 127.0.0.1")] = 8000,
    decision_timeout: Annotated[
        float, typer.Option(help="seconds to wait each hour for operator decisions")
    ] = 0.0,
    resume: Annotated[bool, typer.Option(help="resume the latest unfinished run in --db")] = True,
    json_out: Annotated[bool, typer.Option("--json")] = False,
) -> None:
    """Run the response engine hour by hour over a day; every event goes to the store."""
    from gridresponder.respond.engine import EngineConfig, ResponseEngine
    from gridresponder.respond.store import EventStore

    db.parent.mkdir(parents=True, exist_ok=True)
    store = EventStore.open(db)
    cfg = EngineConfig(
        case=case,
        scenario=scenario,
        day=day,
        seed=seed,
        auto_apply=auto_apply,
        decision_timeout_s=decision_timeout,
        policy=policy,
    )
    server = None
    if hmi:
        server = _serve_hmi(db, port)
        err_console.print(f"HMI at http://127.0.0.1:{port}/")
    engine = ResponseEngine(cfg, store)
    run_id = None
    if resume:
        last = store.latest_run()
        if (
            last is not None
            and last.status == "running"
            and (last.case, last.scenario) == (case, scenario)
        ):
            run_id = last.id
            err_console.print(f"resuming run {run_id} at hour {last.current_hour}")
    table = Table(
        "hour",
        "state",
        "disturbance",
        "alerts",
        "recommendations",
        "applied",
        title=f"GridResponder: {case} / {scenario}, day {day}",
    )

    def on_hour(e: dict[str, Any]) -> None:
        style = "green" if e["status"] == "normal" else "red"
        row = (
            str(e["hour"]),
            f"[{style}]{e['status']}[/{style}]",
            e["disturbance"],
            str(e["alerts"]),
            str(e["recommendations"]),
            e["commands"],
        )
        table.add_row(*row)
        if not json_out:
            err_console.print(" | ".join(r for r in row))

    report_dir = report or Path("runs") / f"report-{case}-{scenario}"
    summary = engine.run(run_id=run_id, report_dir=report_dir, on_hour=on_hour)
    if server is not None:
        server.should_exit = True
    if json_out:
        print_json({k: v for k, v in summary.to_dict().items()})
        return
    console.print(table)
    console.print(
        f"violations (bus-hours): {summary.violations_without_engine} without the engine → "
        f"{summary.violations_with_engine} with it; commands {summary.commands_delivered}/"
        f"{summary.commands_sent} delivered; detection delay {summary.detection_delay_hours} h; "
        f"report {report_dir / 'report.html'}"
    )


def _serve_hmi(db: Path, port: int) -> Any:
    import uvicorn

    from gridresponder.hmi import create_app

    config = uvicorn.Config(create_app(db), host="127.0.0.1", port=port, log_level="warning")
    server = uvicorn.Server(config)
    threading.Thread(target=server.run, daemon=True).start()
    return server


def register(app: typer.Typer) -> None:
    """Attach ``run``."""
    app.command("run")(run)
