"""The paper's clustering figure: use cases × {physical, cyber-physical} t-SNE panels.

Each panel scatters the 2-D t-SNE map, stable states in blue and unstable in red, with the
(transductive) precision, recall and F1 as an inset. :func:`plot_cause_figure` draws the
same maps (one panel per feature set) coloured by the four-way cause of a v2 table. The
figures are bare :class:`matplotlib.figure.Figure` objects rendered by the Agg canvas: no
pyplot, no global backend switch, so they run headless and leave other users of matplotlib
alone.
"""

from __future__ import annotations

import logging
from collections.abc import Mapping
from pathlib import Path

import numpy as np
import numpy.typing as npt
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from gridresponder.errors import InputError
from gridresponder.fusion.features import CAUSES, MODES
from gridresponder.fusion.paper import PaperResult

logger = logging.getLogger(__name__)

_MODE_TITLE = {"physical": "only physical features", "cyber_physical": "cyber-physical features"}
_COLOURS = {0: "#1f77b4", 1: "#d62728"}
_NAMES = {0: "stable", 1: "unstable"}
_CAUSE_COLOURS = ("#1f77b4", "#ff7f0e", "#2ca02c", "#d62728")


def _png_path(path: str | Path) -> Path:
    out = Path(path)
    if out.suffix.lower() != ".png":
        msg = f"figure path must end in .png, got {out.name!r}"
        raise InputError(msg)
    out.parent.mkdir(parents=True, exist_ok=True)
    return out


def plot_paper_figure(
    results: Mapping[str, Mapping[str, PaperResult]],
    path: str | Path,
    *,
    dpi: int = 120,
    title: str | None = None,
) -> Path:
    """Write the multi-panel clustering figure to a PNG.

    Args:
        results: use case (e.g. ``"UC1"``) → mode → :class:`PaperResult`; with two use
            cases this is the paper's four-panel figure (rows UC1, UC2; columns physical,
            cyber-physical).
        path: output ``.png`` file (parent folders are created).
        dpi: resolution.
        title: optional figure title.

    Returns:
        The written path.
    """
    if not results:
        raise InputError("nothing to plot: no paper-mode results")
    out = _png_path(path)
    n_rows = len(results)
    fig = Figure(figsize=(10, 4.6 * n_rows))
    FigureCanvasAgg(fig)
    axes = fig.subplots(n_rows, len(MODES), squeeze=False)
    letters = iter("abcdefghijklmnopqrstuvwxyz")
    for r, (uc, by_mode) in enumerate(results.items()):
        for c, mode in enumerate(MODES):
            ax = axes[r][c]
            letter = next(letters)
            res = by_mode.get(mode)
            if res is None:
                ax.set_axis_off()
                continue
            for lab in (0, 1):
                sel = res.labels == lab
                ax.scatter(
                    res.embedding[sel, 0],
                    res.embedding[sel, 1],
                    s=6,
                    alpha=0.7,
                    c=_COLOURS[lab],
                    label=f"{_NAMES[lab]} ({int(sel.sum())})",
                    linewidths=0,
                )
            s = res.scores
            ax.text(
                0.02,
                0.98,
                f"precision {s.precision:.3f}\nrecall {s.recall:.3f}\nF1 {s.f1:.3f}\n"
                "(transductive)",
                transform=ax.transAxes,
                va="top",
                ha="left",
                fontsize=8,
                bbox={"boxstyle": "round", "facecolor": "white", "alpha": 0.85},
            )
            ax.set_title(f"({letter}) {uc} with {_MODE_TITLE[mode]}", fontsize=10)
            ax.set_xlabel("t-SNE 1")
            ax.set_ylabel("t-SNE 2")
            ax.legend(loc="lower right", fontsize=8, markerscale=2)
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(out, dpi=dpi)
    logger.info("wrote fusion figure %s", out)
    return out


def plot_cause_figure(
    results: Mapping[str, PaperResult],
    cause: npt.ArrayLike,
    path: str | Path,
    *,
    dpi: int = 120,
    title: str | None = None,
) -> Path:
    """Write the t-SNE maps coloured by cause, one panel per feature set, to a PNG.

    Args:
        results: mode → :class:`PaperResult` of the whole table (``analyze``'s ``paper``).
        cause: (n,) cause index per row, in the table order the maps were fitted on
            (indices into :data:`~gridresponder.fusion.features.CAUSES`).
        path: output ``.png`` file (parent folders are created).
        dpi: resolution.
        title: optional figure title.

    Returns:
        The written path.
    """
    if not results:
        raise InputError("nothing to plot: no paper-mode results")
    y = np.asarray(cause, dtype=np.int64).reshape(-1)
    for mode, res in results.items():
        if res.embedding.shape[0] != y.size:
            msg = f"{mode} map has {res.embedding.shape[0]} points but cause has {y.size}"
            raise InputError(msg)
    out = _png_path(path)
    fig = Figure(figsize=(10, 4.6))
    FigureCanvasAgg(fig)
    axes = fig.subplots(1, len(MODES), squeeze=False)[0]
    for c, (mode, letter) in enumerate(zip(MODES, "abcdefgh", strict=False)):
        ax = axes[c]
        found = results.get(mode)
        if found is None:
            ax.set_axis_off()
            continue
        for k, name in enumerate(CAUSES):
            sel = y == k
            if not sel.any():
                continue
            ax.scatter(
                found.embedding[sel, 0],
                found.embedding[sel, 1],
                s=6,
                alpha=0.7,
                c=_CAUSE_COLOURS[k],
                label=f"{name} ({int(sel.sum())})",
                linewidths=0,
            )
        ax.set_title(f"({letter}) cause with {_MODE_TITLE[mode]}", fontsize=10)
        ax.set_xlabel("t-SNE 1")
        ax.set_ylabel("t-SNE 2")
        ax.legend(loc="lower right", fontsize=8, markerscale=2)
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(out, dpi=dpi)
    logger.info("wrote cause figure %s", out)
    return out
