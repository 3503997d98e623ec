"""``gridresponder bench ...``: measured performance figures (never asserted in tests)."""

from __future__ import annotations

from typing import Annotated

import typer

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
    from gridresponder.cases import load_case
    from gridresponder.errors import InputError
    from gridresponder.grid.bench import bench_powerflow as run

    if n < 1 or n_pandapower < 1:
        msg = "--n and --n-pandapower must be ≥ 1"
        raise InputError(msg)
    res = run(load_case(case), n_engine=n, n_pandapower=n_pandapower, seed=seed)
    if json_out:
        print_json(res.to_dict())
    else:
        console.print(
            f"engine {res.engine_us:.1f} µs, pandapower {res.pandapower_us:.0f} µs, "
            f"speedup ×{res.speedup:.0f} (max |Δvm| {res.max_dvm_pu:.1e} pu)"
        )


def register(app: typer.Typer) -> None:
    """Attach ``bench``."""
    app.add_typer(bench_app, name="bench")
