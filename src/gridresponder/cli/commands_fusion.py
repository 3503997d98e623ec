"""``gridresponder fusion ...``: run the data-fusion comparison on a feature table.

``gridresponder fusion analyze --data FILE.parquet [--json] [--plot DIR] [--seed N]``
reads a feature table (:mod:`gridresponder.fusion.features`), runs paper mode and the
grouped-CV detectors (:func:`gridresponder.fusion.report.analyze`) and prints the report.
With ``--plot DIR`` it also writes ``DIR/fusion_tsne.png`` (one row per ``uc*`` scenario,
or the whole table when there is none). The ``dataset`` sub-command belongs to the lead.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Annotated

import typer

from gridresponder.errors import InputError

fusion_app = typer.Typer(
    name="fusion",
    help="Cyber-physical data fusion: paper mode (PCA, t-SNE) and detectors.",
    no_args_is_help=True,
)


@fusion_app.command("analyze")
def analyze_cmd(
    data: Annotated[Path, typer.Option("--data", help="Feature table (.parquet).")],
    as_json: Annotated[
        bool, typer.Option("--json", help="Print one JSON object, nothing else.")
    ] = False,
    plot: Annotated[Path | None, typer.Option("--plot", help="Folder for fusion_tsne.png.")] = None,
    seed: Annotated[int, typer.Option("--seed", help="Seed of every random choice.")] = 0,
    clusterer: Annotated[str, typer.Option("--clusterer", help="kmeans or hdbscan.")] = "kmeans",
    perplexity: Annotated[float, typer.Option("--perplexity", help="t-SNE perplexity.")] = 30.0,
    tsne_iter: Annotated[
        int, typer.Option("--tsne-iter", help="t-SNE iterations after early exaggeration.")
    ] = 500,
) -> None:
    """Paper mode vs HGB vs IsolationForest, physical vs cyber-physical features."""
    from gridresponder.fusion.features import read_table
    from gridresponder.fusion.paper import PaperConfig
    from gridresponder.fusion.report import analyze, default_use_cases

    if clusterer not in ("kmeans", "hdbscan"):
        msg = f"unknown clusterer {clusterer!r} (kmeans, hdbscan)"
        raise InputError(msg)
    df, _ = read_table(data)
    cfg = PaperConfig(
        perplexity=perplexity,
        clusterer=clusterer,  # type: ignore[arg-type]
        n_iter=tsne_iter,
        early_exaggeration_iter=min(250, tsne_iter),
    )
    use_cases = default_use_cases(df["scenario"].unique()) if plot is not None else None
    report = analyze(df, seed=seed, paper_config=cfg, use_cases=use_cases)
    out = report.to_dict()
    if plot is not None:
        from gridresponder.fusion.plot import plot_paper_figure

        panels = report.paper_by_use_case or {"all": report.paper}
        out["figure"] = str(plot_paper_figure(panels, plot / "fusion_tsne.png"))
    if as_json:
        typer.echo(json.dumps(out))
        return
    typer.echo(
        f"{out['meta']['n_rows']} rows, {out['meta']['n_groups']} scenario-days, "
        f"{out['meta']['n_unstable']} unstable"
    )
    typer.echo("paper mode (transductive: fitted and scored on the same points)")
    for mode, s in out["paper"].items():
        typer.echo(f"  {mode:15s} P {s['precision']:.3f}  R {s['recall']:.3f}  F1 {s['f1']:.3f}")
    typer.echo("detectors (out-of-fold, grouped by scenario-day)")
    for det, by_mode in out["detectors"].items():
        for mode, s in by_mode.items():
            typer.echo(
                f"  {det:16s} {mode:15s} P {s['precision']:.3f}  R {s['recall']:.3f}"
                f"  F1 {s['f1']:.3f}  PR-AUC {s['pr_auc']:.3f}"
            )
    if "figure" in out:
        typer.echo(f"figure: {out['figure']}")


def register(app: typer.Typer) -> None:
    """Attach the ``fusion`` sub-app to the main app."""
    app.add_typer(fusion_app, name="fusion")
