"""The wings of agents/ import only the wings below them, and no module imports ``agents``."""

import pathlib
import re

import agents

ORDER = ["core", "estimation", "learners", "maths", "units", "models", "data", "online"]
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


def test_no_import_circle_among_the_modules_type_hints_included():
    """Helpers take their model through a Protocol (e.g. models/mechanism_structure.py)."""
    import ast

    mods = {}
    for path in ROOT.rglob("*.py"):
        name = ".".join(path.relative_to(ROOT.parent).with_suffix("").parts)
        deps = set()
        for node in ast.walk(ast.parse(path.read_text())):
            if (
                isinstance(node, ast.ImportFrom)
                and node.module
                and node.module.startswith("agents")
            ):
                deps |= {node.module} | {f"{node.module}.{a.name}" for a in node.names}
            elif isinstance(node, ast.Import):
                deps |= {a.name for a in node.names}
        mods[name] = deps
    graph = {m: {d for d in deps if d in mods and d != m} for m, deps in mods.items()}

    def reaches(start, goal, seen):
        for nxt in graph[start]:
            if nxt == goal or (nxt not in seen and (seen.add(nxt) or reaches(nxt, goal, seen))):
                return True
        return False

    assert [m for m in graph if reaches(m, m, set())] == []
