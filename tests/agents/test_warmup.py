"""python -m agents.warmup compiles (or loads) every kernel family and says so."""

from agents import warmup


def test_warmup_runs_every_kernel_family(capsys):
    labels = [label for label, _ in warmup.steps()]
    assert len(labels) == 6 and any("online learners" in lab for lab in labels)
    assert any("2 joints" in lab for lab in labels)  # the README arm's variants
    assert warmup.main() == 0
    assert "compiled (or loaded from the cache) in" in capsys.readouterr().out
