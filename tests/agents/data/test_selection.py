"""agents.select: the best candidate by validation free run, never a diverging one."""

import numpy as np
import pytest

from agents import LNU, MechanismHONU, select
from agents.data import selection
from tests.agents.plants_for_tests import simulate_eq49, steps


class Exploding:
    """Fits anything; its free run doubles every sample (a diverging candidate)."""

    max_lag = 2

    def fit(self, u, y, **_):
        return None

    def simulate(self, u, y_head):
        y = np.asarray(y_head, float).ravel()
        return np.concatenate([y, 2.0 ** np.arange(len(u) - len(y))])[: len(u)]


class Broken:
    def fit(self, u, y, **_):
        raise ValueError("cannot fit this")


@pytest.fixture
def eq49():
    u = steps(np.random.default_rng(0), 2000)
    return u, simulate_eq49(u, noise=0.01, rng=np.random.default_rng(1))


def test_a_diverging_or_failing_candidate_never_wins(monkeypatch, eq49):
    pool = {
        "exploding": lambda dt, n_in, n_out: (Exploding(), {}),
        "broken": lambda dt, n_in, n_out: (Broken(), {}),
        "LNU": lambda dt, n_in, n_out: (LNU(2, 2), {"mode": "static"}),
    }
    monkeypatch.setitem(selection.CANDIDATES, "generic", pool)
    chosen = select(*eq49, dt=1.0)
    assert chosen.name == "LNU" and isinstance(chosen.model, LNU)
    rows = {r["name"]: r for r in chosen.table}
    assert rows["exploding"]["nrmse"] == np.inf and rows["exploding"]["diverged_at"] is not None
    assert "cannot fit this" in rows["broken"]["error"]
    assert rows["LNU"]["nrmse"] < 0.05
    assert "<- chosen" in str(chosen).splitlines()[1]
    monkeypatch.setitem(selection.CANDIDATES, "generic", {"exploding": pool["exploding"]})
    with pytest.raises(RuntimeError, match="every candidate failed or diverged"):
        select(*eq49, dt=1.0)


def test_selection_is_deterministic_and_checks_its_arguments(eq49):
    names = ["LNU(4,4) static", "QNU(3,3) static"]
    first, second = (select(*eq49, dt=1.0, candidates=names) for _ in range(2))
    assert first.name == second.name
    assert [r["nrmse"] for r in first.table] == [r["nrmse"] for r in second.table]
    with pytest.raises(ValueError, match="kind must be one of"):
        select(*eq49, dt=1.0, kind="robot")
    with pytest.raises(ValueError, match="unknown candidates"):
        select(*eq49, dt=1.0, candidates=["LNU(9,9)"])
    with pytest.raises(ValueError, match="validation must be a fraction"):
        select(*eq49, dt=1.0, validation=0.9)


def test_a_pendulum_chooses_a_mechanism_unit():
    import gymnasium

    import honu_gym  # noqa: F401

    u = np.clip(honu_gym.multisine(np.random.default_rng(2), 1600, 0.05, 0.5, 1.0), -3, 3)
    env = gymnasium.make("honu_gym/TorsionalPendulum-v0", max_episode_steps=None)
    y = [env.reset(seed=0)[0][0]] + [env.step(u[k : k + 1])[0][0] for k in range(len(u) - 1)]
    chosen = select(
        u,
        np.array(y),
        dt=0.05,
        kind="mechanism",
        candidates=["MECH minimal", "ANG-CNU(3,3) static"],
    )
    assert isinstance(chosen.model, MechanismHONU) and chosen.table[0]["nrmse"] < 1e-3
