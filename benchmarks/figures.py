"""Multi-panel PNG figures for the experiments (the thesis's figure types).

A figure is a list of panels; a panel is ``(title, curves, options)`` with curves
``(x, y, label)``. Diverged samples (NaN, inf) are left out of a curve. A curve whose
label starts with ``"plant"`` or ``"measured"`` is the reference, drawn solid black under
the others; every other curve is dashed in its own colour, so a model lying on the plant
stays visible. Options: ``ylabel`` and ``xlabel`` (with units), ``log``, ``ylim``, ``xlim``,
``logx`` (with markers), ``note`` (a second title line, wrapped), ``legend`` (its
``loc``) and ``legend_columns``. Needs matplotlib (the
``plot`` extra); without it nothing is drawn and None is returned.
"""

from __future__ import annotations

import textwrap
from pathlib import Path
from typing import Any, Sequence

import numpy as np

Curve = tuple[Any, Any, str]
Panel = tuple[str, Sequence[Curve], dict]

REFERENCE = ("plant", "measured")
STYLES = ("--", "-.", ":", (0, (5, 1, 1, 1)))


def _is_reference(label: str) -> bool:
    return label.lower().startswith(REFERENCE)


def draw(path: str | Path, title: str, panels: Sequence[Panel], columns: int = 1) -> Path | None:
    """Draw ``panels`` row by row, ``columns`` per row, into ``path``; return it.

    None without matplotlib.
    """
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        return None
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    rows = -(-len(panels) // columns)
    fig, axes = plt.subplots(
        rows, columns, figsize=(8.5 if columns == 1 else 6.0 * columns, 2.9 * rows), squeeze=False
    )
    flat = list(axes.ravel())
    for ax, (panel_title, curves, options) in zip(flat, panels, strict=False):
        _panel(ax, panel_title, curves, options)
    for ax in flat[len(panels) :]:
        ax.set_visible(False)
    fig.suptitle(title, fontsize=12)
    fig.tight_layout(rect=(0, 0, 1, 1 - 0.35 / (2.9 * rows)))  # room for the title
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path


def _panel(ax, title: str, curves: Sequence[Curve], options: dict) -> None:
    models = references = 0
    for x, y, label in curves:
        y = np.real(np.asarray(y)).astype(float)
        x = np.arange(y.shape[0]) if x is None else np.asarray(x)
        y = np.where(np.isfinite(y), y, np.nan)
        if options.get("log"):
            y = np.abs(y)
        if label and _is_reference(label):  # black, then grey: two measured signals apart
            colour = ("black", "0.6", "0.35")[references % 3]
            ax.plot(x, y, label=label, color=colour, lw=1.8, zorder=1)
            references += 1
        else:
            style = STYLES[models % len(STYLES)] if label else "-"
            ax.plot(x, y, label=label or None, ls=style, lw=1.3, zorder=2)
            models += 1 if label else 0
    if options.get("log"):
        ax.set_yscale("log")
    if options.get("logx"):
        ax.set_xscale("log")
        for line in ax.get_lines():
            line.set_marker("o")
    # a note (a divergence, what is drawn) is the title's second line: it never covers data
    note = options.get("note")
    if note:  # wrapped: a long note ran past the panel's edges
        note = "\n".join(textwrap.wrap(note, 70))
    ax.set_title(title + (f"\n{note}" if note else ""), fontsize=10)
    ax.set_xlabel(options.get("xlabel", "sample k"), fontsize=9)
    if "ylabel" in options:
        ax.set_ylabel(options["ylabel"], fontsize=9)
    ax.tick_params(labelsize=8)
    ax.grid(alpha=0.3)
    if any(label for *_, label in curves):
        ax.legend(
            fontsize=8,
            loc=options.get("legend", "best"),
            ncol=options.get("legend_columns", 1),
            framealpha=0.85,
        )
    if "ylim" in options:
        ax.set_ylim(*options["ylim"])
    if "xlim" in options:
        ax.set_xlim(*options["xlim"])


def weights_panel(
    result, n_out: int = 1, title: str = "weights per epoch", output: int = 0, top: int = 12
) -> Panel:
    """The thesis's weight plots: the ``top`` weights that moved most, against the epoch.

    Every weight of a CNU (286) would be a grey band; the ones that moved most show
    the learning (the note says how many are drawn and how far all of them moved).
    """
    history = np.real(result.weights_history(n_out)[:, output, :])
    moved = np.abs(history[-1] - history[0])
    order = np.argsort(moved)[::-1][:top]
    curves = [(None, history[:, i], "") for i in order]
    note = f"{len(order)} of {history.shape[1]} weights drawn; largest change {moved.max():.3g}"
    return (title, curves, {"xlabel": "epoch", "ylabel": "weight", "note": note})


def loss_panel(results: dict[str, Any], title: str = "convergence") -> Panel:
    """Loss per epoch of one or more fits (log scale)."""
    return (
        title,
        [(None, r.loss, name) for name, r in results.items()],
        {"log": True, "xlabel": "epoch", "ylabel": "mean squared error"},
    )


def ylim_of(y: np.ndarray, margin: float = 0.5, above: float | None = None) -> tuple[float, float]:
    """Limits around a measured signal, so a diverging model stays readable.

    ``margin`` of the signal's span below it and (unless ``above`` says otherwise, e.g.
    room for a legend row) above it.
    """
    lo, hi = float(np.nanmin(y)), float(np.nanmax(y))
    span = hi - lo + 1e-12
    return lo - margin * span, hi + (margin if above is None else above) * span
