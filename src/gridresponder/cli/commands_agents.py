"""Agent commands: ``train``, ``evaluate`` (against the baselines), ``reproduce`` (figures)."""

from __future__ import annotations

import sys
from pathlib import Path
from typing import TYPE_CHECKING, Annotated

import typer
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn
from rich.table import Table

from gridresponder.cli import checks
from gridresponder.cli._common import console, err_console, print_json
from gridresponder.errors import InputError

if TYPE_CHECKING:
    from gridresponder.agents.feedback import Rejection


def train(
    out: Annotated[Path, typer.Option("--out", help="run folder (runs/NAME)")],
    case: Annotated[str | None, typer.Option("--case", help="case name")] = None,
    scenario: Annotated[str | None, typer.Option("--scenario", help="scenario name")] = None,
    algo: Annotated[str | None, typer.Option("--algo", help="ppo, a2c or maskable-ppo")] = None,
    rid: Annotated[bool | None, typer.Option("--rid/--no-rid", help="RID-reduced env")] = None,
    comms: Annotated[
        str | None, typer.Option("--comms", help="auto, ideal, dos, dnp3, plant")
    ] = None,
    config: Annotated[Path | None, typer.Option("--config", help="TOML overrides")] = None,
    resume: Annotated[bool, typer.Option("--resume", help="continue from a checkpoint")] = False,
    total_steps: Annotated[int | None, typer.Option("--total-steps", help="env steps")] = None,
    seed: Annotated[int | None, typer.Option("--seed", help="seed")] = None,
    json_out: Annotated[bool, typer.Option("--json", help="print one JSON object")] = False,
    feedback: Annotated[
        Path | None, typer.Option("--feedback", help="event store DB: fine-tune on rejections")
    ] = None,
    model: Annotated[
        str | None, typer.Option("--model", help="with --feedback: run folder, .zip, 'pretrained'")
    ] = None,
    penalty: Annotated[float, typer.Option("--feedback-penalty", help="env reward units")] = 0.05,
    radius_pu: Annotated[float, typer.Option("--feedback-radius-pu", help="L2, p.u.")] = 0.05,
    hours: Annotated[int, typer.Option("--feedback-hours", help="hour window ±")] = 1,
) -> None:
    """Train a Volt-Var agent (SB3 on CPU); logs, checkpoints and the model go to --out.

    With ``--feedback DB --model M``: fine-tune ``M`` for ``--total-steps`` (default 20000)
    with the operator's rejected actions penalized in similar states (docs/agents.md).
    """
    checks.output_dir("--out", out)
    if config is not None:
        checks.input_file("--config", config)
    if total_steps is not None:
        checks.count("--total-steps", total_steps)
    if seed is not None:
        checks.seed("--seed", seed)
    if feedback is not None:
        checks.input_file("--feedback", feedback)
    checks.number("--feedback-penalty", penalty, minimum=0.0)
    checks.number("--feedback-radius-pu", radius_pu, minimum=0.0)
    checks.count("--feedback-hours", hours, minimum=0, maximum=12)
    from gridresponder.agents.config import load_config
    from gridresponder.agents.train import train as run_train

    if feedback is not None or model is not None:
        _finetune(out, feedback, model, case, scenario, total_steps, seed,
                  (penalty, radius_pu, hours), json_out)  # fmt: skip
        return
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


def _finetune(
    out: Path, db: Path | None, model: str | None, case: str | None, scenario: str | None,
    total_steps: int | None, seed: int | None, fb: tuple[float, float, int], json_out: bool,
) -> None:  # fmt: skip
    from gridresponder.agents.evaluate_agent import resolve_agent
    from gridresponder.agents.feedback import FeedbackSettings, read_rejections
    from gridresponder.agents.finetune import finetune

    if db is None or model is None:
        raise InputError("fine-tuning needs both --feedback DB and --model")
    if model == "pretrained" and (case is None or scenario is None):
        raise InputError("--model pretrained needs --case and --scenario")
    if case is not None:
        agent = resolve_agent(model, case, scenario or "normal")
    else:
        from gridresponder.agents.policy import load_agent

        agent = load_agent(model)
    rejections = read_rejections(db, agent.case)
    settings = FeedbackSettings(*fb)
    result = finetune(agent, model, rejections, out, total_steps or 20_000, settings, seed=seed,
                      command="gridresponder " + " ".join(sys.argv[1:]),
                      progress=err_console.is_terminal)  # fmt: skip
    summary = {"out": str(result.out_dir), "model": str(result.model_path),
               "rejections": len(rejections), "num_timesteps": result.num_timesteps,
               "wall_time_s": round(result.wall_time_s, 2)}  # fmt: skip
    if json_out:
        print_json(summary)
        return
    console.print(
        f"fine-tuned {model} on {len(rejections)} rejection(s): "
        f"{result.num_timesteps} steps in {result.wall_time_s:.1f} s → {out}"
    )


def evaluate(
    case: Annotated[str, typer.Option("--case", help="case name")],
    model: Annotated[
        str, typer.Option("--model", help="model .zip, run folder, 'pretrained' or 'none'")
    ] = "pretrained",
    scenario: Annotated[
        str | None, typer.Option("--scenario", help="scenario name or TOML file")
    ] = None,
    family: Annotated[
        str | None, typer.Option("--family", help="scenario family, or 'all' (see docs)")
    ] = None,
    days_split: Annotated[
        str, typer.Option("--days-split", help="validation (choosing) or test (reporting)")
    ] = "test",
    days: Annotated[int, typer.Option("--days", help="days spread over the split")] = 20,
    policies: Annotated[
        str,
        typer.Option(
            "--policies",
            help="yardsticks, comma-separated (noop,rule,greedy,exhaustive-local,mpc) or 'all'",
        ),
    ] = "all",
    seed: Annotated[int, typer.Option("--seed", help="day i is reset with seed + i")] = 0,
    comms: Annotated[
        str,
        typer.Option(
            "--comms",
            help="dos (the DoS channel) or plant (the plant behind its "
            "SCADA network: the agent sees noisy RTU telemetry)",
        ),
    ] = "dos",
    json_out: Annotated[bool, typer.Option("--json", help="print one JSON object")] = False,
    feedback: Annotated[
        Path | None, typer.Option("--feedback", help="event store DB: rejected-action check")
    ] = None,
    radius_pu: Annotated[float, typer.Option("--feedback-radius-pu", help="L2, p.u.")] = 0.05,
    hours: Annotated[int, typer.Option("--feedback-hours", help="hour window ±")] = 1,
) -> None:
    """Evaluate a trained agent and the yardsticks on the same days of a split.

    ``--scenario`` (a name or file) or ``--family`` (a generated family, or ``all``), not
    both (default ``--scenario normal``). Every policy's ``score`` is
    ``(R - R_noop) / (R_mpc - R_noop)`` when noop and mpc are run. With ``--feedback DB``:
    also how often the model (and, for a fine-tuned model, its base) commands a rejected
    action in a rejected state on those days (``"feedback"`` key).
    """
    checks.count("--days", days)
    checks.seed("--seed", seed)
    from gridresponder.agents.evaluate import EVAL_COMMS

    if comms not in EVAL_COMMS:
        raise InputError(f"--comms must be {' or '.join(EVAL_COMMS)}, got {comms!r}")
    if feedback is not None:
        checks.input_file("--feedback", feedback)
    checks.number("--feedback-radius-pu", radius_pu, minimum=0.0)
    checks.count("--feedback-hours", hours, minimum=0, maximum=12)
    if scenario is not None and family is not None:
        raise InputError("--scenario and --family are exclusive: give one")
    if feedback is not None and (family is not None or model == "none"):
        raise InputError("--feedback needs a --model and a --scenario")
    from gridresponder.agents.evaluate import METRICS, eval_families
    from gridresponder.agents.evaluate_agent import evaluate_agent, evaluation_days
    from gridresponder.agents.feedback import read_rejections
    from gridresponder.agents.yardsticks import YARDSTICK_NAMES

    names = list(YARDSTICK_NAMES) if policies == "all" else [
        p.strip() for p in policies.split(",") if p.strip()
    ]  # fmt: skip
    bad = [n for n in names if n not in YARDSTICK_NAMES]
    if bad or not names:
        known = ", ".join(YARDSTICK_NAMES)
        raise InputError(f"--policies: unknown yardstick {bad[0]!r} (known: {known}, all)"
                         if bad else f"--policies: name at least one of {known}")  # fmt: skip
    fams: list[str] = []
    if family is not None:
        known_f = eval_families(case)
        if family != "all" and family not in known_f:
            raise InputError(f"--family: unknown family {family!r} "
                             f"(known: {', '.join(known_f)}, all)")  # fmt: skip
        fams = list(known_f) if family == "all" else [family]
    evaluation_days(days_split, days, None)  # the split and count, before loading anything
    scen = scenario if scenario is not None or fams else "normal"
    # a bad store fails here, not after the days are evaluated
    rejections = None if feedback is None else read_rejections(feedback, case)
    n_pol = len(names) + (model != "none")
    progress = Progress(
        TextColumn("[bold]evaluate"), BarColumn(), MofNCompleteColumn(), TimeElapsedColumn(),
        console=err_console, transient=True, disable=not err_console.is_terminal,
    )  # fmt: skip
    with progress:
        task = progress.add_task("days", total=n_pol * days * max(len(fams), 1))
        result = evaluate_agent(
            None if model == "none" else model, case, scenario=scen, families=fams,
            days=days, split=days_split, seed=seed, yardsticks=names,
            progress=lambda n: progress.advance(task, n), comms=comms,
        )  # fmt: skip
    if rejections is not None and scen is not None:
        result["feedback"] = _feedback_check(model, case, scen, rejections, result["days"],
                                             seed, (radius_pu, hours))  # fmt: skip
    if json_out:
        print_json(result)
        return
    tables = (
        {scen: result["policies"]} if scen is not None
        else {f: r["policies"] for f, r in result["families"].items()}
    )  # fmt: skip
    for label, pols in tables.items():
        title = f"{case} / {label}, {days} {days_split} days"
        table = Table("policy", *METRICS, "score", title=title)
        for name, m in pols.items():
            score = "–" if m["score"] is None else f"{m['score']:.3f}"
            table.add_row(name, *(f"{m[k]:.4g}" for k in METRICS), score)
        console.print(table)
    for name, chk in result.get("feedback", {}).items():
        console.print(f"feedback ({name}): rejected action in {chk['commanded_hours']} of "
                      f"{chk['near_hours']} rejected-state hours (rate {chk['rate']:.3f}), "
                      f"{chk['violations_per_day']:.3g} violations/day")  # fmt: skip


def _feedback_check(
    model: str, case: str, scenario: str, rejections: tuple[Rejection, ...], days: list[int],
    seed: int, fb: tuple[float, int],
) -> dict[str, dict[str, object]]:  # fmt: skip
    from gridresponder.agents.evaluate_agent import resolve_agent
    from gridresponder.agents.feedback import FeedbackSettings
    from gridresponder.agents.finetune import feedback_check

    settings = FeedbackSettings(radius_pu=fb[0], hour_window=fb[1])
    agent = resolve_agent(model, case, scenario)
    out = {"model": feedback_check(agent, rejections, days, settings, seed).to_dict()}
    base = agent.meta.get("fine_tuned_from")
    if base:
        base_agent = resolve_agent(str(base), case, scenario)
        out["base"] = feedback_check(base_agent, rejections, days, settings, seed).to_dict()
    return out


def reproduce(
    out: Annotated[Path, typer.Option("--out", help="folder for PNGs and summary.md")],
    quick: Annotated[bool, typer.Option("--quick", help="reduced budget (CI)")] = False,
    json_out: Annotated[bool, typer.Option("--json", help="print one JSON object")] = False,
) -> None:
    """Reproduce the paper's RL figures (3, 4, 7, 8, 9) and a Markdown summary."""
    checks.output_dir("--out", out)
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
