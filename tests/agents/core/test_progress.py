"""Progress bars: shown when asked, never inside quiet() (the harness's own runs)."""

import io

from agents.core.progress import Progress, quiet


def test_a_bar_draws_and_quiet_silences_every_bar_inside():
    out = io.StringIO()
    bar = Progress(3, stream=out, desc="work", delay=0.0)
    for k in range(3):
        bar.step(f"item {k}")
    assert "work" in out.getvalue() and "3/3" in out.getvalue()
    silent = io.StringIO()
    with quiet():
        inner = Progress(3, stream=silent, desc="inner", delay=0.0)
        for _ in range(3):
            inner.step()
    assert silent.getvalue() == "" and not inner.enabled
    assert Progress(3, stream=io.StringIO(), delay=0.0).enabled  # quiet() ended
