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


def test_verdicts_come_from_the_measured_numbers():
    good = {"test": {"free_run_nrmse": [0.01], "diverged_at": None}, "seconds": 1.0, "epochs": 3}
    assert thesis.verdict("p_controlled_pendulum", good)["holds"] is True
    bad = {"test": {"free_run_nrmse": [0.5], "diverged_at": None}, "seconds": 1.0, "epochs": 3}
    assert thesis.verdict("p_controlled_pendulum", bad)["holds"] is False
    diverged = {"test": {"free_run_nrmse": None, "diverged_at": 40}}
    assert thesis.verdict("p_controlled_pendulum", diverged)["holds"] is False
    slow_adam = {
        name: {"settle_sample": s, "test": {"free_run_nrmse": [0.01], "diverged_at": None}}
        for name, s in (("NGD", 200), ("Adam", 3000))
    }
    record_ = thesis.verdict("second_order_online", slow_adam)
    assert record_["holds"] is False and record_["thesis"] == "fig 9-12"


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
