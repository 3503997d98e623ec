"""``gridresponder cases generate``: a case spec (and scenario files) for any pandapower network."""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Annotated

import typer

from gridresponder.cli import checks
from gridresponder.cli._common import console, print_json
from gridresponder.cli.commands_grid import cases_app
from gridresponder.errors import InputError


def cases_generate(
    net: Annotated[str, typer.Option("--net", help="pandapower.networks function, e.g. case118")],
    out: Annotated[Path, typer.Option("--out", help="case spec .toml to write")],
    name: Annotated[str | None, typer.Option(help="case name (default: --net)")] = None,
    load_min: Annotated[float, typer.Option(help="profile trough multiplier")] = 0.6,
    load_max: Annotated[float, typer.Option(help="profile peak multiplier")] = 1.3,
    n_capacitors: Annotated[int | None, typer.Option(help="capacitors, first round")] = None,
    n_reactors: Annotated[
        int,
        typer.Option(
            help="shunt reactors at most: over the no-control excess, then over what "
            "the greedy search leaves above the band"
        ),  # fmt: skip
    ] = 0,
    n_oltcs: Annotated[int | None, typer.Option(help="OLTCs")] = None,
    n_batteries: Annotated[int | None, typer.Option(help="batteries")] = None,
    tune_days: Annotated[int, typer.Option(help="training days the placement is measured on")] = 8,
    check_days: Annotated[int, typer.Option(help="other training days of the check")] = 3,
    max_rounds: Annotated[int, typer.Option(help="placement rounds at most")] = 3,
    vm_min_pu: Annotated[float, typer.Option(help="band, low")] = 0.95,
    vm_max_pu: Annotated[float, typer.Option(help="band, high")] = 1.05,
    scenarios_out: Annotated[
        Path | None, typer.Option(help="folder for the N-1 and DoS scenario files")
    ] = None,
    json_out: Annotated[bool, typer.Option("--json")] = False,
) -> None:
    """Place capacitors, OLTCs and batteries on NET by the documented procedure, check it.

    Steps (``gridresponder.casegen``): retire the units dispatched at 0 MW, generator voltages
    from the light-load OPF, the no-control day on training days, capacitors by a dV/dQ cover
    of the worst deficits (with --n-reactors, reactors by the same cover of the excess), OLTCs
    nearest the violations, batteries at the load centres, substations; then the greedy search
    on other training days must leave the band (almost) clean. The evidence goes into the
    spec's provenance. Exit 1 when no round is accepted
    (the spec is written all the same, marked NOT accepted).
    """
    if out.suffix.lower() != ".toml":
        raise InputError(f"--out {out}: a case spec file ends in .toml")
    checks.output_file("--out", out)
    checks.number("--load-min", load_min, positive=True)
    checks.number("--load-max", load_max, positive=True)
    checks.number("--vm-min-pu", vm_min_pu, positive=True)
    checks.number("--vm-max-pu", vm_max_pu, positive=True)
    if not vm_min_pu < vm_max_pu:
        raise InputError(f"--vm-min-pu {vm_min_pu} must be below --vm-max-pu {vm_max_pu}")
    if not load_min <= load_max:
        raise InputError(f"--load-min {load_min} must not exceed --load-max {load_max}")
    for option, n in (("--n-capacitors", n_capacitors), ("--n-reactors", n_reactors),
                      ("--n-oltcs", n_oltcs), ("--n-batteries", n_batteries)):  # fmt: skip
        if n is not None:
            checks.count(option, n, minimum=0)
    checks.count("--tune-days", tune_days, minimum=1)
    checks.count("--check-days", check_days, minimum=1)
    checks.count("--max-rounds", max_rounds, minimum=1)
    if scenarios_out is not None:
        checks.output_dir("--scenarios-out", scenarios_out)
    from gridresponder.casegen.generate import GenerateConfig, generate_case, shunts_phrase
    from gridresponder.casegen.scenarios import critical_dos, worst_outages
    from gridresponder.cases.augment import base_network
    from gridresponder.cases.registry import case_from_spec
    from gridresponder.cases.scenario_files import scenario_to_toml
    from gridresponder.cases.spec_toml import spec_to_toml

    cfg = GenerateConfig(
        name=name,
        vm_min_pu=vm_min_pu,
        vm_max_pu=vm_max_pu,
        load_min=load_min,
        load_max=load_max,
        n_capacitors=n_capacitors,
        n_reactors=n_reactors,
        n_oltcs=n_oltcs,
        n_batteries=n_batteries,
        tune_days=tune_days,
        check_days=check_days,
        max_rounds=max_rounds,
    )
    cfg.validate()
    base_network(net)  # an unknown network fails here, before the long work
    say = (lambda _line: None) if json_out else (lambda line: console.print(line, style="dim"))
    g = generate_case(net, cfg, progress=say)
    out.write_text(spec_to_toml(g.spec), encoding="utf-8")
    written = [str(out)]
    if scenarios_out is not None:
        scenarios_out.mkdir(parents=True, exist_ok=True)
        case = case_from_spec(g.spec)
        for s in (*worst_outages(case, 2), *critical_dos(case, 2)):
            path = scenarios_out / f"{s.name}.toml"
            path.write_text(scenario_to_toml(s, (g.spec.name,)), encoding="utf-8")
            written.append(str(path))
    n_reactors = sum(c.q_mvar < 0 for c in g.spec.capacitors)
    n_capacitors = len(g.spec.capacitors) - n_reactors
    summary = {
        "case": g.spec.name,
        "accepted": g.accepted,
        "capacitors": n_capacitors,
        "reactors": n_reactors,
        "oltcs": len(g.spec.oltcs),
        "batteries": len(g.spec.batteries),
        "substations": len(g.spec.substations),
        "retired_buses": list(g.retired_buses),
        "opf_converged": g.opf.converged,
        "opf_band_pu": list(g.opf.band_pu) if g.opf.converged else None,
        "opf_branch_ratings": g.opf.branch_limits,
        "no_control_violations_per_day": g.no_control.violations_per_day,
        "no_control_diverged_hours": g.no_control.diverged,
        "rounds": [dataclasses.asdict(r) for r in g.rounds],
        "kept_round": g.kept + 1,
        "written": written,
    }
    if json_out:
        print_json(summary)
    else:
        last = g.rounds[g.kept]
        console.print(
            f"{g.spec.name}: {shunts_phrase(n_capacitors, n_reactors)}, "
            f"{summary['oltcs']} OLTCs, "
            f"{summary['batteries']} batteries, {summary['substations']} substations; greedy "
            f"{last.greedy_violations_per_day:.2f} vs no control "
            f"{last.no_control_violations_per_day:.1f} violation bus-hours a day: "
            + ("accepted" if g.accepted else "NOT accepted")
        )
        console.print("wrote " + ", ".join(written))
    if not g.accepted:
        raise typer.Exit(1)


def register(app: typer.Typer) -> None:
    """Attach ``generate`` to the ``cases`` group (``app`` gets it with the group)."""
    del app
    cases_app.command("generate")(cases_generate)
