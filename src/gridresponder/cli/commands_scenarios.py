"""``gridresponder scenarios ...``: seeded scenario families (:mod:`gridresponder.env.families`).

``scenarios families --case C`` lists a case's families, one line each; ``scenarios generate
--case C --family F --n N --seed S --split train|eval --out DIR`` writes ``N`` scenario TOML
files (:func:`gridresponder.cases.scenario_files.scenario_to_toml`, ``cases = [C]``) named
``<scenario name>.toml`` into ``DIR``; any of them runs with ``--scenario DIR/<file>``.
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from gridresponder.cli import checks
from gridresponder.cli._common import print_json
from gridresponder.errors import InputError

scenarios_app = typer.Typer(
    help="Seeded scenario families: list them, generate scenario files.", no_args_is_help=True
)
#: Most scenarios one ``generate`` writes.
MAX_SCENARIOS = 100_000


@scenarios_app.command("families")
def families_cmd(
    case: Annotated[str, typer.Option("--case", help="Case name or spec .toml.")],
    json_out: Annotated[bool, typer.Option("--json", help="Print one JSON object.")] = False,
) -> None:
    """List the scenario families of a case, one line each."""
    from gridresponder.cases import load_case
    from gridresponder.env.families import families

    the_case = load_case(case)
    rows = families(the_case)
    if json_out:
        print_json(
            {
                "case": the_case.name,
                "families": [
                    {"name": f.name, "description": f.description, "held_out": f.held_out}
                    for f in rows
                ],
            }
        )
        return
    width = max(len(f.name) for f in rows)
    for f in rows:
        mark = " (held out)" if f.held_out else ""
        typer.echo(f"{f.name:<{width}}  {f.description}{mark}")


@scenarios_app.command("generate")
def generate_cmd(
    case: Annotated[str, typer.Option("--case", help="Case name or spec .toml.")],
    family: Annotated[str, typer.Option("--family", help="Family name (see 'families').")],
    out: Annotated[Path, typer.Option("--out", help="Folder to write the TOML files into.")],
    n: Annotated[int, typer.Option("--n", help="How many scenarios.")] = 10,
    seed: Annotated[int, typer.Option("--seed", help="Seed of every random choice.")] = 0,
    split: Annotated[
        str, typer.Option("--split", help="train (held-out choices excluded) or eval.")
    ] = "train",
    json_out: Annotated[bool, typer.Option("--json", help="Print one JSON object.")] = False,
) -> None:
    """Generate scenarios of one family and write them as scenario TOML files."""
    from gridresponder.cases import load_case
    from gridresponder.cases.scenario_files import scenario_to_toml
    from gridresponder.env.families import FAMILY_NAMES, SPLITS, generate

    checks.count("--n", n, maximum=MAX_SCENARIOS)
    checks.seed("--seed", seed)
    checks.output_dir("--out", out)
    if split not in SPLITS:
        raise InputError(f"--split must be one of {', '.join(SPLITS)}, got {split!r}")
    if family not in FAMILY_NAMES:
        raise InputError(f"unknown --family {family!r} (known: {', '.join(FAMILY_NAMES)})")
    the_case = load_case(case)
    scenarios = generate(the_case, family, n, seed, split="eval" if split == "eval" else "train")
    written = []
    for s in scenarios:
        path = out / f"{s.name}.toml"
        path.write_text(scenario_to_toml(s, (the_case.name,)), encoding="utf-8")
        written.append({"name": s.name, "file": str(path), "description": s.description})
    if json_out:
        print_json(
            {
                "case": the_case.name,
                "family": family,
                "split": split,
                "seed": seed,
                "n": n,
                "out": str(out),
                "scenarios": written,
            }
        )
        return
    typer.echo(f"wrote {n} {family} scenarios ({split} split, seed {seed}) to {out}")


def register(app: typer.Typer) -> None:
    """Attach the ``scenarios`` sub-app to the main app."""
    app.add_typer(scenarios_app, name="scenarios")
