"""The wings of agents/ import only the wings below them, and no module imports ``agents``."""

import pathlib
import re

import agents

ORDER = ["core", "estimation", "learners", "units", "models", "data", "online"]
ROOT = pathlib.Path(agents.__file__).parent


def test_every_wing_imports_only_the_wings_below_it():
    upward = []
    for path in ROOT.rglob("*.py"):
        rel = path.relative_to(ROOT).parts
        if len(rel) < 2:
            continue
        for target in re.findall(r"^\s*(?:from|import) agents(\.\w+)?", path.read_text(), re.M):
            if not target:  # "import agents" or "from agents import ...": the top package
                upward.append((str(path), "agents"))
            elif ORDER.index(target[1:]) > ORDER.index(rel[0]):
                upward.append((str(path), target))
    assert upward == []


def test_agents_knows_nothing_of_the_plants_or_the_harness():
    text = "\n".join(p.read_text() for p in ROOT.rglob("*.py"))
    assert not re.search(r"^\s*(from|import) (honu_gym|benchmarks)\b", text, re.M)
