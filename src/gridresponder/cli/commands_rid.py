"""``gridresponder rid``: controller roles and control support groups.

``rid --matrix PSI.npy [--json]`` runs RID on any Ψ stored as a 2-D ``.npy`` (rows = states,
columns = controllers) and reports controller INDICES (columns of Ψ).

``rid --case NAME --scenario S [--hour H] [--json]`` builds Ψ from the solved scenario hour
(:func:`gridresponder.rid.case_rid.rid_for_case`, modelling choices from the case's ``[rid]``
table) and reports DEVICE names, the monitored states, the DoS changes and the RL-space
reductions.
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Any

import numpy as np
import typer

from gridresponder.cli import checks
from gridresponder.cli._common import console, print_json
from gridresponder.errors import InputError


def load_matrix(path: Path) -> np.ndarray:
    """Load a finite 2-D float Ψ from a ``.npy`` file.

    Raises:
        InputError: missing / unreadable file, not 2-D, empty, not numeric, NaN or inf entries.
    """
    if not path.is_file():
        raise InputError(f"matrix file not found: {path}")
    try:
        arr = np.load(path, allow_pickle=False)
    except (OSError, ValueError, EOFError) as exc:  # EOFError: an empty or truncated file
        raise InputError(f"cannot read {path} as .npy: {exc or 'no data'}") from None
    if arr.ndim != 2:
        raise InputError(f"matrix {path} must be 2-D (states x controllers), got shape {arr.shape}")
    if arr.size == 0:
        raise InputError(f"matrix {path} is empty (shape {arr.shape}): no states or controllers")
    if not np.issubdtype(arr.dtype, np.number) or np.iscomplexobj(arr):
        raise InputError(f"matrix {path} must be real numeric, got dtype {arr.dtype}")
    arr = arr.astype(np.float64)
    if not np.all(np.isfinite(arr)):
        raise InputError(f"matrix {path} contains NaN or infinite entries")
    return arr


def rid_report(
    psi: np.ndarray,
    *,
    mode: str = "exact",
    threshold: float = 0.9,
    pivoting: str = "complete",
    scaling: str = "none",
    linkage: str = "single",
) -> dict[str, Any]:
    """RID of Ψ (m states x n controllers) as a JSON-ready dict of controller indices."""
    from gridresponder.rid.analysis import rid_analyze

    n = psi.shape[1]
    try:
        res = rid_analyze(
            psi,
            [str(j) for j in range(n)],
            mode=mode,
            pivoting=pivoting,
            scaling=scaling,
            threshold=threshold,
            linkage=linkage,
        )
    except ValueError as exc:
        raise InputError(str(exc)) from None
    r = res.roles
    return {
        "essential": list(r.essential),
        "critical": list(r.critical),
        "redundant": list(r.redundant),
        "ineffective": list(r.ineffective),
        "groups": [[int(c) for c in g] for g in res.groups],
        "fully_controllable": r.fully_controllable,
        "states": r.n_states,
        "controllers": r.n_controllers,
        "rank": r.rank,
        "substitutes": {str(i): list(s) for i, s in r.substitutes.items()},
        "pivot_states": list(r.pivot_states),
        "mode": res.mode,
        "tolerances": {
            "rtol": res.tolerances.rtol,
            "ztol": res.tolerances.ztol,
            "drop_rtol": res.tolerances.drop_rtol,
        },
        "pivoting": pivoting,
        "scaling": scaling,
        "threshold": threshold,
    }


def rid(
    matrix: Annotated[
        Path | None,
        typer.Option("--matrix", help="Ψ as .npy: rows = states, columns = controllers."),
    ] = None,
    case: Annotated[
        str | None, typer.Option("--case", help="Case name (wscc9, ieee24-rid, ...) or spec.toml.")
    ] = None,
    scenario: Annotated[str, typer.Option("--scenario", help="Scenario name.")] = "normal",
    hour: Annotated[
        int | None, typer.Option("--hour", help="Hour 0-23 (default: most severe hour).")
    ] = None,
    taps: Annotated[
        bool | None, typer.Option("--taps/--no-taps", help="OLTC taps as controllers.")
    ] = None,
    mode: Annotated[
        str | None,
        typer.Option(
            "--mode", help="exact | practical (default: exact for --matrix, practical for --case)"
        ),
    ] = None,
    threshold: Annotated[float, typer.Option("--threshold", help="CSG coupling τ")] = 0.9,
    pivoting: Annotated[str, typer.Option("--pivoting", help="complete | partial")] = "complete",
    scaling: Annotated[str, typer.Option("--scaling", help="none | rows")] = "none",
    linkage: Annotated[
        str, typer.Option("--linkage", help="single | complete | average")
    ] = "single",
    json_out: Annotated[bool, typer.Option("--json", help="Print one JSON object.")] = False,
) -> None:
    """Controller roles (Peters–Wilkinson) and control support groups of Ψ."""
    if mode is None:
        mode = "practical" if case is not None else "exact"
    if mode not in ("exact", "practical"):
        raise InputError(f"unknown --mode {mode!r}; expected exact or practical")
    if pivoting not in ("complete", "partial"):
        raise InputError(f"unknown --pivoting {pivoting!r}; expected complete or partial")
    if scaling not in ("none", "rows"):
        raise InputError(f"unknown --scaling {scaling!r}; expected none or rows")
    if linkage not in ("single", "complete", "average"):
        raise InputError(f"unknown --linkage {linkage!r}; expected single, complete or average")
    if not 0.0 <= threshold <= 1.0:
        raise InputError(f"--threshold must be in [0, 1], got {threshold}")
    if hour is not None:
        checks.hour("--hour", hour)
    if matrix is not None:
        checks.input_file("--matrix", matrix)
    if matrix is not None and case is not None:
        raise InputError("give either --matrix or --case, not both")
    if case is not None:
        _rid_case(
            case, scenario, hour, mode=mode, taps=taps, threshold=threshold, json_out=json_out
        )
        return
    if matrix is None:
        raise InputError(
            "give --matrix FILE.npy (rows = states, columns = controllers) or --case NAME"
        )
    psi = load_matrix(matrix)
    rep = rid_report(
        psi, mode=mode, threshold=threshold, pivoting=pivoting, scaling=scaling, linkage=linkage
    )
    if json_out:
        print_json(rep)
        return
    console.print(
        f"Ψ: {rep['states']} states x {rep['controllers']} controllers, rank {rep['rank']}"
        f" ({'fully controllable' if rep['fully_controllable'] else 'NOT fully controllable'})"
        f", mode {rep['mode']}"
    )
    for key in ("essential", "critical", "redundant", "ineffective", "pivot_states"):
        console.print(f"{key:>12}: {rep[key]}")
    console.print(f"{'substitutes':>12}: {rep['substitutes']}")
    console.print(f"{'groups':>12}: {rep['groups']}")


def _rid_case(
    case: str,
    scenario: str,
    hour: int | None,
    *,
    mode: str,
    taps: bool | None,
    threshold: float,
    json_out: bool,
) -> None:
    from rich.table import Table

    from gridresponder.rid.case_report import case_rid_report
    from gridresponder.rid.case_rid import rid_for_case

    if hour is not None and not 0 <= hour <= 23:
        raise InputError(f"--hour must be in 0..23, got {hour}")
    res = rid_for_case(case, scenario, hour, mode=mode, include_taps=taps, threshold=threshold)
    rep = case_rid_report(res)
    if json_out:
        print_json(rep)
        return
    title = (
        f"RID {rep['case']} / {rep['scenario']}, hour {rep['hour']}, mode {rep['mode']}: "
        f"rank {rep['rank']} of {len(rep['states'])} states "
        f"({'fully controllable' if rep['fully_controllable'] else 'NOT fully controllable'})"
    )
    table = Table(title=title)
    table.add_column("role")
    table.add_column("devices / states")
    for key in ("essential", "critical", "redundant", "ineffective", "states"):
        table.add_row(key, ", ".join(rep[key]) or "-")
    table.add_row("groups", "; ".join("{" + ", ".join(g) + "}" for g in rep["groups"]) or "-")
    dos = rep["dos"]
    if dos["lost"]:
        table.add_row("DoS lost", ", ".join(dos["lost"]))
        table.add_row("before DoS", f"essential {dos['before']['essential']}, "
                      f"critical {dos['before']['critical']}")  # fmt: skip
        table.add_row("newly critical", ", ".join(dos["newly_critical"]) or "-")
    table.add_row("action space", f"-{rep['action_space_reduction_percent']:.1f} %")
    table.add_row("state space", f"-{rep['state_space_reduction_percent']:.1f} %")
    console.print(table)


def register(app: typer.Typer) -> None:
    """Attach the ``rid`` command to the main app."""
    app.command("rid")(rid)
