"""``honu-bench``: run benchmark suites, write results.json, results.md and figures.

Examples: ``honu-bench quick``, ``honu-bench units thesis --out out/``,
``honu-bench speed --backend joblib``, ``honu-bench units --backend dask --scheduler tcp://host:8786``.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from benchmarks.names import BACKENDS, SUITES  # the rest is imported after the arguments

SUITE_HELP = {
    "quick": "LNU and CNU by L-M on two plants and two thesis checks (under 2 min)",
    "thesis": "every experiment of the thesis (docs/equations.md section 6), its verdict, "
    "its figure",
    "units": "unit type x learner x mode x plant x seed; the noise recipes (worst case); "
    "payload novelty",
    "consistent": "the mechanism (MechanismHONU): noise recipes (worst case), "
    "the motor rig, its costs against the plants, payload novelty",
    "selection": "agents.select against the best candidate in hindsight on every plant and "
    "noise level and the motor rig; its time for 20,000 samples",
    "speed": "micro-benchmarks against their anchors; cost against size (log-log slopes)",
    "peers": "SysIdentPy FROLS, PySINDy and padasip on the same splits (the peers extra)",
    "data": "the measured benchmarks (EMPS, Cascaded Tanks, Silverbox, coupled drives); "
    "get them once with --download (or name a copy with --data-dir)",
    "rl": "learn_on_model (PPO on the identified model) vs SAC on the plant; the pendulum, "
    "the motor rig and gymnasium's Pendulum-v1, clean, noisy, ensembles (rl extra; ~45 min)",
    "robot": "the 7-joint MuJoCo robot: base parameters (RigidChain), MechanismHONU and a "
    "subspace model on its 10 Hz log (robot extra)",
}


def _parser() -> argparse.ArgumentParser:
    suites = "\n".join(f"  {name:10s} {text}" for name, text in SUITE_HELP.items())
    parser = argparse.ArgumentParser(
        prog="honu-bench",
        description=__doc__.splitlines()[0],
        formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog=f"suites:\n{suites}\n\nOutputs in --out: results.json (one record per run, "
        "schema in benchmarks/schema.py), results.md (tables), figures/*.png, and "
        "results.partial.jsonl while it runs (nothing finished is lost on a crash).",
    )
    parser.add_argument("suites", nargs="+", choices=SUITES, help="suites to run, in order")
    parser.add_argument(
        "--out",
        type=Path,
        default=Path("honu-bench-results"),
        help="output folder (default: honu-bench-results)",
    )
    parser.add_argument(
        "--size",
        choices=("full", "reduced"),
        default="full",
        help="full: the benchmark; reduced: every suite shrunk to a few tasks of little data "
        "(for tests: seconds to minutes a suite)",
    )
    parser.add_argument(
        "--backend",
        choices=BACKENDS,
        default="serial",
        help="serial; joblib (local cores); dask (a cluster)",
    )
    parser.add_argument("--jobs", type=int, default=-1, help="joblib workers (-1: all cores)")
    parser.add_argument(
        "--scheduler",
        default=None,
        help="Dask scheduler address (dask backend; default: start a local cluster)",
    )
    parser.add_argument(
        "--data-dir",
        default=None,
        help="directory of the measured benchmarks (default: $HONU_DATA, else the cache "
        "--download fills)",
    )
    parser.add_argument(
        "--download",
        action="store_true",
        help="first download the measured benchmarks into --data-dir or the cache "
        "(the data extra: pip install 'honu-gym[data]')",
    )
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    return parser


def main(argv: list[str] | None = None) -> int:
    """Entry point; returns the process exit code (1 if a run failed, 2 if nothing ran).

    A suite with nothing to run (the data suite without the data) is skipped with the
    reason; the others run.
    """
    parser = _parser()
    args = parser.parse_args(argv)
    from benchmarks import report, thesis_report
    from benchmarks.runner import run_tasks
    from benchmarks.suites import build

    if args.data_dir:
        import os

        os.environ["HONU_DATA"] = args.data_dir
    if args.download:
        from benchmarks.download import download

        try:
            download(args.data_dir)
        except (ImportError, OSError, RuntimeError) as exc:
            print(f"honu-bench: download failed: {exc}", file=sys.stderr)
            return 2
    figures = str(args.out / "figures")
    tasks, skipped = [], []
    for suite in args.suites:
        built = build(suite, args.size, figures)
        if not built:
            skipped.append(suite)
            print(
                f"honu-bench: skipping the {suite} suite: nothing to run"
                + (" (no measured data: see above)" if suite == "data" else ""),
                file=sys.stderr,
            )
        tasks += built
    if not tasks:
        print(f"honu-bench: nothing ran (skipped: {', '.join(skipped)})", file=sys.stderr)
        return 2
    done: list[dict] = []
    partial = args.out / "results.partial.jsonl"
    args.out.mkdir(parents=True, exist_ok=True)
    with partial.open("w") as f:

        def keep(rec: dict) -> None:  # nothing finished is lost on a crash
            done.append(rec)
            f.write(json.dumps(rec, default=report.json_default) + "\n")
            f.flush()

        records = run_tasks(
            tasks,
            backend=args.backend,
            n_jobs=args.jobs,
            scheduler=args.scheduler,
            progress=not args.no_progress,
            on_record=keep,
        )
    command = ["honu-bench", *(argv if argv is not None else sys.argv[1:])]
    path = report.write_json(args.out, records, command)
    (args.out / "results.md").write_text(report.markdown(records))
    verdicts = [r["metrics"] for r in records if r["suite"] == "thesis" and r["status"] == "ok"]
    if verdicts:  # the one-page comparison with the thesis, figures embedded
        thesis_report.write(verdicts, args.out)
    report.figures(records, args.out / "figures")
    figs = sorted((args.out / "figures").glob("*.png"))
    partial.unlink()
    failed = [r for r in records if r["status"] == "error"]
    print(
        f"{len(records)} runs, {len(failed)} failed: {path}, {args.out / 'results.md'}, "
        f"{len(figs)} figure(s)" + (f"; skipped: {', '.join(skipped)}" if skipped else "")
    )
    for r in failed:
        print(f"  error in {r['name']}: {r['error'].splitlines()[0]}")
    return 1 if failed else 0


if __name__ == "__main__":
    raise SystemExit(main())
