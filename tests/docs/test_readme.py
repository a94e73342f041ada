"""Every Python snippet of the README runs, in order, as a reader would paste them."""

import os
import re
from pathlib import Path

import pytest

README = Path(__file__).resolve().parents[2] / "README.md"
NEEDS_DATA = "<!-- readme-test: needs-data"
DATA = Path(__file__).resolve().parents[2] / ".." / "shared" / "data"  # the team's local copy


def snippets():
    """The README's ```python blocks, each with whether it needs the measured data."""
    text = README.read_text()
    out = []
    for match in re.finditer(r"```python\n(.*?)```", text, flags=re.S):
        before = text[: match.start()].rstrip().splitlines()[-1] if match.start() else ""
        out.append((match.group(1), before.startswith(NEEDS_DATA)))
    return out


@pytest.mark.slow
def test_every_readme_snippet_runs(tmp_path, monkeypatch):
    blocks = snippets()
    assert len(blocks) >= 8
    assert sum(needs for _, needs in blocks) <= 1  # only the tank fit on the measured data
    have_data = (DATA / "CascadedTanks" / "dataBenchmark.mat").is_file()
    if have_data:  # where the download would have put them
        monkeypatch.setenv("HONU_DATA", str(DATA.resolve()))
    monkeypatch.chdir(tmp_path)  # snippets write files (pendulum.honu, episodes/)
    os.environ.setdefault("MPLBACKEND", "Agg")
    namespace: dict = {}
    for i, (code, needs_data) in enumerate(blocks):
        if needs_data and not have_data:
            compile(code, f"README snippet {i}", "exec")  # still valid Python
            continue
        try:
            exec(compile(code, f"README snippet {i}", "exec"), namespace)  # noqa: S102
        except Exception as exc:  # noqa: BLE001 - say which snippet broke
            pytest.fail(f"README snippet {i} raised {type(exc).__name__}: {exc}\n{code}")
