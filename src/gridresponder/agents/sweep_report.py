"""The sweep's tables and plot: per-job rows, per-configuration mean ± std, ``summary.png``."""

from __future__ import annotations

import csv
import math
import os
import statistics
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from gridresponder.agents.evaluate import METRICS

JOB_DIMS = ("case", "scenario", "algo", "rid", "seed", "total_steps")
CONFIG_KEYS = ("case", "scenario", "algo", "rid", "total_steps")
JOB_COLUMNS = (
    "id", *JOB_DIMS, "eval_days", "steps", "train_wall_s", "eval_wall_s", "train_reward_last",
    *METRICS, "attempts", "failed",
)  # fmt: skip


def _label(agg: Mapping[str, Any]) -> str:
    rid = "rid" if agg["rid"] else "full"
    return f"{agg['case']}/{agg['scenario']} {agg['algo']} {rid} {agg['total_steps']}"


def aggregate(rows: tuple[dict[str, Any], ...]) -> tuple[dict[str, Any], ...]:
    """Mean and sample std over seeds of every metric, per configuration (failed jobs out)."""
    groups: dict[tuple[Any, ...], list[dict[str, Any]]] = {}
    for r in rows:
        groups.setdefault(tuple(r[k] for k in CONFIG_KEYS), []).append(r)
    out = []
    for key, members in groups.items():
        ok = [r for r in members if not r["failed"]]
        agg: dict[str, Any] = dict(zip(CONFIG_KEYS, key, strict=True))
        agg.update(n_seeds=len(ok), n_failed=len(members) - len(ok))
        for m in ("steps", "train_wall_s", "train_reward_last", *METRICS):
            vals = [float(r[m]) for r in ok]
            agg[f"{m}_mean"] = statistics.fmean(vals) if vals else math.nan
            agg[f"{m}_std"] = statistics.stdev(vals) if len(vals) > 1 else math.nan
        out.append(agg)
    return tuple(out)


def _fmt(v: Any) -> str:
    if isinstance(v, float):
        return "–" if math.isnan(v) else f"{v:.4g}"
    return str(v)


def _write_csv(path: Path, rows: tuple[dict[str, Any], ...]) -> None:
    tmp = path.with_name(f".{path.name}.tmp")
    with tmp.open("w", newline="", encoding="utf-8") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]) if rows else [])
        w.writeheader()
        w.writerows(rows)
    os.replace(tmp, path)


def _markdown(rows: tuple[dict[str, Any], ...], aggs: tuple[dict[str, Any], ...]) -> str:
    def table(cols: list[str], body: list[list[str]]) -> list[str]:
        return ["| " + " | ".join(cols) + " |", "|" + "---|" * len(cols),
                *("| " + " | ".join(b) + " |" for b in body)]  # fmt: skip

    shown = ["mean_reward", "violations", "violation_hours", "max_dev_pu", "loss_ratio",
             "switches", "train_wall_s"]  # fmt: skip
    lines = ["# Sweep results", "", f"{len(rows)} jobs, {len(aggs)} configurations.", "",
             "## Per configuration (mean ± std over seeds)", ""]  # fmt: skip
    lines += table(
        ["configuration", "seeds", "failed", *shown],
        [[_label(a), str(a["n_seeds"]), str(a["n_failed"]),
          *(f"{_fmt(a[m + '_mean'])} ± {_fmt(a[m + '_std'])}" for m in shown)] for a in aggs],
    )  # fmt: skip
    cols = [c for c in JOB_COLUMNS if c not in ("total_steps",)]
    lines += ["", "## Per job", ""]
    lines += table(cols, [[_fmt(r[c]).replace("|", "/") for c in cols] for r in rows])
    return "\n".join(lines) + "\n"


def _plot(path: Path, rows: tuple[dict[str, Any], ...], aggs: tuple[dict[str, Any], ...]) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    labels = [_label(a) for a in aggs]
    fig, axes = plt.subplots(1, 2, figsize=(max(6.0, 1.2 * len(aggs) + 4), 4), squeeze=False)
    for ax, m, title in zip(axes[0], ("mean_reward", "violations"),
                            ("held-out reward per day", "violations (bus-hours per day)"),
                            strict=True):  # fmt: skip
        means = [a[f"{m}_mean"] for a in aggs]
        stds = [0.0 if math.isnan(a[f"{m}_std"]) else a[f"{m}_std"] for a in aggs]
        ax.bar(range(len(aggs)), means, yerr=stds, capsize=4, color="#9ecae1", label="mean ± std")
        for i, a in enumerate(aggs):
            pts = [float(r[m]) for r in rows if not r["failed"]
                   and all(r[k] == a[k] for k in CONFIG_KEYS)]  # fmt: skip
            ax.scatter([i] * len(pts), pts, color="#08519c", s=14, zorder=3)
        ax.set_xticks(range(len(aggs)), labels, rotation=30, ha="right", fontsize=7)
        ax.set_title(title, fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def write_outputs(
    out: Path, rows: tuple[dict[str, Any], ...], aggs: tuple[dict[str, Any], ...]
) -> None:
    """``results.csv``, ``aggregates.csv``, ``results.md`` and ``summary.png`` in ``out``."""
    _write_csv(out / "results.csv", rows)
    _write_csv(out / "aggregates.csv", aggs)
    (out / "results.md").write_text(_markdown(rows, aggs), encoding="utf-8")
    _plot(out / "summary.png", rows, aggs)
