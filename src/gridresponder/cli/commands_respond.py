"""``gridresponder run`` and ``gridresponder testbed``: the response pipeline over a day."""

from __future__ import annotations

import signal
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Annotated, Any

import typer
from rich.table import Table

from gridresponder.cli._common import console, err_console, print_json


def run(
    case: Annotated[str, typer.Option(help="case name")] = "wscc9",
    scenario: Annotated[str, typer.Option(help="scenario name")] = "dos-battery1",
    day: Annotated[
        int, typer.Option(help="day of the year 0-363 (default: a held-out winter weekday)")
    ] = 9,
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
    live: Annotated[
        bool,
        typer.Option(
            "--live",
            help="the grid simulator serves DNP3 outstations over TCP on 127.0.0.1; "
            "the engine is their master",
        ),
    ] = False,
    live_port: Annotated[
        int, typer.Option(help="first outstation port in --live mode (0: free ports)")
    ] = 20000,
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
        live=live,
        live_base_port=live_port,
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
    try:
        summary = engine.run(run_id=run_id, report_dir=report_dir, on_hour=on_hour)
    finally:
        engine.close()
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


def serve_hmi_thread(db: Path, port: int) -> tuple[str, Callable[[], None]]:
    """Serve the HMI on 127.0.0.1:``port`` (0: free) in a thread; ``(url, stop_it)``.

    Raises:
        InputError: the server did not start (port taken).
    """
    import socket

    import uvicorn

    from gridresponder.errors import InputError
    from gridresponder.hmi import create_app

    sock = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    try:
        sock.bind(("127.0.0.1", port))
    except OSError as exc:
        sock.close()
        raise InputError(f"HMI port 127.0.0.1:{port} unavailable: {exc.strerror}") from None
    config = uvicorn.Config(
        create_app(db),
        host="127.0.0.1",
        port=sock.getsockname()[1],
        log_level="warning",
        timeout_graceful_shutdown=2,
    )
    server = uvicorn.Server(config)
    thread = threading.Thread(
        target=server.run, kwargs={"sockets": [sock]}, name="hmi", daemon=True
    )
    thread.start()
    deadline = time.monotonic() + 20.0
    while not server.started and thread.is_alive() and time.monotonic() < deadline:
        time.sleep(0.02)

    def stop_it() -> None:
        server.should_exit = True
        thread.join(10.0)
        sock.close()

    if not server.started:
        stop_it()
        raise InputError(f"the HMI did not start on 127.0.0.1:{port}")
    return f"http://127.0.0.1:{sock.getsockname()[1]}/", stop_it


def testbed(
    case: Annotated[str, typer.Option(help="case name")] = "wscc9",
    scenario: Annotated[str, typer.Option(help="scenario name")] = "dos-battery1",
    speed: Annotated[
        float, typer.Option(help="wall seconds per simulated hour (operator decision time)")
    ] = 10.0,
    duration: Annotated[
        float | None, typer.Option(help="stop after this many seconds (default: Ctrl-C)")
    ] = None,
    port: Annotated[int, typer.Option(help="HMI port on 127.0.0.1 (0: a free one)")] = 8000,
    dnp3_port: Annotated[
        int, typer.Option(help="first DNP3 outstation port on 127.0.0.1 (0: free ports)")
    ] = 20000,
    db: Annotated[Path, typer.Option(help="SQLite event store")] = Path("gridresponder.sqlite"),
    day: Annotated[
        int, typer.Option(help="day of the year 0-363 (default: a held-out winter weekday)")
    ] = 9,
    seed: Annotated[int, typer.Option(help="simulator seed")] = 0,
    policy: Annotated[str, typer.Option(help="pretrained or search")] = "pretrained",
    json_out: Annotated[bool, typer.Option("--json")] = False,
) -> None:
    """The live testbed: grid simulator + DNP3 outstations on loopback, attacker, IDS, engine, HMI.

    With no operator in --db, one named ``operator`` is created and its generated password
    printed once (or create one first with ``gridresponder users add``). Ctrl-C (SIGINT) or
    SIGTERM, or the end of --duration, shuts everything down.
    """
    from gridresponder.respond.testbed import TestbedConfig, run_testbed

    cfg = TestbedConfig(
        case=case,
        scenario=scenario,
        db=db,
        speed_s_per_hour=speed,
        duration_s=duration,
        port=port,
        base_port=dnp3_port,
        day=day,
        seed=seed,
        policy=policy,
    )
    stop = threading.Event()

    def on_signal(signum: int, frame: object) -> None:
        del frame
        err_console.print(f"signal {signum}: shutting down")
        stop.set()

    previous = {s: signal.signal(s, on_signal) for s in (signal.SIGINT, signal.SIGTERM)}

    def ready(url: str, password: str | None) -> None:
        err_console.print(f"HMI at {url}")
        if password is not None:
            err_console.print(f"operator 'operator' created; password (shown once): {password}")

    def hour(e: dict[str, Any]) -> None:
        if not json_out:
            err_console.print(
                f"hour {e['hour']}: {e['status']} {e['disturbance']} alerts {e['alerts']} "
                f"recommendations {e['recommendations']} applied {e['commands']}"
            )

    try:
        out = run_testbed(cfg, stop, serve_hmi=serve_hmi_thread, on_ready=ready, on_hour=hour)
    finally:
        for s, h in previous.items():
            signal.signal(s, h)
    if json_out:
        print_json(out)
    else:
        console.print(f"testbed done: {out['hours_done']} hours, finished {out['finished']}")


def register(app: typer.Typer) -> None:
    """Attach ``run`` and ``testbed``."""
    app.command("run")(run)
    app.command("testbed")(testbed)
