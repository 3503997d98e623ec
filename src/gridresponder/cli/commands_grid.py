"""Foundation commands: cases, powerflow, contingencies, profile, demo."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import numpy as np
import typer
from rich.table import Table

from gridresponder.cli import checks
from gridresponder.cli._common import console, print_json

cases_app = typer.Typer(help="The augmented cases.", no_args_is_help=True)


@cases_app.command("list")
def cases_list(json_out: Annotated[bool, typer.Option("--json")] = False) -> None:
    """List the shipped cases."""
    from gridresponder.cases import case_names, load_case

    rows: list[dict[str, object]] = []
    for name in case_names():
        c = load_case(name)
        rows.append(
            {
                "name": name,
                "base": c.spec.base,
                "buses": c.n_bus,
                "devices": len(c.devices.names),
                "description": c.spec.description,
            }
        )
    if json_out:
        print_json({"cases": rows})
        return
    table = Table("case", "base", "buses", "devices", "description")
    for r in rows:
        table.add_row(*(str(r[k]) for k in ("name", "base", "buses", "devices", "description")))
    console.print(table)


def _case_dict(name: str) -> dict[str, object]:
    from gridresponder.cases import load_case
    from gridresponder.cases.scenarios import scenario_names

    c = load_case(name)
    return {
        "name": c.name,
        "base": c.spec.base,
        "description": c.spec.description,
        "provenance": c.spec.provenance,
        "buses": c.n_bus,
        "vm_min_pu": c.spec.vm_min_pu,
        "vm_max_pu": c.spec.vm_max_pu,
        "capacitors": [{"name": d.name, "bus": d.bus, "q_mvar": d.q_mvar} for d in c.capacitors],
        "oltcs": [
            {
                "name": d.name,
                "hv_bus": d.hv_bus,
                "lv_bus": d.lv_bus,
                "positions": d.positions,
                "step_percent": d.step_percent,
            }
            for d in c.oltcs
        ],
        "batteries": [
            {
                "name": d.name,
                "bus": d.bus,
                "p_max_mw": d.p_max_mw,
                "e_max_mwh": d.e_max_mwh,
                "q_max_mvar": d.q_max_mvar,
                "soc_min": d.soc_min,
                "soc_max": d.soc_max,
                "soc_init": d.soc_init,
                "efficiency": d.efficiency,
            }
            for d in c.batteries
        ],
        "profile": {
            "load_min": c.spec.profile.load_min,
            "load_max": c.spec.profile.load_max,
            "bus_variation": c.spec.profile.bus_variation,
        },
        "scenarios": list(scenario_names(c.name)),
    }


@cases_app.command("show")
def cases_show(
    name: Annotated[str, typer.Argument(help="case name or spec .toml")],
    json_out: Annotated[bool, typer.Option("--json")] = False,
) -> None:
    """Show a case's devices, ratings, profile mapping and scenarios."""
    d = _case_dict(name)
    if json_out:
        print_json(d)
        return
    console.print(f"[bold]{d['name']}[/bold] ({d['base']}, {d['buses']} buses): {d['description']}")
    table = Table("device", "bus(es)", "rating")
    for cap in d["capacitors"]:  # type: ignore[attr-defined]
        table.add_row(cap["name"], str(cap["bus"]), f"{cap['q_mvar']} MVAr")
    for o in d["oltcs"]:  # type: ignore[attr-defined]
        table.add_row(
            o["name"],
            f"{o['hv_bus']}-{o['lv_bus']}",
            f"{o['positions']} taps × {o['step_percent']} %",
        )
    for b in d["batteries"]:  # type: ignore[attr-defined]
        table.add_row(b["name"], str(b["bus"]), f"{b['p_max_mw']} MW / {b['e_max_mwh']} MWh")
    console.print(table)
    console.print(f"scenarios: {', '.join(d['scenarios'])}")  # type: ignore[arg-type]


@cases_app.command("export")
def cases_export(
    name: Annotated[str, typer.Argument(help="case name or spec .toml")],
    out: Annotated[Path, typer.Option("--out", help="pandapower JSON file to write")],
) -> None:
    """Write the augmented network as pandapower JSON (``pandapower.from_json`` loads it)."""
    checks.output_file("--out", out)
    import pandapower as pp

    from gridresponder.cases import load_case

    pp.to_json(load_case(name).net, str(out))
    console.print(f"wrote {out}")


def powerflow(
    case: Annotated[str, typer.Option(help="case name or spec .toml")] = "wscc9",
    contingency: Annotated[
        str | None, typer.Option(help="outage id, e.g. 'OLTC 24-3' or 'Gen 22+Line 6-10'")
    ] = None,
    load_scale: Annotated[float, typer.Option(help="multiplier on loads and dispatch")] = 1.0,
    json_out: Annotated[bool, typer.Option("--json")] = False,
) -> None:
    """Solve one AC power flow (devices at neutral)."""
    checks.number("--load-scale", load_scale, positive=True)
    from gridresponder.cases import load_case
    from gridresponder.grid import PowerFlow
    from gridresponder.grid.screening import base_setpoints, parse_contingency

    c = load_case(case)
    sp = base_setpoints(c, load_scale)
    if contingency:
        elements = parse_contingency(c, contingency)
        sp = sp.with_(outages=frozenset((e.element, e.index) for e in elements))
    res = PowerFlow(c).solve(sp)
    if json_out:
        print_json(res.to_dict())
        return
    if not res.converged:
        console.print("[red]power flow did not converge[/red]")
        return
    table = Table("bus", "vm_pu", "va_degree")
    bad = c.spec.band.violated(res.vm_pu, nan_violates=True)
    for n, vm, va, off in zip(res.bus_numbers, res.vm_pu, res.va_degree, bad, strict=True):
        style = "red" if off else ""
        table.add_row(str(n), f"[{style}]{vm:.4f}[/{style}]" if style else f"{vm:.4f}", f"{va:.3f}")
    console.print(table)
    console.print(f"losses {res.losses_mw:.3f} MW, load {res.load_mw:.1f} MW")


def contingencies(
    case: Annotated[str, typer.Option(help="case name or spec .toml")] = "wscc9",
    order: Annotated[int, typer.Option(help="1: N-1, 2: N-1 and N-2")] = 1,
    top: Annotated[int, typer.Option(help="how many to list, most severe first")] = 10,
    load_scale: Annotated[float, typer.Option(help="multiplier on loads and dispatch")] = 1.0,
    executor: Annotated[str, typer.Option(help="local (default) or ray")] = "local",
    address: Annotated[
        str | None, typer.Option(help="Ray cluster address (with --executor ray)")
    ] = None,
    json_out: Annotated[bool, typer.Option("--json")] = False,
) -> None:
    """Screen every N-1 (and N-2) outage and rank by voltage-violation severity."""
    from gridresponder.cases import load_case
    from gridresponder.errors import InputError
    from gridresponder.grid.screening import screen

    if order not in (1, 2):
        raise InputError(f"--order must be 1 or 2, got {order}")
    checks.count("--top", top)
    checks.number("--load-scale", load_scale, positive=True)
    c = load_case(case)
    if executor == "ray":
        from gridresponder.grid.distributed import screen_ray

        results = screen_ray(c, order=order, load_scale=load_scale, address=address)
    elif executor == "local":
        results = screen(c, order=order, load_scale=load_scale)
    else:
        msg = f"unknown executor '{executor}' (local or ray)"
        raise InputError(msg)
    if json_out:
        print_json(
            {
                "case": c.name,
                "order": order,
                "load_scale": load_scale,
                "n_screened": len(results),
                "top": [r.to_dict() for r in results[:top]],
            }
        )
        return
    table = Table(
        "rank", "contingency", "converged", "Σ violation pu", "violated", "overloads", "vm_min_pu"
    )
    for k, r in enumerate(results[:top]):
        table.add_row(
            str(k + 1),
            r.id,
            "yes" if r.converged else "[red]no[/red]",
            f"{r.violation_sum_pu:.4f}",
            str(r.violated_buses),
            str(r.overloads),
            f"{r.vm_min_pu:.4f}",
        )
    console.print(table)
    console.print(f"{len(results)} contingencies screened")


def profile(
    case: Annotated[str, typer.Option(help="case name or spec .toml")] = "wscc9",
    day: Annotated[
        int | None, typer.Option(help="day of year 0-363 (default: a winter weekday)")
    ] = None,
    seed: Annotated[int, typer.Option(help="seed of the per-bus variation")] = 0,
    variation: Annotated[bool, typer.Option(help="apply the per-bus hourly variation")] = True,
    json_out: Annotated[bool, typer.Option("--json")] = False,
) -> None:
    """The day's hourly load and the voltages with every device at neutral (no control)."""
    if day is not None:
        checks.day("--day", day)
    checks.seed("--seed", seed)
    from gridresponder.cases import load_case
    from gridresponder.cases.calendar import HOURS
    from gridresponder.cases.profiles import day_profile, typical_winter_weekday
    from gridresponder.cases.scenarios import get_scenario, resolve
    from gridresponder.grid import PowerFlow, Setpoints
    from gridresponder.grid.operating import DayConditions

    c = load_case(case)
    d = typical_winter_weekday() if day is None else day
    rng = np.random.default_rng(seed) if variation else None
    prof = day_profile(c.spec.profile, d, len(c.net.load), rng)
    cond = DayConditions(c, prof, resolve(get_scenario(c.name, "normal"), c))
    pf = PowerFlow(c)
    base = Setpoints.neutral(c)
    band = c.spec.band
    hours: list[dict[str, float]] = []
    for h in range(HOURS):
        hc = cond[h]
        r = pf.solve(hc.apply(base))
        hours.append(
            {
                "hour": h,
                "system_load": float(prof.system[h]),
                "multiplier": float(prof.multiplier[h]),
                "violations": band.violations(r.vm_pu),
                "vm_min_pu": float(np.min(r.vm_pu)),
                "vm_max_pu": float(np.max(r.vm_pu)),
            }
        )
    summary = {
        "case": c.name,
        "day": d,
        "seed": seed,
        "violating_hours": sum(1 for h in hours if h["violations"]),
        "undervoltage_hours": sum(1 for h in hours if band.below(h["vm_min_pu"])),
        "overvoltage_hours": sum(1 for h in hours if band.above(h["vm_max_pu"])),
        "hours": hours,
    }
    if json_out:
        print_json(summary)
        return
    table = Table("hour", "load (norm.)", "multiplier", "violations", "vm_min_pu", "vm_max_pu")
    for row in hours:
        table.add_row(
            str(row["hour"]),
            f"{row['system_load']:.3f}",
            f"{row['multiplier']:.3f}",
            str(row["violations"]),
            f"{row['vm_min_pu']:.4f}",
            f"{row['vm_max_pu']:.4f}",
        )
    console.print(table)
    console.print(
        f"{summary['violating_hours']} of {HOURS} hours violate "
        f"{c.spec.vm_min_pu}–{c.spec.vm_max_pu} pu with no control"
    )


def demo(
    case: Annotated[str, typer.Option(help="case name")] = "wscc9",
    json_out: Annotated[bool, typer.Option("--json")] = False,
) -> None:
    """The embedded default job: a day with no control, then an N-1 screen of the case."""
    from gridresponder.cases import load_case
    from gridresponder.cases.calendar import HOURS
    from gridresponder.cases.profiles import day_profile, typical_winter_weekday
    from gridresponder.cases.scenarios import get_scenario, resolve
    from gridresponder.grid import PowerFlow, Setpoints
    from gridresponder.grid.operating import DayConditions
    from gridresponder.grid.screening import screen

    c = load_case(case)
    day = typical_winter_weekday()
    prof = day_profile(c.spec.profile, day, len(c.net.load), np.random.default_rng(0))
    cond = DayConditions(c, prof, resolve(get_scenario(c.name, "normal"), c))
    pf, base = PowerFlow(c), Setpoints.neutral(c)
    vm = np.empty((HOURS, c.n_bus))
    for h in range(HOURS):
        hc = cond[h]
        vm[h] = pf.solve(hc.apply(base)).vm_pu
    band = c.spec.band
    low, high = band.below(vm), band.above(vm)
    bad = band.violated(vm)
    ranked = screen(c, order=1)
    summary = {
        "case": c.name,
        "day": day,
        "violating_hours": int(bad.any(axis=1).sum()),
        "bus_hour_violations": int(bad.sum()),
        "vm_min_pu": float(vm.min()),
        "vm_max_pu": float(vm.max()),
        "worst_contingencies": [r.to_dict() for r in ranked[:5]],
    }
    if json_out:
        print_json(summary)
        return
    console.rule(f"[bold]GridResponder demo: {c.name}, day {day} (winter weekday), no control")
    table = Table("bus", *[f"{h:02d}" for h in range(HOURS)], show_lines=False, pad_edge=False)
    for b in range(c.n_bus):
        cells = []
        for h in range(HOURS):
            v = vm[h, b]
            color = "red" if low[h, b] else "magenta" if high[h, b] else "green"
            cells.append(f"[{color}]{v:.2f}[/{color}]")
        table.add_row(str(c.bus_numbers[b]), *cells)
    console.print(table)
    console.print(
        f"{summary['violating_hours']} of {HOURS} hours outside {c.spec.vm_min_pu}–"
        f"{c.spec.vm_max_pu} pu ({summary['bus_hour_violations']} bus-hours)"
    )
    console.rule("N-1 screen at base load: most severe outages")
    t2 = Table("contingency", "solved", "Σ violation pu", "violated buses", "vm_min_pu")
    shown = [r for r in ranked if not r.converged][:3] + [r for r in ranked if r.converged][:5]
    for r in shown:
        state = (
            "yes" if r.converged else "[red]islanded[/red]" if r.islanded else "[red]diverged[/red]"
        )
        t2.add_row(
            r.id, state, f"{r.violation_sum_pu:.4f}", str(r.violated_buses), f"{r.vm_min_pu:.4f}"
        )
    console.print(t2)


def register(app: typer.Typer) -> None:
    """Attach the foundation commands to the main app."""
    app.add_typer(cases_app, name="cases")
    app.command("powerflow")(powerflow)
    app.command("contingencies")(contingencies)
    app.command("profile")(profile)
    app.command("demo")(demo)
