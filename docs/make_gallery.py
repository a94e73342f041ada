"""Draw the thesis suite's figures (reduced size) into docs/_static and list them."""

from __future__ import annotations

import sys
from pathlib import Path

from benchmarks.runner import run_tasks
from benchmarks.suites import build

here = Path(__file__).resolve().parent
static = here / "_static"
static.mkdir(exist_ok=True)
records = run_tasks(build("thesis", "reduced", str(static)), progress=True)  # a bar: ~40 s
# a reduced run draws the figures and checks the code; too little data to judge a claim
lines = ["| experiment | thesis | claim | run |", "|---|---|---|---|"]
for rec in records:
    m = rec["metrics"] or {}
    run = "drawn; judged by `honu-bench thesis`" if rec["status"] == "ok" else rec["status"]
    lines.append(f"| {rec['name']} | {m.get('thesis', '')} | {m.get('claim', '')} | {run} |")
lines.append("")
for png in sorted(static.glob("thesis_*.png")):
    title = png.stem.removeprefix("thesis_").replace("_", " ")
    lines += [f"## {title}", "", f"![{title}](_static/{png.name})", ""]
(here / "_gallery.md").write_text("\n".join(lines))
failed = [r["name"] for r in records if r["status"] != "ok"]
print(f"gallery: {len(records)} experiments, {len(list(static.glob('thesis_*.png')))} figures")
sys.exit(1 if failed else 0)
