"""``gridresponder fusion ...``: run the data-fusion comparison on a feature table.

``gridresponder fusion analyze --data FILE.parquet [--json] [--plot DIR] [--seed N]``
reads a feature table (:mod:`gridresponder.fusion.features`), runs paper mode and the
grouped-CV detectors (:func:`gridresponder.fusion.report.analyze`) and prints the report.
With ``--plot DIR`` it also writes ``DIR/fusion_tsne.png`` (one row per ``uc*`` scenario,
or the whole table when there is none).

``gridresponder fusion dataset --case ieee24 --days N --out FILE.parquet [--split S]
[--scenarios A,B] [--seed K] [--json]`` runs scenario-days on the plant with the control
centre's poll, estimator and evidence row (:func:`gridresponder.datasets.generate_dataset`)
and writes the feature table, with a progress bar on stderr.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Annotated, Any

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
    importance_repeats: Annotated[
        int,
        typer.Option(
            "--importance-repeats",
            help="v2 tables: shuffles per column and fold of the permutation importance (0: skip).",
        ),
    ] = 3,
) -> None:
    """Paper mode vs HGB vs IsolationForest, physical vs cyber-physical features.

    On a v2 table (with ``cause``) also the four-way cause classifier, the detection delays
    and false alarms, and the permutation importance; ``--plot DIR`` then also writes
    ``DIR/fusion_cause_tsne.png`` (the t-SNE maps coloured by cause).
    """
    checks.input_file("--data", data)
    if plot is not None:
        checks.output_dir("--plot", plot)
    checks.seed("--seed", seed)
    checks.number("--perplexity", perplexity, positive=True)
    checks.count("--tsne-iter", tsne_iter)
    if importance_repeats < 0:
        raise InputError(f"--importance-repeats must be >= 0, got {importance_repeats}")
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
        importance_repeats=importance_repeats,
    )
    out = report.to_dict()
    if plot is not None:
        from gridresponder.fusion.plot import plot_cause_figure, plot_paper_figure

        panels = report.paper_by_use_case or {"all": report.paper}
        out["figure"] = str(plot_paper_figure(panels, plot / "fusion_tsne.png"))
        if report.causes is not None:
            cause_png = plot / "fusion_cause_tsne.png"
            out["cause_figure"] = str(plot_cause_figure(report.paper, report.causes, cause_png))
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
    _echo_v2(out)
    for key in ("figure", "cause_figure"):
        if key in out:
            typer.echo(f"{key.replace('_', ' ')}: {out[key]}")


def _echo_v2(out: dict[str, Any]) -> None:
    """Human lines of ``fusion analyze``'s v2 blocks (cause, detection, importance)."""
    if "cause" in out:
        typer.echo("four-way cause (out-of-fold, grouped by scenario-day): F1 per cause")
        for mode, block in out["cause"].items():
            per = "  ".join(
                f"{name} {block[name]['f1']:.3f}"
                for name in ("none", "cyber", "physical", "cyber_physical")
            )
            typer.echo(f"  {mode:15s} {per}  macro-F1 {block['macro_f1']:.3f}")
    for key, mode in (("detection", "cyber_physical"), ("detection_physical", "physical")):
        if key not in out:
            continue
        d = out[key]
        fa = d["false_alarms_per_day"]
        med, worst = d["delay_hours_median"], d["delay_hours_max"]
        typer.echo(
            f"  detection {mode:15s} F1 {d['f1']:.3f}  false alarms/event-free day "
            f"{'n/a' if fa is None else f'{fa:.3f}'} ({d['false_alarms']} over "
            f"{d['event_free_days']:.1f} d)  delay median "
            f"{'n/a' if med is None else f'{med:g}'} h, max "
            f"{'n/a' if worst is None else worst} h  missed {d['missed']}/{d['events']}"
        )
    if "importance" in out:
        imp = out["importance"]
        typer.echo(
            f"permutation importance (fused cause model, held-out macro-F1 drop): cyber "
            f"{imp['cyber_total']:.3f}, physical {imp['physical_total']:.3f}"
        )
        for f in imp["top"]:
            typer.echo(f"  {f['feature']:28s} {f['mean']:.4f} ± {f['std']:.4f}")


@fusion_app.command("dataset")
def dataset_cmd(
    out: Annotated[Path, typer.Option("--out", help="Output feature table (.parquet).")],
    case: Annotated[str, typer.Option("--case", help="Case name or spec .toml.")] = "ieee24",
    days: Annotated[
        int, typer.Option("--days", help="Scenario-days to draw (24 rows each).")
    ] = 200,
    split: Annotated[
        str,
        typer.Option(
            "--split",
            help="Days to draw from: train+validation, train, validation or test.",
        ),
    ] = "train+validation",
    scenarios: Annotated[
        str | None,
        typer.Option(
            "--scenarios",
            help="Scenario names or .toml files (comma-separated), each run --days times.",
        ),
    ] = None,
    seed: Annotated[int, typer.Option("--seed", help="Seed of every random choice.")] = 0,
    workers: Annotated[
        int, typer.Option("--workers", help="Processes (the table is the same for any).")
    ] = 1,
    as_json: Annotated[
        bool, typer.Option("--json", help="Print one JSON object, nothing else.")
    ] = False,
) -> None:
    """Scenario-days on the plant, the control centre's evidence as features; write the table."""
    import time

    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TimeElapsedColumn

    from gridresponder.cases import load_case
    from gridresponder.cases.calendar import days_of
    from gridresponder.cases.scenarios import get_scenario
    from gridresponder.cli._common import err_console
    from gridresponder.datasets import DatasetConfig, generate_dataset
    from gridresponder.fusion.features import CAUSES, write_table

    if out.suffix.lower() != ".parquet":
        raise InputError(f"--out must end in .parquet, got {out.name!r}")
    checks.output_file("--out", out)
    checks.count("--days", days)
    checks.seed("--seed", seed)
    checks.count("--workers", workers)
    splits = {"train+validation": ("train", "validation")} | {
        s: (s,) for s in ("train", "validation", "test")
    }
    if split not in splits:
        raise InputError(f"--split must be one of {', '.join(splits)}, got {split!r}")
    the_case = load_case(case)
    pool = tuple(d for s in splits[split] for d in days_of(s))
    scen = None
    if scenarios is not None:
        names = [s.strip() for s in scenarios.split(",") if s.strip()]
        if not names:
            raise InputError("--scenarios names no scenario")
        scen = [get_scenario(the_case.name, n) for n in names for _ in range(days)]
    total = days if scen is None else len(scen)
    t0 = time.perf_counter()
    with Progress(
        "[progress.description]{task.description}",
        BarColumn(),
        MofNCompleteColumn(),
        TimeElapsedColumn(),
        console=err_console,
        transient=as_json,
    ) as bar:
        task = bar.add_task(f"{the_case.name} scenario-days", total=total)

        def progress(done: int, n: int) -> None:
            bar.update(task, completed=done, total=n)

        df = generate_dataset(
            the_case,
            days,
            seed=seed,
            config=DatasetConfig(days=pool),
            progress=progress,
            scenarios=scen,
            workers=workers,
        )
    elapsed = time.perf_counter() - t0
    path = write_table(df, out)
    summary = {
        "path": str(path),
        "case": the_case.name,
        "split": split,
        "n_rows": len(df),
        "n_groups": int(df["group"].nunique()),
        "causes": {c: int((df["cause"] == k).sum()) for k, c in enumerate(CAUSES)},
        "n_violating": int(df["violating"].sum()),
        "n_estimate_diverged": int((~df["converged"]).sum()),
        "n_features": len([c for c in df.columns if c not in _META]),
        "seed": seed,
        "seconds": round(elapsed, 3),
    }
    if as_json:
        typer.echo(json.dumps(summary))
        return
    typer.echo(
        f"wrote {path}: {summary['n_rows']} rows ({summary['n_groups']} scenario-days, "
        f"causes {summary['causes']}, {summary['n_features']} features) in {elapsed:.1f} s"
    )


_META = frozenset(
    {"scenario", "day", "hour", "group", "label", "cause", "violating", "onset", "converged",
     "day_of_year", "rtt_timed_out"}
)  # fmt: skip


def register(app: typer.Typer) -> None:
    """Attach the ``fusion`` sub-app to the main app."""
    app.add_typer(fusion_app, name="fusion")
