"""``gridresponder bench ...``: measured performance figures (never asserted in tests)."""

from __future__ import annotations

from typing import Annotated

import typer

from gridresponder.cli import checks
from gridresponder.cli._common import console, print_json

bench_app = typer.Typer(
    help="Benchmarks; each prints its figures (--json: one JSON object).", no_args_is_help=True
)


@bench_app.command("powerflow")
def bench_powerflow(
    case: Annotated[str, typer.Option(help="case name")] = "ieee24",
    n: Annotated[int, typer.Option(help="engine solves")] = 2000,
    n_pandapower: Annotated[int, typer.Option(help="pandapower.runpp solves (same inputs)")] = 40,
    seed: Annotated[int, typer.Option()] = 0,
    json_out: Annotated[bool, typer.Option("--json")] = False,
) -> None:
    """Engine vs ``pandapower.runpp`` per solve, on the same random setpoints."""
    checks.count("--n", n)
    checks.count("--n-pandapower", n_pandapower)
    checks.seed("--seed", seed)
    from gridresponder.cases import load_case
    from gridresponder.grid.bench import bench_powerflow as run

    res = run(load_case(case), n_engine=n, n_pandapower=n_pandapower, seed=seed)
    if json_out:
        print_json(res.to_dict())
    else:
        console.print(
            f"engine {res.engine_us:.1f} µs, pandapower {res.pandapower_us:.0f} µs, "
            f"speedup ×{res.speedup:.0f} (max |Δvm| {res.max_dvm_pu:.1e} pu)"
        )


@bench_app.command("rid")
def bench_rid(
    mode: Annotated[str, typer.Option(help="practical or exact tolerances")] = "practical",
    states: Annotated[int, typer.Option(help="worst buses monitored")] = 300,
    case: Annotated[list[str] | None, typer.Option(help="pandapower case(s)")] = None,
    paper: Annotated[bool, typer.Option(help="also time the three paper tables")] = True,
    json_out: Annotated[bool, typer.Option("--json")] = False,
) -> None:
    """Sensitivities + Peters–Wilkinson roles on large PEGASE cases (sparse factorizations)."""
    from gridresponder.errors import InputError
    from gridresponder.rid.bench import bench_rid_json

    if mode not in ("practical", "exact"):
        msg = f"--mode must be practical or exact, got '{mode}'"
        raise InputError(msg)
    checks.count("--states", states)
    names = tuple(case) if case else ("case2869pegase", "case9241pegase")
    out = bench_rid_json(names, n_states=states, mode=mode, paper_cases=paper)
    if json_out:
        print_json(out)
        return
    for r in out["cases"]:
        console.print(
            f"{r['case']}: {r['n_controllers']} controllers × {r['n_states']} states, "
            f"rank {r['rank']}: sensitivities {r['sensitivity_s']:.2f} s + roles "
            f"{r['roles_s']:.2f} s = {r['total_s']:.2f} s"
        )
    for p in out["paper"]:
        crit = ", ".join(p["critical"])
        console.print(f"{p['case']}/{p['scenario']}: critical {crit} ({p['seconds']:.2f} s)")


@bench_app.command("comms")
def bench_comms(
    steps: Annotated[int, typer.Option(help="simulated env steps per repeat")] = 2000,
    repeats: Annotated[int, typer.Option(help="repeats (best is reported)")] = 3,
    live_polls: Annotated[int, typer.Option(help="live loopback polls")] = 500,
    env_steps: Annotated[
        int, typer.Option(help="VoltVarEnv random-action steps per repeat and channel")
    ] = 1000,
    seed: Annotated[int, typer.Option()] = 0,
    json_out: Annotated[bool, typer.Option("--json")] = False,
) -> None:
    """Added cost per env step of the simulated DNP3 layer, and live loopback poll RTT.

    ``env_us_per_step``: µs per ``VoltVarEnv.step`` (random actions, resets included) on the
    DNP3 codec path (``codec``), its fast path (``fast``), the ideal channel (``ideal``) and a
    channel that does nothing through the env's general channel path (``noop``) and the env
    on the plant (``plant``: the plant's outstations, RTUs and power flow), per case;
    ``*_added_us`` are the differences to ``ideal``.
    """
    checks.count("--steps", steps)
    checks.count("--repeats", repeats)
    checks.count("--live-polls", live_polls)
    checks.count("--env-steps", env_steps)
    checks.seed("--seed", seed)
    import dataclasses

    from gridresponder.cyber.bench import bench_comms as run
    from gridresponder.env.bench_comms import bench_env_comms

    res = run(n_steps=steps, repeats=repeats, n_live_polls=live_polls, seed=seed)
    env = bench_env_comms(n_steps=env_steps, repeats=repeats, seed=seed)
    if json_out:
        print_json({**dataclasses.asdict(res), "env_us_per_step": env})
        return
    per_case = "; ".join(
        f"{case} ({e['outstations']} outstations): ideal {e['ideal']:.0f} µs, "
        f"{e['codec_added_us']:+.0f} codec, {e['fast_added_us']:+.0f} fast "
        f"({e['noop_added_us']:+.0f} no-op channel), plant {e['plant']:.0f} µs "
        f"({1e6 / e['plant']:.0f} steps/s)"
        for case, e in env.items()
    )
    console.print(
        f"simulated DNP3: {res.us_per_step_wscc9:.0f} µs/step (wscc9), "
        f"{res.us_per_step_ieee24:.0f} µs/step (ieee24), fast path "
        f"{res.us_per_step_wscc9_fast:.0f} / {res.us_per_step_ieee24_fast:.0f} µs; live RTT median "
        f"{res.live_rtt_median_ms:.3f} ms, p95 {res.live_rtt_p95_ms:.3f} ms\n"
        f"env step: {per_case}"
    )


@bench_app.command("env")
def bench_env(
    case: Annotated[str, typer.Option(help="case name")] = "ieee24",
    steps: Annotated[int, typer.Option(help="random-action steps through the env")] = 20_000,
    reference_steps: Annotated[int, typer.Option(help="steps through the pandapower env")] = 48,
    n_envs: Annotated[int, typer.Option(help="grids of the batched env")] = 64,
    seed: Annotated[int, typer.Option()] = 0,
    profile: Annotated[
        bool, typer.Option("--profile", help="only profile the batched step (cProfile, top 12)")
    ] = False,
    json_out: Annotated[bool, typer.Option("--json")] = False,
) -> None:
    """Env steps per second (ideal channel, random actions): single, batched, pandapower."""
    checks.count("--steps", steps)
    checks.count("--reference-steps", reference_steps)
    checks.count("--n-envs", n_envs)
    checks.seed("--seed", seed)
    from gridresponder.env.bench import bench_env as run
    from gridresponder.env.bench import profile_batched

    if profile:
        rows = profile_batched(case, n_envs, max(steps // n_envs, 1), seed)
        if json_out:
            print_json({"case": case, "n_envs": n_envs, "profile": rows})
            return
        for r in rows:
            console.print(
                f"{r['share']:6.1%}  {r['us_per_env_step']:7.2f} µs/grid-step  "
                f"{r['calls_per_step']:7.1f} calls/step  {r['function']}"
            )
        return

    out = run(case, steps, seed, n_reference_steps=reference_steps, n_envs=n_envs)
    if json_out:
        print_json(out)
        return
    console.print(
        f"{case}: single {out['steps_per_s']:.0f} steps/s; batched ({n_envs} grids) "
        f"{out['batched_steps_per_s']:.0f} steps/s, {out['batched_newton_us_per_step']:.0f} µs "
        f"of each step in Newton-Raphson; pandapower reference "
        f"{out['reference_steps_per_s']:.1f} steps/s; ratio ×{out['ratio']:.0f}"
    )


@bench_app.command("train")
def bench_train(
    case: Annotated[str, typer.Option(help="case name")] = "wscc9",
    scenario: Annotated[str, typer.Option(help="scenario name or file")] = "dos-battery1",
    steps: Annotated[int, typer.Option(help="env steps of training")] = 60_000,
    config: Annotated[
        str | None, typer.Option(help="training config TOML (defaults: TrainConfig's)")
    ] = None,
    vec_env: Annotated[str | None, typer.Option(help="batched, dummy or subproc")] = None,
    n_envs: Annotated[int | None, typer.Option(help="env copies")] = None,
    seed: Annotated[int, typer.Option()] = 0,
    json_out: Annotated[bool, typer.Option("--json")] = False,
) -> None:
    """PPO training throughput (env steps/s of wall time, end to end) and the learner alone."""
    checks.count("--steps", steps)
    checks.seed("--seed", seed)
    if n_envs is not None:
        checks.count("--n-envs", n_envs)
    from gridresponder.agents.bench import bench_train as run
    from gridresponder.agents.config import load_config

    overrides: dict[str, object] = {"case": case, "scenario": scenario, "total_steps": steps,
                                    "seed": seed}  # fmt: skip
    if vec_env is not None:
        overrides["vec_env"] = vec_env
    if n_envs is not None:
        overrides["n_envs"] = n_envs
    cfg = load_config(config, **overrides)
    out = run(cfg)
    if json_out:
        print_json(out)
        return
    console.print(
        f"PPO {case}/{scenario} ({out['vec_env']}, {out['n_envs']} envs, {out['n_steps']} steps "
        f"× {out['n_epochs']} epochs, batch {out['batch_size']}): {out['steps_per_s']:.0f} "
        f"steps/s; the learner alone {out['learner_steps_per_s']:.0f} steps/s "
        f"(load average {out['load_average']:.1f})"
    )


@bench_app.command("fusion")
def bench_fusion(
    rows: Annotated[int, typer.Option(help="rows × 87 features for PCA → t-SNE")] = 5000,
    seed: Annotated[int, typer.Option()] = 0,
    json_out: Annotated[bool, typer.Option("--json")] = False,
) -> None:
    """PCA → t-SNE → k-means on ``rows`` samples, the online detector, state evaluation."""
    checks.count("--rows", rows, minimum=50)
    checks.seed("--seed", seed)
    from gridresponder.assess.state import bench_assess
    from gridresponder.fusion.bench import bench_tsne

    out = dict(bench_tsne(rows, seed=seed))
    out["assess_us_per_step"] = bench_assess()
    if json_out:
        print_json(out)
        return
    console.print(
        f"t-SNE of {out['n_rows']} × {out['n_features']}: {out['tsne_s']:.1f} s; state "
        f"evaluation {out['assess_us_per_step']:.0f} µs per step (ieee24-sized)"
    )


@bench_app.command("respond")
def bench_respond(
    case: Annotated[str, typer.Option(help="case name")] = "ieee24",
    scenario: Annotated[str, typer.Option(help="scenario name")] = "uc2",
    day: Annotated[
        int | None, typer.Option(help="day of the year 0-363 (default: first test day)")
    ] = None,
    seed: Annotated[int, typer.Option()] = 0,
    live: Annotated[bool, typer.Option("--live", help="DNP3 over loopback TCP")] = False,
    policy: Annotated[str, typer.Option(help="auto, pretrained, agent or greedy")] = "auto",
    model: Annotated[
        str, typer.Option(help="a trained model (.zip or run folder) instead of the shipped one")
    ] = "",
    rid: Annotated[bool, typer.Option("--rid", help="planner on RID's acting devices")] = False,
    json_out: Annotated[bool, typer.Option("--json")] = False,
) -> None:
    """Response engine: per-hour decision time (data in → recommendation out), no training.

    ``stage_ms_median``: the decision's stages (read, estimate, assess, rid, policy, check);
    ``decide_ms_median``: assess + rid + policy + check, after the state is estimated.
    """
    if day is not None:
        checks.day("--day", day)
    checks.seed("--seed", seed)
    from gridresponder.cases import load_case
    from gridresponder.cases.calendar import TEST_DAYS
    from gridresponder.cases.scenarios import get_scenario, resolve
    from gridresponder.respond.policy_step import check_engine_policy
    from gridresponder.sim.bench import bench_respond as run

    c = load_case(case)
    resolve(get_scenario(c.name, scenario), c)
    check_engine_policy(c, policy, model, given=case)
    first_day = TEST_DAYS[0] if day is None else day
    res = run(case, scenario, day=first_day, seed=seed, live=live, policy=policy, use_rid=rid,
              model=model)  # fmt: skip
    if json_out:
        print_json(res.to_dict())
        return
    first = "-" if res.first_rid_ms is None else f"{res.first_rid_ms:.0f} ms"
    console.print(
        f"{case}/{scenario}: decision median {res.decision_ms_median:.1f} ms, p95 "
        f"{res.decision_ms_p95:.1f} ms over {res.hours} hours; first RID call {first} "
        f"({res.rid_calls} RID calls); target median < {res.target_median_ms:.0f} ms: "
        f"{'met' if res.meets_target else 'missed'}"
    )
    stages = ", ".join(f"{k} {v:.1f}" for k, v in res.stage_ms_median.items())
    console.print(f"stage medians (ms): {stages}; policy {res.policy_used}")
    console.print(f"after the estimate (assess + rid + policy + check): median "
                  f"{res.decide_ms_median:.1f} ms")  # fmt: skip


def register(app: typer.Typer) -> None:
    """Attach ``bench``."""
    app.add_typer(bench_app, name="bench")
