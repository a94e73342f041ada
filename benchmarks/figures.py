"""Multi-panel PNG figures for the experiments (the thesis's figure types).

A figure is a list of panels; a panel is ``(title, curves, options)`` with curves
``(x, y, label)``. Diverged samples (NaN, inf) are left out of a curve. Needs matplotlib
(the ``plot`` extra); without it nothing is drawn and None is returned.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Sequence

import numpy as np

Curve = tuple[Any, Any, str]
Panel = tuple[str, Sequence[Curve], dict]


def draw(path: str | Path, title: str, panels: Sequence[Panel]) -> Path | None:
    """Draw ``panels`` stacked vertically into ``path``; return it (None without matplotlib)."""
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        return None
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig, axes = plt.subplots(len(panels), 1, figsize=(7, 2.2 * len(panels)), squeeze=False)
    for ax, (panel_title, curves, options) in zip(axes[:, 0], panels, strict=True):
        for x, y, label in curves:
            y = np.real(np.asarray(y)).astype(float)
            x = np.arange(y.shape[0]) if x is None else np.asarray(x)
            y = np.where(np.isfinite(y), y, np.nan)
            if options.get("log"):
                y = np.abs(y)
            ax.plot(x, y, label=label, lw=1)
        if options.get("log"):
            ax.set_yscale("log")
        ax.set_title(panel_title, fontsize=8)
        ax.set_xlabel(options.get("xlabel", "sample"), fontsize=7)
        ax.tick_params(labelsize=7)
        if any(label for *_, label in curves):
            ax.legend(fontsize=6, loc="upper right")
        if "ylim" in options:
            ax.set_ylim(*options["ylim"])
    fig.suptitle(title, fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return path


def weights_panel(result, n_out: int = 1, title: str = "weights per epoch") -> Panel:
    """The thesis's weight plots: every weight against the epoch (first output)."""
    history = np.real(result.weights_history(n_out)[:, 0, :])
    curves = [(None, history[:, i], "") for i in range(history.shape[1])]
    return (title, curves, {"xlabel": "epoch"})


def loss_panel(results: dict[str, Any], title: str = "convergence") -> Panel:
    """Loss per epoch of one or more fits (log scale)."""
    return (
        title,
        [(None, r.loss, name) for name, r in results.items()],
        {"log": True, "xlabel": "epoch"},
    )


def ylim_of(y: np.ndarray, margin: float = 0.5) -> tuple[float, float]:
    """Limits around a measured signal, so a diverging model stays readable."""
    lo, hi = float(np.min(y)), float(np.max(y))
    pad = margin * (hi - lo + 1e-12)
    return lo - pad, hi + pad
