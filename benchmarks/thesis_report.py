"""The thesis suite as one page a reader compares with the thesis, figure by figure.

For every experiment: the thesis's figures and their captions, our figure, the claim,
each clause of the verdict (holds or not), the measured numbers (3 significant digits,
one row per metric) and what was chosen where the thesis is silent. ``honu-bench thesis``
writes it as ``thesis.md`` beside ``results.md``.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

# the thesis's captions (abridged) and our figure, per experiment
THESIS_FIGURES: dict[str, tuple[str, str]] = {
    "second_order_online": (
        "Fig 9-12: training data of the second-order system (eq 49); dynamic LNU learning "
        "by NGD and by Adam; the frozen units tested on new steps.",
        "thesis_fig09-12_second_order.png",
    ),
    "p_controlled_pendulum": (
        "Fig 13-15: training data of the P-controlled pendulum; CNU weights learning by "
        "L-M; test of the dynamic CNU on new data.",
        "thesis_fig13-15_p_controlled.png",
    ),
    "torsional_pendulum": (
        "Fig 16-19: training data of the torsional pendulum; dynamic CNU weights by L-M; "
        "the dynamic CNU fails for large inputs (fig 18); the static CNU predicts one "
        "sample ahead (fig 19).",
        "thesis_fig16-19_pendulum.png",
    ),
    "manipulator": (
        "Fig 20-24: training data of the 2-DOF manipulator; both joints' CNU weights by L-M "
        "then CG (fig 21, 22); two dynamic HONUs fail especially for larger inputs "
        "(fig 23); two static HONUs predict one sample ahead for all inputs (fig 24).",
        "thesis_fig20-24_manipulator.png",
    ),
    "impedance": (
        "Fig 25-27: training data of the impedance; the recurrent CV-HONU learning; its "
        "test on new data (real and imaginary parts).",
        "thesis_fig25-27_impedance.png",
    ),
    "table1": (
        "Fig 28-30, table 1: ECV-HONU weights by L-M; static HONU and ECV-HONU one sample "
        "ahead; table 1: mean and std of |e| and the training time of both.",
        "thesis_fig28-30_table1.png",
    ),
}

# where the thesis is silent: what was chosen, and why
CHOICES: dict[str, str] = {
    "second_order_online": (
        "The thesis gives no step sizes: NGD's mu over 0.05-1.5 and Adam's alpha over "
        "0.001-0.1 are swept, one online pass from zero weights each; settling = the "
        "50-sample moving RMS of the a-priori error stays below 5 % of std(y); the verdict "
        "compares the best setting of each."
    ),
    "p_controlled_pendulum": (
        "From small random weights (1e-3 N(0, 1)), 20 L-M epochs on the free-run error; "
        "the best of three starts."
    ),
    "torsional_pendulum": (
        "The dynamic CNU from small random weights, 50 L-M epochs, the best of three "
        "starts (two of three end in a local minimum at loss 0.02; 20 epochs converge from "
        "none). 'Small inputs': steps of +-1 N m (training +-2 N m); 'large': +-2.5 N m."
    ),
    "manipulator": (
        "Per eq 63-66: joint 1 from 6 lags of q1 and 4 of the torque; joint 2 from 6 lags "
        "of q2 and the current q1 and torque. L-M for 2 epochs, then CG for 100 (so CG "
        "runs). Fig 23's 'dynamic HONUs' read both ways: the L-M+CG units run free, and a "
        "second pair trained on the free-run error from small random weights (20 epochs, "
        "best of three starts); either pair working on small steps passes that clause. "
        "Joint 2 reads the measured q1 in every test. Small steps +-1.5 N m, large +-4 "
        "(training +-3)."
    ),
    "impedance": (
        "L-M on the free-run error from small random complex weights (50 epochs); RLS "
        "(delta 1e-6) one online pass of one-step regressors from zero weights."
    ),
    "table1": (
        "Both static, by L-M (100 epochs at most), on the pendulum's training record; the "
        "ECV-HONU from the least-squares W for omega = 0.1. 'Trained' = its one-step mean "
        "|e| is below the persistence predictor's (y(k+1) = y(k))."
    ),
}


def fmt(value: Any) -> str:
    """A number with 3 significant digits; lists joined by ' / '; None as '-'."""
    if value is None:
        return "-"
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, float):
        return f"{value:.3g}"
    if isinstance(value, (list, tuple)):
        return " / ".join(fmt(v) for v in value)
    return str(value)


def cell(text: Any) -> str:
    """Text for a markdown table cell (a ``|`` inside, as in ``|e|``, would end the cell)."""
    return str(text).replace("|", "\\|")


def flatten(measured: Any, prefix: str = "") -> list[tuple[str, Any]]:
    """``(metric path, value)`` rows of a nested record (dicts joined by ' · ').

    A list of dicts (one per joint, per setting) is numbered; a free-run score reads as
    one value: its NRMSE, or "diverged at k".
    """
    if isinstance(measured, dict):
        if set(measured) == {"free_run_nrmse", "diverged_at"}:
            if measured["diverged_at"] is not None:
                return [(prefix, f"diverged at {measured['diverged_at']}")]
            return [(prefix, measured["free_run_nrmse"])]
        rows = []
        for key, value in measured.items():
            rows += flatten(value, f"{prefix} · {key}" if prefix else str(key))
        return rows
    if isinstance(measured, list) and measured and isinstance(measured[0], dict):
        rows = []
        for i, value in enumerate(measured, start=1):
            rows += flatten(value, f"{prefix} [{i}]")
        return rows
    if isinstance(measured, list) and measured and isinstance(measured[0], (list, tuple)):
        # a table of rows (the speed anchors): one row each, its empty cells left out
        return [
            (f"{prefix} [{i}]", " · ".join(fmt(v) for v in row if v not in ("", None)))
            for i, row in enumerate(measured, start=1)
        ]
    return [(prefix, measured)]


def metrics_table(measured: dict[str, Any]) -> list[str]:
    """The measured numbers as a markdown table, one row per metric."""
    lines = ["| metric | value |", "|---|---|"]
    lines += [f"| {cell(name)} | {cell(fmt(value))} |" for name, value in flatten(measured)]
    return lines


def markdown(records: list[dict[str, Any]], figures: str = "figures") -> str:
    """The one-page report of verdict records (the thesis suite's metrics)."""
    holds = sum(1 for r in records if r["holds"])
    lines = [
        "# The thesis, figure by figure",
        "",
        f"{holds} of {len(records)} claims hold. Source: the 2018 thesis on HONUs for "
        "systems with sinusoidal nonlinearity (docs/equations.md section 6); each claim "
        "is split into clauses judged from the measured numbers only.",
        "",
        "| thesis | claim | verdict |",
        "|---|---|---|",
    ]
    for r in records:
        verdict = "holds" if r["holds"] else "does not hold"
        lines.append(f"| {r['thesis']} | {cell(r['claim'])} | {verdict} |")
    lines.append("")
    for r in records:
        caption, png = THESIS_FIGURES.get(r["experiment"], ("", ""))
        verdict = "holds" if r["holds"] else "does not hold"
        lines += [f"## {r['thesis']}: {r['experiment'].replace('_', ' ')} ({verdict})", ""]
        lines += [f"**Thesis.** {caption}", "", f"**Claim.** {r['claim']}.", ""]
        if png:
            lines += [f"![{r['thesis']}, this run]({figures}/{png})", ""]
        lines += ["| clause | holds |", "|---|---|"]
        lines += [f"| {cell(c['clause'])} | {fmt(c['holds'])} |" for c in r.get("clauses", [])]
        lines += [""] + metrics_table(r["measured"]) + [""]
        if r["experiment"] in CHOICES:
            lines += [f"**Choices.** {CHOICES[r['experiment']]}", ""]
    return "\n".join(lines)


def write(records: list[dict[str, Any]], out: Path, figures: str = "figures") -> Path:
    """Write ``thesis.md`` into ``out``; return its path."""
    out.mkdir(parents=True, exist_ok=True)
    path = out / "thesis.md"
    path.write_text(markdown(records, figures))
    return path
