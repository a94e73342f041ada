import numpy as np
import pytest

from benchmarks import thesis
from benchmarks.metrics import free_run_score, nrmse
from benchmarks.plants import record


def test_nrmse_is_rms_over_std():
    y = np.array([0.0, 1.0, 0.0, 1.0])
    np.testing.assert_allclose(nrmse(y + 0.1, y), [0.1 / 0.5])
    np.testing.assert_allclose(nrmse(np.c_[y, 2 * y], np.c_[y, 2 * y]), [0.0, 0.0])


def test_free_run_score_reports_divergence_by_sample():
    y = np.sin(np.arange(100) / 5.0)
    sim = y.copy()
    sim[60:] = 1e3
    score = free_run_score(sim, y, start=5)
    assert score.nrmse is None and score.diverged_at == 60
    sim[60:] = np.nan
    assert free_run_score(sim, y, start=5).diverged_at == 60
    ok = free_run_score(y + 0.01, y, start=5)
    assert ok.diverged_at is None and ok.nrmse[0] == pytest.approx(0.01 / np.std(y[5:]))


def test_settle_sample():
    errors = np.r_[np.ones(100), 0.001 * np.ones(400)]
    assert thesis.settle_sample(errors, threshold=0.1, window=20) == 100
    assert thesis.settle_sample(np.ones(300), threshold=0.1) is None


def _ok(nrmse=0.01):
    return {"free_run_nrmse": [nrmse], "diverged_at": None}


DIVERGED = {"free_run_nrmse": None, "diverged_at": 40}
TRAINED = {"loss_start": 1.0, "loss_end": 1e-6, "loss_ratio": 1e-6}
UNTRAINED = {"loss_start": 1.0, "loss_end": 0.5, "loss_ratio": 0.5}
LEARNERS = ["LevenbergMarquardt(2 epochs)", "ConjugateGradient(100 epochs)"]

# per experiment: numbers for which the claim holds, and for each clause numbers that
# break it (a verdict that can fail in every way its claim can)
CASES = {
    "second_order_online": (
        {
            "NGD": {"settle_sample": 400, "test": _ok()},
            "Adam": {"settle_sample": 200, "test": _ok()},
        },
        {
            "both learners settle": {"NGD": {"settle_sample": None, "test": _ok()}},
            "Adam settles within": {"Adam": {"settle_sample": 390, "test": _ok()}},
            "the frozen units follow": {"Adam": {"settle_sample": 200, "test": DIVERGED}},
        },
    ),
    "p_controlled_pendulum": (
        {"test": _ok(), "training": TRAINED},
        {
            "trained": {"training": UNTRAINED},
            "follows new steps": {"test": _ok(0.5)},
        },
    ),
    "torsional_pendulum": (
        {
            "dynamic_training": TRAINED,
            "dynamic_free_run_small": _ok(),
            "dynamic_free_run": DIVERGED,
            "static_one_step_nrmse": 0.005,
        },
        {
            "the dynamic CNU trained": {"dynamic_training": UNTRAINED},
            "follows small steps": {"dynamic_free_run_small": _ok(0.3)},
            "fails at large steps": {"dynamic_free_run": _ok(0.05)},
            "the static CNU predicts": {"static_one_step_nrmse": 0.02},
        },
    ),
    "manipulator": (
        {
            "learners": [LEARNERS, LEARNERS],
            "static_training": [TRAINED, TRAINED],
            "static_small_one_step_nrmse": [0.005, 0.005],
            "static_large_one_step_nrmse": [0.008, 0.009],
            "static_small_free_run": [_ok(0.5), _ok()],
            "dynamic_small_free_run": [_ok(), _ok(0.05)],
            "static_large_free_run": [DIVERGED, _ok()],
            "dynamic_large_free_run": [_ok(), _ok(0.4)],
        },
        {
            "trained (loss fell 100x), CG ran": {
                "learners": [["LevenbergMarquardt(2 epochs)", "ConjugateGradient(0 epochs)"]] * 2
            },
            "one step ahead on small and large": {"static_large_one_step_nrmse": [0.008, 0.03]},
            "free run on small steps": {"dynamic_small_free_run": [_ok(), DIVERGED]},
            "free run fails on large steps": {"dynamic_large_free_run": [_ok(), _ok()]},
        },
    ),
    "impedance": (
        {
            "L-M dynamic": {
                "free_run_nrmse_real": 1e-6,
                "free_run_nrmse_imag": 1e-6,
                "training": TRAINED,
            },
            "RLS online": {"free_run_nrmse_real": 0.01, "free_run_nrmse_imag": 0.02},
        },
        {
            "L-M trained": {
                "L-M dynamic": {
                    "free_run_nrmse_real": 1e-6,
                    "free_run_nrmse_imag": 1e-6,
                    "training": UNTRAINED,
                }
            },
            "Re and Im follow": {
                "RLS online": {"free_run_nrmse_real": 0.01, "free_run_nrmse_imag": 0.2}
            },
        },
    ),
    "table1": (
        {
            "persistence_mean_abs_error": 0.05,
            "HONU r=1": {"mean_abs_error": 0.001, "seconds": 0.01},
            "ECV-HONU r=1": {"mean_abs_error": 0.03, "seconds": 0.5},
        },
        {
            "the ECV-HONU trained": {"ECV-HONU r=1": {"mean_abs_error": 1.11, "seconds": 0.5}},
            "less accurate": {"ECV-HONU r=1": {"mean_abs_error": 0.0005, "seconds": 0.5}},
            "far slower": {"ECV-HONU r=1": {"mean_abs_error": 0.03, "seconds": 0.05}},
        },
    ),
}


@pytest.mark.parametrize("name", sorted(CASES))
def test_every_clause_of_every_verdict_can_fail(name):
    good, breaks = CASES[name]
    record_ = thesis.verdict(name, good)
    assert record_["holds"] is True, record_["clauses"]
    clauses = [c["clause"] for c in record_["clauses"]]
    assert len(breaks) == len(clauses)  # a failing case for every clause
    for words, change in breaks.items():
        bad = thesis.verdict(name, {**good, **change})
        failed = [c["clause"] for c in bad["clauses"] if not c["holds"]]
        assert bad["holds"] is False and any(words in f for f in failed), (words, failed)
    missing = thesis.verdict(name, {})  # a diverged run leaves numbers out: nothing holds
    assert missing["holds"] is False and not any(c["holds"] for c in missing["clauses"])


def test_the_thesis_report_has_every_number_and_no_json(tmp_path):
    from benchmarks import thesis_report

    records = [thesis.verdict(name, CASES[name][0]) for name in sorted(CASES)]
    text = thesis_report.write(records, tmp_path).read_text()
    assert "6 of 6 claims hold" in text and "{" not in text
    assert "| static_large_one_step_nrmse | 0.008 / 0.009 |" in text
    assert "| dynamic_free_run | diverged at 40 |" in text
    assert text.count("![") == 6
    assert "one-step mean \\|e\\| below" in text  # a pipe inside a cell is escaped
    lines = text.splitlines()
    width = None
    for i, line in enumerate(lines):  # every table row has as many cells as its header
        if i + 1 < len(lines) and lines[i + 1].startswith("|---"):
            width = line.count(" | ")
        elif line.startswith("| "):
            assert line.replace("\\|", "").count(" | ") == width, line


@pytest.mark.parametrize("name", ["impedance", "table1"])
def test_reduced_experiments_run_end_to_end(name):
    (rec,) = thesis.run([name], size="reduced")
    assert rec["experiment"] == name and isinstance(rec["holds"], bool) and rec["seconds"] > 0


def test_record_aligns_outputs_with_inputs():
    u = np.ones(5)
    y = record("honu_gym/SecondOrder-v0", u)
    np.testing.assert_allclose(y[:3], [0.0, 0.1628, 1.305 * 0.1628 + 0.3002])


def test_bad_size_is_named():
    with pytest.raises(ValueError, match="size must be one of"):
        thesis.table1(size="huge")


def test_a_reduced_thesis_check_is_never_reported_as_the_thesis_verdict():
    from benchmarks.report import markdown

    record = thesis.verdict("table1", {})  # no numbers: every clause fails
    for size, words in (
        ("reduced", "| not judged at the reduced size (`honu-bench thesis` judges it) |"),
        ("full", "| does not hold |"),
    ):
        text = markdown(
            [
                {
                    "suite": "quick",
                    "name": "t",
                    "status": "ok",
                    "metrics": {**record, "size": size},
                    "seconds": 1.0,
                }
            ]
        )
        assert words in text
        # a reduced run shows its numbers, never a holds / does not hold verdict or clause
        assert ("hold" in text.replace("threshold", "")) == (size == "full")
