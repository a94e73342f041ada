"""Write a run's results: results.json, results.md (tables) and figures/*.png.

The JSON schema is in :mod:`benchmarks.schema`.
"""

from __future__ import annotations

import json
import os
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

from agents.core.archive import usual_permissions
from benchmarks.schema import SCHEMA_VERSION, validate
from benchmarks.thesis_report import cell, fmt, metrics_table


def json_default(obj: Any) -> Any:
    """``json.dumps``'s ``default``: numpy scalars and arrays as Python numbers and lists."""
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, tuple):
        return list(obj)
    return str(obj)


def write_json(out: Path, records: list[dict], command: list[str]) -> Path:
    """Validate and write ``results.json`` atomically; return its path."""
    document = {
        "schema_version": SCHEMA_VERSION,
        "created": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
        "command": command,
        "records": json.loads(json.dumps(records, default=json_default)),
    }
    validate(document)
    out.mkdir(parents=True, exist_ok=True)
    path = out / "results.json"
    fd, tmp = tempfile.mkstemp(dir=out, suffix=".tmp")
    with os.fdopen(fd, "w") as f:
        json.dump(document, f, indent=1)
    usual_permissions(tmp)
    os.replace(tmp, path)
    return path


def _fmt(value: Any) -> str:
    if value is None:
        return "-"
    if isinstance(value, float):
        return f"{value:.3g}"
    if isinstance(value, list):
        return " / ".join(_fmt(v) for v in value)
    return str(value)


def _free_run_cell(metrics: dict) -> str:
    if metrics.get("diverged_at") is not None:
        return f"diverged at {metrics['diverged_at']}"
    return _fmt(metrics.get("free_run_nrmse"))


def markdown(records: list[dict]) -> str:
    """Tables per suite, from the records only."""
    lines = ["# honu-bench results", ""]
    for suite in dict.fromkeys(r["suite"] for r in records):
        rows = [r for r in records if r["suite"] == suite]
        lines += [f"## {suite}", ""]
        units = [
            r for r in rows if "one_step_nrmse" in r["metrics"] or "free_run_nrmse" in r["metrics"]
        ]
        if units:
            lines += [
                "| run | one-step NRMSE | free-run NRMSE | H20 | H100 | fit s | us/sample |",
                "|---|---|---|---|---|---|---|",
            ]
            for r in units:
                m = r["metrics"]
                lines.append(
                    f"| {r['name']} | {_fmt(m.get('one_step_nrmse'))} | {_free_run_cell(m)} | "
                    f"{_fmt(m.get('h20_nrmse'))} | {_fmt(m.get('h100_nrmse'))} | "
                    f"{_fmt(m.get('fit_seconds'))} | {_fmt(m.get('us_per_sample'))} |"
                )
            lines.append("")
        verdicts = [r for r in rows if "holds" in r["metrics"]]
        if verdicts:
            lines += ["| thesis | claim | verdict |", "|---|---|---|"]
            for r in verdicts:
                m = r["metrics"]
                verdict = "holds" if m["holds"] else "does not hold"
                reduced = m.get("size", "full") != "full"
                if reduced:  # too little data to judge a claim: no verdict is shown
                    verdict = "not judged at the reduced size (`honu-bench thesis` judges it)"
                lines.append(f"| {m['thesis']} | {cell(m['claim'])} | {verdict} |")
            lines.append("")
            for r in verdicts:  # every number, 3 significant digits (thesis.md: with figures)
                m = r["metrics"]
                lines += [f"**{m['thesis']}, {m['experiment']}**", ""]
                if m.get("size", "full") == "full":
                    lines += ["| clause | holds |", "|---|---|"]
                    lines += [
                        f"| {cell(c['clause'])} | {fmt(c['holds'])} |" for c in m.get("clauses", [])
                    ]
                    lines += [""]
                lines += metrics_table(m["measured"]) + [""]
        data = [r for r in rows if "scores" in r["metrics"]]
        if data:
            lines += [
                "| model | benchmark test | free-run RMSE | R^2 | fit s |",
                "|---|---|---|---|---|",
            ]
            for r in data:
                for sc in r["metrics"]["scores"]:
                    lines.append(
                        f"| {r['metrics']['model']} | {r['params']['name']}: {sc['test']} | "
                        f"{_fmt(sc['rmse'])} {sc['unit']} | {_fmt(sc['r2'])} | "
                        f"{_fmt(r['metrics']['fit_seconds'])} |"
                    )
            lines.append("")
        tables = [r for r in rows if "rows" in r["metrics"]]
        for r in tables:
            lines += [
                f"**{r['name']}** (cost ratio = ours / reference; below 1 is faster)",
                "",
                "| path | ours | reference | ratio | goal |",
                "|---|---|---|---|---|",
            ]
            for row in r["metrics"]["rows"]:
                lines.append(
                    f"| {row['path']} | {_fmt(row['ours'])} | {_fmt(row['reference'])} | "
                    f"{_fmt(row['ratio'])} | {row['goal']} |"
                )
            lines.append("")
        rl_runs = [
            r["metrics"]
            for r in rows
            if r["suite"] == "rl"
            and r["status"] == "ok"
            and "report" in r["metrics"].get("on_model", r["metrics"])
        ]
        if rl_runs:
            from benchmarks.rl import table

            lines += table(rl_runs) + [""]
        other = [
            r
            for r in rows
            if r not in units and r not in verdicts and r not in data and r not in tables
        ]
        for r in other:  # every number, one row per metric (no JSON, nothing cut off)
            lines += [f"**{r['name']}** ({r['status']})", ""]
            if r["metrics"]:
                lines += metrics_table(r["metrics"]) + [""]
        errors = [r for r in rows if r["status"] == "error"]
        for r in errors:
            lines.append(f"- error in **{r['name']}**: {r['error'].splitlines()[0]}")
        lines.append("")
    return "\n".join(lines)


def figures(records: list[dict], out: Path) -> list[Path]:
    """Log-log cost curves of the speed suite and a bar chart of free-run scores (PNG)."""
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
        from matplotlib.ticker import FuncFormatter, LogLocator, NullFormatter
    except ImportError:
        return []
    out.mkdir(parents=True, exist_ok=True)
    paths = []
    curves = {
        "fit time vs samples": ("n_samples", ["seconds"]),
        "features vs samples": ("n_samples", ["seconds"]),
        "fit time vs order": ("n_weights", ["seconds"]),
        "update cost vs weights": ("n_weights", ["NGD_us", "RLS_us"]),
        "free run vs horizon": ("horizons", ["seconds"]),
        "vector identifier cost vs N": ("num_envs", ["identifier_us", "numpy_nlms_us", "bare_us"]),
    }
    axis_names = {
        "num_envs": "sub-environments N",
        "n_samples": "samples",
        "n_weights": "weights",
        "horizons": "free-run horizon (samples)",
    }
    labels = {  # what a reader sees on the axes and in the legend
        "identifier_us": "VectorHonuIdentifier CNU(2,2)+NGD",
        "numpy_nlms_us": "hand-written batched numpy NLMS",
        "bare_us": "bare make_vec step",
        "NGD_us": "NGD update",
        "RLS_us": "RLS update",
        "seconds": "wall time",
    }
    ylabels = {
        "vector identifier cost vs N": "microseconds per sub-env step",
        "update cost vs weights": "microseconds per update",
    }
    for r in records:
        if r["suite"] != "speed" or r["name"] not in curves or r["status"] != "ok":
            continue
        xkey, ykeys = curves[r["name"]]
        fig, ax = plt.subplots(figsize=(6.5, 4.2))
        for ykey in ykeys:
            ax.loglog(r["metrics"][xkey], r["metrics"][ykey], "o-", label=labels.get(ykey, ykey))
        ax.set_ylabel(ylabels.get(r["name"], "seconds"), fontsize=9)
        slopes = {k: v for k, v in r["metrics"].items() if "exponent" in k}
        # the slopes on a line of their own: one long line was cut off at the edges
        fitted = f"\nlog-log slope: {', '.join(f'{k}={v:.2f}' for k, v in slopes.items())}"
        ax.set_title(r["name"] + (fitted if slopes else ""), fontsize=10)
        ax.set_xlabel(axis_names.get(xkey, xkey), fontsize=9)
        ax.tick_params(labelsize=8)
        for axis in (ax.xaxis, ax.yaxis):  # plain numbers at 1, 2, 5: no labels run together
            axis.set_major_locator(LogLocator(subs=(1.0, 2.0, 5.0)))
            axis.set_major_formatter(FuncFormatter(lambda v, _: f"{v:g}"))
            axis.set_minor_formatter(NullFormatter())
        ax.grid(alpha=0.3, which="both")
        ax.legend(fontsize=8)
        path = out / f"speed_{r['name'].replace(' ', '_')}.png"
        fig.tight_layout()
        fig.savefig(path, dpi=100)
        plt.close(fig)
        paths.append(path)
    rl_runs = [
        r["metrics"]
        for r in records
        if r["suite"] == "rl" and r["status"] == "ok" and "on_plant" in r["metrics"]
    ]
    if rl_runs:
        from benchmarks.rl import figure

        made = figure(rl_runs, out / "rl_return_vs_real_steps.png")
        if made:
            paths.append(made)
    scored = [r for r in records if r["status"] == "ok" and "free_run_nrmse" in r["metrics"]]
    if scored:
        paths.append(free_run_bars(scored, out / "free_run_nrmse.png", plt))
    return paths


def free_run_bars(scored: list[dict], path: Path, plt) -> Path:
    """Free-run NRMSE per run on a log axis, the value written on each bar.

    A diverged run is a red hatched bar to the axis' end with the sample where it
    diverged written on it.
    """
    values = [
        max(r["metrics"]["free_run_nrmse"]) if r["metrics"]["free_run_nrmse"] else None
        for r in scored
    ]
    finite = [v for v in values if v is not None and v > 0]
    low = min(finite) / 3 if finite else 1e-6
    high = max(1.0, *(3 * v for v in finite)) if finite else 10.0
    fig, ax = plt.subplots(figsize=(9, max(3.0, 0.32 * len(scored) + 1.2)))
    for i, (r, v) in enumerate(zip(scored, values, strict=True)):
        if v is None:
            ax.barh(i, high - low, left=low, color="#d62728", alpha=0.35, hatch="//")
            at = r["metrics"].get("diverged_at")
            ax.text(
                low * 1.3,
                i,
                f"diverged at sample {at}",
                va="center",
                fontsize=8,
                bbox={"facecolor": "white", "alpha": 0.9, "edgecolor": "none"},
            )
        else:
            ax.barh(i, v - low, left=low, color="#1f77b4")
            ax.text(v * 1.1, i, f"{v:.3g}", va="center", fontsize=8)
    ax.set_xscale("log")
    ax.set_xlim(low, high)
    ax.set_yticks(range(len(scored)), [r["name"][:60] for r in scored], fontsize=8)
    ax.invert_yaxis()
    ax.set_xlabel("free-run NRMSE (log; red hatched: diverged)", fontsize=9)
    ax.set_title("free run on the test record, every run", fontsize=10)
    ax.grid(axis="x", alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path
