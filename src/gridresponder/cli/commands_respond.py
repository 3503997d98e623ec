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
    scenario: Annotated[
        str, typer.Option(help="predefined scenario name or a scenario TOML file")
    ] = "dos-battery1",
    day: Annotated[
        int | None,
        typer.Option(help="day of the year 0-363 (default: the first day of the test split)"),
    ] = None,
    days_split: Annotated[
        str | None,
        typer.Option(
            help="run --days days of this split (train, validation, test), spread evenly over it"
        ),
    ] = None,
    days: Annotated[int, typer.Option(help="how many days of --days-split")] = 20,
    seed: Annotated[int, typer.Option(help="the plant's seed")] = 0,
    auto_apply: Annotated[
        bool, typer.Option("--auto-apply", help="approve every recommendation")
    ] = False,
    db: Annotated[Path, typer.Option(help="SQLite event store")] = Path("gridresponder.sqlite"),
    report: Annotated[Path | None, typer.Option(help="report folder (HTML + PNG)")] = None,
    rid: Annotated[bool, typer.Option("--rid", help="let only RID's acting devices act")] = False,
    detector: Annotated[
        bool,
        typer.Option(
            "--detector", help="fuse the online detector (fitted on training days, per case)"
        ),
    ] = False,
    hmi: Annotated[
        bool, typer.Option("--hmi", help="serve the operator HMI during the run")
    ] = False,
    port: Annotated[int, typer.Option(help="HMI port on 127.0.0.1")] = 8000,
    decision_timeout: Annotated[
        float, typer.Option(help="seconds to wait each hour for operator decisions")
    ] = 0.0,
    live: Annotated[
        bool,
        typer.Option(
            "--live",
            help="the plant serves its DNP3 outstations over TCP on 127.0.0.1; "
            "the engine is their master",
        ),
    ] = False,
    live_port: Annotated[
        int, typer.Option(help="first outstation port in --live mode (0: free ports)")
    ] = 0,
    new_run: Annotated[
        bool,
        typer.Option(
            "--new-run",
            help="start afresh even if --db holds an unfinished run (it is marked aborted); "
            "without it, an unfinished run of the same options is resumed",
        ),
    ] = False,
    policy: Annotated[
        str,
        typer.Option(
            help="pretrained (the trained policy, refined by the greedy planner, the best by "
            "predicted objective kept each hour), agent (the trained policy's plan, sent only "
            "where the model predicts it beats holding: no search), greedy (the planner "
            "alone) or auto (pretrained where a policy is at hand, else greedy)"
        ),
    ] = "auto",
    model: Annotated[
        str,
        typer.Option(
            help="a trained model (.zip or run folder of `gridresponder train`) instead of "
            "the case's shipped policy"
        ),
    ] = "",
    score: Annotated[
        bool,
        typer.Option(
            "--score",
            help="also run the mpc yardstick on each day's plant (same day, scenario and seed) "
            "and report the normalised score (R_engine - R_noop) / (R_mpc - R_noop)",
        ),
    ] = False,
    json_out: Annotated[bool, typer.Option("--json")] = False,
) -> None:
    """Run the response engine against the plant hour by hour; score the day from the truth.

    A run killed mid-day is resumed by the same command: the plant is rebuilt where it was,
    and every command is sent exactly once.
    """
    from gridresponder.cli import checks
    from gridresponder.cli._common import outstation_count
    from gridresponder.errors import InputError

    if day is not None:
        checks.day("--day", day)
    checks.count("--days", days)
    checks.seed("--seed", seed)
    checks.sqlite_file("--db", db)
    if report is not None:
        checks.output_dir("--report", report)
    checks.port("--port", port, allow_zero=True)
    checks.seconds("--decision-timeout", decision_timeout)
    checks.port("--live-port", live_port, allow_zero=True)
    from gridresponder.respond.policy_step import ENGINE_POLICIES

    if policy not in ENGINE_POLICIES:
        raise InputError(f"--policy must be one of {', '.join(ENGINE_POLICIES)}, got {policy!r}")
    if hmi and not auto_apply and decision_timeout <= 0:
        raise InputError(
            "--hmi without --auto-apply needs --decision-timeout > 0 "
            "(seconds the engine waits each hour for the operator's decision)"
        )
    from gridresponder.cases import load_case
    from gridresponder.cases.calendar import TEST_DAYS, spread_days
    from gridresponder.cases.scenarios import get_scenario, resolve
    from gridresponder.respond.policy_step import check_engine_policy
    from gridresponder.respond.store import EventStore
    from gridresponder.sim.run import RunConfig, run_day, run_identity
    from gridresponder.sim.summary_stats import mean_summary

    c = load_case(case)
    resolve(get_scenario(c.name, scenario), c)  # a bad scenario fails here, before any work
    check_engine_policy(c, policy, model, given=case)
    if live:
        checks.port_block("--live-port", live_port, outstation_count(c))
    if days_split is not None:
        if day is not None:
            raise InputError("give --day or --days-split, not both")
        run_days = list(spread_days(days_split, days))
    else:
        d = TEST_DAYS[0] if day is None else day
        if not 0 <= d <= 363:
            raise InputError(f"--day must be in 0..363, got {d}")
        run_days = [d]
    report_dir = report or Path("runs") / f"report-{c.name}-{Path(scenario).stem}"
    if len(run_days) == 1:  # the report is written after the whole day: check it now
        checks.output_dir("--report", report_dir)
    db.parent.mkdir(parents=True, exist_ok=True)
    store = EventStore.open(db)
    stop_hmi: Callable[[], None] | None = None
    if hmi:  # binds first: a port in use fails here, in one line, before the run starts
        url, stop_hmi = serve_hmi_thread(db, port)
        err_console.print(f"HMI at {url}")
    table = Table(
        "hour",
        "state",
        "disturbance",
        "alerts",
        "recommendations",
        "applied",
        title=f"GridResponder: {case} / {scenario}, day {run_days[0]}",
    )

    def on_hour(rec: Any) -> None:
        e = rec.entry()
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
        if not json_out and len(run_days) == 1:
            err_console.print(" | ".join(r for r in row))

    summaries = []
    configs = [
        RunConfig(
            case=case,  # as given: a shipped name or a spec file's path
            scenario=scenario,
            day=d,
            seed=seed,
            live=live,
            auto_apply=auto_apply,
            decision_timeout_s=decision_timeout,
            use_rid=rid,
            use_detector=detector,
            base_port=live_port,
            policy=policy,
            model=model,
        )
        for d in run_days
    ]
    scen = get_scenario(c.name, scenario)
    identities = [run_identity(cfg, scen) for cfg in configs]
    for k, (d, cfg) in enumerate(zip(run_days, configs, strict=True)):
        one = len(run_days) == 1
        result = run_day(
            cfg,
            store,
            report_dir=report_dir if one else None,
            on_hour=on_hour,
            new_run=new_run and k == 0,
            later=identities[k + 1 :],
        )
        summaries.append(result.summary.to_dict())
        if not one and not json_out:
            s = result.summary
            err_console.print(
                f"day {d}: violations {s.violations_without_engine} → {s.violations_with_engine}, "
                f"commands to unreachable {s.commands_to_unreachable}, "
                f"false alerts {s.false_alerts}"
            )
    if stop_hmi is not None:
        stop_hmi()
    summary = summaries[0] if len(summaries) == 1 else mean_summary(summaries)
    if score:
        from gridresponder.sim.yardstick import SCORE_YARDSTICK, with_yardstick, yardstick_days

        yard = yardstick_days(c, scen, run_days, seed)
        if not json_out:
            for d, y in zip(run_days, yard, strict=True):
                err_console.print(f"day {d}: {SCORE_YARDSTICK} R = {y.reward:.4f}")
        summary = with_yardstick(summary, yard)
    if json_out:
        print_json(summary)
        return
    if len(summaries) == 1:
        console.print(table)
    console.print(
        f"violations (bus-hours): {summary['violations_without_engine']} without the engine → "
        f"{summary['violations_with_engine']} with it; commands {summary['commands_delivered']}/"
        f"{summary['commands_sent']} delivered, {summary['commands_to_unreachable']} to "
        f"unreachable outstations; false alerts {summary['false_alerts']}; detection delays "
        f"{summary['detection_delays_hours']} h"
        + (f"; report {report_dir / 'report.html'}" if len(summaries) == 1 else "")
    )
    r_with, r_without = summary["reward_with_engine"], summary["reward_without_engine"]
    line = f"reward R: {r_without:.4f} without the engine → {r_with:.4f} with it"
    if score:
        sc = summary["score"]
        line += f"; mpc {summary['reward_mpc']:.4f}; score " + ("-" if sc is None else f"{sc:.3f}")
    console.print(line)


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
        proxy_headers=False,  # a client must not pick its own address by header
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
    scenario: Annotated[
        str, typer.Option(help="predefined scenario name or a scenario TOML file")
    ] = "dos-battery1",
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
        int | None,
        typer.Option(help="day of the year 0-363 (default: the first day of the test split)"),
    ] = None,
    seed: Annotated[int, typer.Option(help="the plant's seed")] = 0,
    new_run: Annotated[
        bool,
        typer.Option(
            "--new-run", help="start afresh even if --db holds an unfinished run (it is aborted)"
        ),
    ] = False,
    json_out: Annotated[bool, typer.Option("--json")] = False,
) -> None:
    """The live testbed: grid simulator + DNP3 outstations on loopback, attacker, IDS, engine, HMI.

    With no operator in --db, one named ``operator`` is created and its generated password
    printed once (or create one first with ``gridresponder users add``). Ctrl-C (SIGINT) or
    SIGTERM, or the end of --duration, shuts everything down.
    """
    from gridresponder.cli import checks
    from gridresponder.cli._common import outstation_count

    checks.seconds("--speed", speed)
    if duration is not None:
        checks.seconds("--duration", duration, positive=True)
    checks.port("--port", port, allow_zero=True)
    checks.port("--dnp3-port", dnp3_port, allow_zero=True)
    checks.sqlite_file("--db", db)
    if day is not None:
        checks.day("--day", day)
    checks.seed("--seed", seed)
    from gridresponder.cases import load_case
    from gridresponder.cases.calendar import TEST_DAYS
    from gridresponder.sim.testbed import TestbedConfig, run_testbed

    checks.port_block("--dnp3-port", dnp3_port, outstation_count(load_case(case)))

    cfg = TestbedConfig(
        case=case,
        scenario=scenario,
        db=db,
        speed_s_per_hour=speed,
        duration_s=duration,
        port=port,
        base_port=dnp3_port,
        day=TEST_DAYS[0] if day is None else day,
        seed=seed,
        new_run=new_run,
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
