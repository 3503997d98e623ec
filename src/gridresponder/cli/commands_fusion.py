"""``gridresponder fusion ...``: run the data-fusion comparison on a feature table.

``gridresponder fusion analyze --data FILE.parquet [--json] [--plot DIR] [--seed N]``
reads a feature table (:mod:`gridresponder.fusion.features`), runs paper mode and the
grouped-CV detectors (:func:`gridresponder.fusion.report.analyze`) and prints the report.
With ``--plot DIR`` it also writes ``DIR/fusion_tsne.png`` (one row per ``uc*`` scenario,
or the whole table when there is none).

``gridresponder fusion dataset --case ieee24 --scenarios normal,uc1,uc2 --samples N --out
FILE.parquet [--seed K] [--json]`` simulates scenario-days with the DNP3 layer running
(:func:`gridresponder.env.fusion_data.generate_dataset`) and writes the feature table, with a
progress bar on stderr.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Annotated

import typer

from gridresponder.cli import checks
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
    detector_pca: Annotated[
        bool,
        typer.Option(
            "--detector-pca/--no-detector-pca",
            help="PCA over the physical columns before the detectors (default on).",
        ),
    ] = True,
) -> None:
    """Paper mode vs HGB vs IsolationForest, physical vs cyber-physical features."""
    checks.input_file("--data", data)
    if plot is not None:
        checks.output_dir("--plot", plot)
    checks.seed("--seed", seed)
    checks.number("--perplexity", perplexity, positive=True)
    checks.count("--tsne-iter", tsne_iter)
    from gridresponder.fusion.detectors import DetectorConfig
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
    report = analyze(
        df,
        seed=seed,
        paper_config=cfg,
        detector_config=DetectorConfig(use_pca=detector_pca),
        use_cases=use_cases,
    )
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
    for uc, by_det in out["detectors_by_use_case"].items():
        for det, by_mode in by_det.items():
            for mode, s in by_mode.items():
                typer.echo(
                    f"  {uc:4s} {det:16s} {mode:15s} P {s['precision']:.3f}"
                    f"  R {s['recall']:.3f}  F1 {s['f1']:.3f}  PR-AUC {s['pr_auc']:.3f}"
                )
    if "figure" in out:
        typer.echo(f"figure: {out['figure']}")


@fusion_app.command("dataset")
def dataset_cmd(
    out: Annotated[Path, typer.Option("--out", help="Output feature table (.parquet).")],
    case: Annotated[str, typer.Option("--case", help="Case name or spec .toml.")] = "ieee24",
    scenarios: Annotated[
        str, typer.Option("--scenarios", help="Comma-separated scenario names.")
    ] = "normal,uc1,uc2",
    samples: Annotated[
        int, typer.Option("--samples", help="Rows wanted (rounded up to whole days).")
    ] = 2000,
    seed: Annotated[int, typer.Option("--seed", help="Seed of every random choice.")] = 0,
    as_json: Annotated[
        bool, typer.Option("--json", help="Print one JSON object, nothing else.")
    ] = False,
) -> None:
    """Simulate operating points with the DNP3 network running; write the feature table."""
    import time

    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TimeElapsedColumn

    from gridresponder.cases import load_case
    from gridresponder.cli._common import err_console
    from gridresponder.env.fusion_data import DatasetConfig, generate_dataset
    from gridresponder.fusion.features import write_table

    if out.suffix.lower() != ".parquet":
        raise InputError(f"--out must end in .parquet, got {out.name!r}")
    checks.output_file("--out", out)
    checks.count("--samples", samples)
    checks.seed("--seed", seed)
    names = [s.strip() for s in scenarios.split(",") if s.strip()]
    if not names:
        raise InputError("--scenarios names no scenario")
    the_case = load_case(case)
    t0 = time.perf_counter()
    with Progress(
        "[progress.description]{task.description}",
        BarColumn(),
        MofNCompleteColumn(),
        TimeElapsedColumn(),
        console=err_console,
        transient=as_json,
    ) as bar:
        task = bar.add_task(f"{the_case.name} rows", total=None)

        def progress(done: int, total: int) -> None:
            bar.update(task, completed=done, total=total)

        df = generate_dataset(
            the_case,
            names,
            samples,
            seed=seed,
            config=DatasetConfig(),
            progress=progress,
        )
    elapsed = time.perf_counter() - t0
    path = write_table(df, out)
    summary = {
        "path": str(path),
        "case": the_case.name,
        "scenarios": names,
        "n_rows": len(df),
        "n_groups": int(df["group"].nunique()),
        "n_unstable": int(df["label"].sum()),
        "n_diverged": int((~df["converged"]).sum()),
        "n_features": sum(c.startswith(("vm_pu_", "va_degree_", "i_ka_")) for c in df.columns) + 1,
        "seed": seed,
        "seconds": round(elapsed, 3),
    }
    if as_json:
        typer.echo(json.dumps(summary))
        return
    typer.echo(
        f"wrote {path}: {summary['n_rows']} rows ({summary['n_groups']} scenario-days, "
        f"{summary['n_unstable']} unstable, {summary['n_features']} features) "
        f"in {elapsed:.1f} s"
    )


def register(app: typer.Typer) -> None:
    """Attach the ``fusion`` sub-app to the main app."""
    app.add_typer(fusion_app, name="fusion")
