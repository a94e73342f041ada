"""agents.select: blocked folds, candidates that fail never win, a verdict that warns."""

import warnings

import gymnasium
import numpy as np
import pytest

import honu_gym
from agents import LNU, MechanismHONU, select
from agents.data import fold_fits, selection
from agents.data.candidates import Candidate, candidates_for
from agents.data.folds import blocked_folds
from agents.data.selection import SelectionWarning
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


MARK = 0.123456789


class Oracle:
    """Knows the plant ``y(k) = u(k-1)`` exactly, but explodes where ``u`` holds the marker."""

    max_lag = 1

    def fit(self, u, y, **_):
        return None

    def simulate(self, u, y_head):
        u = np.asarray(u, float).ravel()
        if np.any(u == MARK):
            return np.full(len(u), np.nan)
        return np.concatenate([np.asarray(y_head, float).ravel()[:1], u[:-1]])

    def predict(self, u, y, steps_ahead=1):
        return self.simulate(u, y)


class Mean:
    """A poor, stable model: the head's mean forever."""

    max_lag = 1

    def fit(self, u, y, **_):
        return None

    def simulate(self, u, y_head):
        return np.full(len(u), float(np.mean(y_head)))

    def predict(self, u, y, steps_ahead=1):
        return np.full(len(u), float(np.mean(y)))


def fake(name, model_class, **screen):
    return Candidate(name, "generic", lambda dt, n_in, n_out, outputs: model_class(), screen=screen)


def use(monkeypatch, *pool):
    monkeypatch.setattr(selection, "candidates_for", lambda kind, n, outputs: list(pool))


@pytest.fixture
def eq49():
    u = steps(np.random.default_rng(0), 2000)
    return u, simulate_eq49(u, noise=0.01, rng=np.random.default_rng(1))


def test_a_diverging_or_failing_candidate_never_wins(monkeypatch, eq49):
    lnu = Candidate(
        "LNU", "generic", lambda dt, n_in, n_out, outputs: LNU(2, 2), screen={"mode": "static"}
    )
    use(monkeypatch, fake("exploding", Exploding), fake("broken", Broken), lnu)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", SelectionWarning)
        chosen = select(*eq49, dt=1.0, kind="generic", progress=False)
    assert chosen.name == "LNU" and isinstance(chosen.model, LNU)
    rows = {r["name"]: r for r in chosen.table}
    assert rows["exploding"]["nrmse"] == np.inf and "diverged on fold" in rows["exploding"]["note"]
    assert "cannot fit this" in rows["broken"]["note"]
    assert rows["LNU"]["nrmse"] < 0.05
    assert "<- chosen" in str(chosen).splitlines()[1]
    assert repr(chosen).startswith("Selection('LNU', kind='generic'") and len(repr(chosen)) < 120
    use(monkeypatch, fake("exploding", Exploding))
    with pytest.raises(RuntimeError, match="every candidate failed or diverged"):
        select(*eq49, dt=1.0, kind="generic", progress=False)


def test_fallback_and_noise_floor_warnings_fire_on_crafted_data_and_not_on_clean(monkeypatch):
    k = np.arange(900.0)
    u = np.sin(0.05 * k) + 0.5 * np.sin(0.13 * k + 1.0)  # smooth: a low noise floor
    y = np.concatenate([[0.0], u[:-1]])  # y(k) = u(k-1), no noise
    marked = u.copy()
    marked[700] = MARK  # the oracle explodes on the last fold only
    use(monkeypatch, fake("oracle", Oracle), fake("mean", Mean))
    with pytest.warns(SelectionWarning) as caught:
        chosen = select(marked, np.concatenate([[0.0], marked[:-1]]), dt=1.0, progress=False)
    texts = " ".join(str(w.message) for w in caught)
    assert chosen.name == "mean"
    assert "is a fallback" in texts and "oracle" in texts and "diverged on fold 2" in texts
    assert "x the noise floor" in texts and "worse than persistence" in texts
    assert chosen.warnings and all(w in str(chosen) for w in chosen.warnings)
    # the clean, exactly modelled case: no warning at all
    use(monkeypatch, fake("oracle", Oracle))
    with warnings.catch_warnings():
        warnings.simplefilter("error", SelectionWarning)
        chosen = select(u, y, dt=1.0, progress=False)
    assert chosen.name == "oracle" and chosen.warnings == []


def test_folds_never_cross_a_recording_boundary():
    lengths = (900, 120, 1500)
    recs = [
        (1000.0 * r + np.arange(n, dtype=float)[:, None], np.zeros((n, 1)))
        for r, n in enumerate(lengths)
    ]
    folds = blocked_folds(recs, 3, min_block=60)
    for fold in folds:
        for u, _, r, first in fold.train:
            assert np.all(np.diff(u[:, 0]) == 1.0)  # one contiguous piece of one record
            assert u[0, 0] == 1000.0 * r + first
        held = [h for h in fold.holdout if h is not None]
        for (u, _), (a, b) in zip(fold.valid, held, strict=True):
            assert np.all(np.diff(u[:, 0]) == 1.0) and len(u) == b - a
            seen = np.concatenate([t[0][:, 0] for t in fold.train])
            assert not np.isin(u[:, 0], seen).any()  # never trained on its own block
    # the short record (120 < 3 x 60) trains in every fold and is never validated on
    assert all(fold.holdout[1] is None for fold in folds)
    held = np.concatenate([v[0][:, 0] for fold in folds for v in fold.valid])
    expected = np.concatenate([recs[0][0][:, 0], recs[2][0][:, 0]])
    np.testing.assert_array_equal(np.sort(held), expected)
    with pytest.raises(ValueError, match="no recording is long enough"):
        blocked_folds([recs[1]], 3, min_block=60)


def pendulum_records(observe=None, n=1500, seed=2):
    kwargs = {"observe": observe} if observe else {}
    env = gymnasium.make("honu_gym/TorsionalPendulum-v0", max_episode_steps=None, **kwargs)
    u = np.clip(honu_gym.multisine(np.random.default_rng(seed), n, 0.05, 0.5, 1.0), -3, 3)
    y = [env.reset(seed=0)[0]] + [env.step(u[k : k + 1])[0] for k in range(n - 1)]
    return u.reshape(-1, 1), np.array(y)


@pytest.mark.slow
def test_the_refit_winner_equals_a_direct_fit_with_its_options():
    u, y = pendulum_records()
    chosen = select(u, y, dt=0.05, candidates=["CONS", "CONS Coulomb", "LNU(4,4)"], progress=False)
    assert chosen.name.startswith("CONS") and chosen.kind == "mechanism"
    assert chosen.row["nrmse"] < 1e-3 and np.isfinite(chosen.row["refit_nrmse"])
    direct = MechanismHONU(0.05, outputs="angles", **chosen.options)
    direct.fit(u, y, **chosen.fit_options)
    np.testing.assert_allclose(chosen.model.theta, direct.theta, rtol=1e-9, atol=1e-12)
    # a free mechanism's fold fits take a fixed process noise; its refit searches it
    free = select(u, y, dt=0.05, candidates=["MECH estimator weak"], progress=False)
    assert all(
        c.screen["process_noise"] > 0 for c in candidates_for("mechanism", 1) if "MECH" in c.name
    )
    assert "process_noise" not in free.fit_options
    direct = MechanismHONU(0.05, **free.options)
    direct.fit(u, y, **free.fit_options)
    np.testing.assert_allclose(free.model.process_noise, direct.process_noise, rtol=1e-12)


def test_selection_is_deterministic_on_every_backend_and_checks_its_arguments(eq49):
    names = ["LNU(4,4)", "QNU(3,3) static", "CNU(2,2) static"]
    runs = [select(*eq49, dt=1.0, candidates=names, n_jobs=j, progress=False) for j in (1, 1, 2)]
    for other in runs[1:]:
        assert other.name == runs[0].name
        assert [r["nrmse"] for r in other.table] == [r["nrmse"] for r in runs[0].table]
    with pytest.raises(ValueError, match="kind must be one of"):
        select(*eq49, dt=1.0, kind="robot")
    with pytest.raises(ValueError, match="unknown candidates"):
        select(*eq49, dt=1.0, candidates=["LNU(9,9)"])
    with pytest.raises(ValueError, match="folds must be an integer >= 2|folds must be"):
        select(*eq49, dt=1.0, folds=1)
    with pytest.raises(ValueError, match="dt must be"):
        select(*eq49, dt=0.0)
    with pytest.raises(ValueError, match="candidates must be a list of names"):
        select(*eq49, dt=1.0, candidates="LNU(4,4)")
    with pytest.raises(ValueError, match='outputs="state" needs'):
        select(*eq49, dt=1.0, outputs="state")


def test_candidates_come_from_the_option_grids():
    names = [c.name for c in candidates_for("mechanism", 1)]
    assert (
        "CONS Coulomb, actuator lag, offset" in names
        and "MECH Coulomb, actuator lag, estimator weak" in names
    )
    assert len(names) == len(set(names)) == 8 + 8 + 1
    arm = [c.name for c in candidates_for("mechanism", 2)]
    assert "CONS sparsity 0.01" in arm and len(arm) == 16 + 16 + 1
    loop = [c.name for c in candidates_for("closed_loop", 1)]
    assert "CONS reference, Coulomb" in loop and "CONS spring" in loop


def test_the_state_output_winner_steps_in_the_model_env_with_a_state_reward():
    u, x = pendulum_records(observe="state")
    chosen = select(u, x, dt=0.05, outputs="state", candidates=["CONS"], progress=False)
    assert isinstance(chosen.model, MechanismHONU) and chosen.model.n_outputs == 2
    kwargs = {"observe": "state"}
    model_env = gymnasium.make(
        "agents/HonuModel-v0",
        unit=chosen.model,
        plant="honu_gym/TorsionalPendulum-v0",
        plant_kwargs=kwargs,
    )
    plant = gymnasium.make("honu_gym/TorsionalPendulum-v0", **kwargs)
    actions = np.random.default_rng(5).uniform(-2, 2, (60, 1))
    out = []
    for env in (model_env, plant):
        obs, _ = env.reset(seed=1)
        rows = []
        for a in actions:
            obs, reward, *_ = env.step(a)
            rows.append([*obs, reward])
        out.append(np.array(rows))
    np.testing.assert_allclose(out[0], out[1], atol=0.05)


class Skewed(Oracle):
    """Near the plant everywhere but on the block that holds the marker."""

    def simulate(self, u, y_head):
        u = np.asarray(u, float).ravel()
        exact = np.concatenate([np.asarray(y_head, float).ravel()[:1], u[:-1]])
        return exact + (0.5 if np.any(u == MARK) else 0.01)


def test_a_validation_one_fold_decides_is_flagged(monkeypatch):
    k = np.arange(900.0)
    u = np.sin(0.05 * k) + 0.5 * np.sin(0.13 * k + 1.0)
    u[700] = MARK
    use(monkeypatch, fake("skewed", Skewed))
    with pytest.warns(SelectionWarning, match="validation is dominated by fold 2"):
        select(u, np.concatenate([[0.0], u[:-1]]), dt=1.0, progress=False)


class Slow:
    """A fit that takes ``seconds`` (a candidate a time limit must cut short)."""

    max_lag = 1
    seconds = 5.0

    def fit(self, u, y, **_):
        import time

        time.sleep(self.seconds)

    def simulate(self, u, y_head):
        return np.full(len(u), float(np.mean(y_head)))

    def predict(self, u, y, steps_ahead=1):
        return np.full(len(u), float(np.mean(y)))


class SlowKernel(Slow):
    """A fit whose kernel turns the alarm's exception into numba's SystemError (seen in select:
    "CPUDispatcher(filter_pass) returned a result with an exception set"), then goes on."""

    def fit(self, u, y, **_):
        import time

        try:
            time.sleep(5.0)
        except Exception as exc:  # noqa: BLE001 - as numba's dispatcher does
            message = "CPUDispatcher(kernel) returned a result with an exception set"
            raise SystemError(message) from exc


def test_a_time_limit_inside_a_compiled_kernel_still_gives_the_partial_selection(monkeypatch, eq49):
    use(monkeypatch, fake("mean", Mean), fake("kernel", SlowKernel))
    with pytest.warns(SelectionWarning, match="time limit of 2 s passed"):
        chosen = select(*eq49, dt=1.0, kind="generic", progress=False, time_limit=2.0)
    rows = {r["name"]: r for r in chosen.table}
    assert chosen.name == "mean" and "stopped at the time limit" in rows["kernel"]["note"]


def test_a_time_limit_returns_a_partial_selection_with_the_table_and_a_warning(monkeypatch, eq49):
    import time

    use(monkeypatch, fake("mean", Mean), fake("slow", Slow), fake("never", Mean))
    start = time.perf_counter()
    with pytest.warns(SelectionWarning, match="time limit of 1 s passed"):
        chosen = select(*eq49, dt=1.0, kind="generic", progress=False, time_limit=1.0)
    assert time.perf_counter() - start < 4.0  # the 5 s fit was interrupted
    rows = {r["name"]: r for r in chosen.table}
    assert chosen.name == "mean" and chosen.model is not None and not chosen.refit
    assert "stopped at the time limit" in rows["slow"]["note"]
    assert rows["never"]["note"] == "not run: the time limit passed"
    assert "partial" in chosen.warnings[0]
    use(monkeypatch, fake("slow", Slow))
    with pytest.warns(SelectionWarning, match="before any candidate validated"):
        empty = select(*eq49, dt=1.0, kind="generic", progress=False, time_limit=1.0)
    assert empty.name == "" and empty.model is None and len(empty.table) == 1


def test_an_inapplicable_candidate_never_reaches_its_fit(monkeypatch):
    rec = honu_gym.record(
        "honu_gym/PlanarManipulator-v0", "steps", 1200, seed=0, amplitude=0.3, drive="joint1"
    )
    fits = []
    original = MechanismHONU.fit

    def counting(self, *args, **kwargs):
        fits.append(self.reference)
        return original(self, *args, **kwargs)

    monkeypatch.setattr(MechanismHONU, "fit", counting)
    monkeypatch.setattr(MechanismHONU, "screen", lambda self, *a, **k: fits.append(self.reference))
    names = ["CONS reference", "CONS reference, Coulomb"]
    with pytest.raises(RuntimeError, match="every candidate failed"):
        select(rec.u, rec.y, dt=0.01, kind="closed_loop", candidates=names, progress=False)
    assert fits == []  # neither was built into a fit
    rows = [
        r
        for c in candidates_for("closed_loop", 2)
        if c.name in names
        for r in [c.inapplicable(0.01, 1, 2, "angles", 800)]
    ]
    assert all("one angle per joint: 2 joints, 1 inputs" in r for r in rows)
    big = next(c for c in candidates_for("mechanism", 6) if c.name == "CONS")
    assert "weights for about" in big.inapplicable(0.1, 6, 6, "angles", 2000)  # 2337 weights
    assert "GiB available" in big.inapplicable(0.1, 6, 6, "angles", 40_000)  # 84 GiB
    small = next(c for c in candidates_for("mechanism", 3) if c.name == "CONS")  # 156 weights
    assert small.inapplicable(0.1, 3, 3, "angles", 4_000) == ""


class CountingMean(Mean):
    """A poor model that records how many samples each of its fits saw."""

    sizes: list = []

    def fit(self, u, y, **_):
        parts = u if isinstance(u, list) else [u]
        CountingMean.sizes.append(sum(len(p) for p in parts))


def test_racing_picks_the_exhaustive_winner_and_drops_the_rest_on_the_subsample(monkeypatch):
    # y(k) = u(k-1): the oracle is exact, the means are poor and alike
    u = steps(np.random.default_rng(3), 6000)
    y = np.concatenate([[0.0], u[:-1]])
    pool = [fake("oracle", Oracle)] + [fake(f"mean {i}", CountingMean) for i in range(5)]
    use(monkeypatch, *pool)
    CountingMean.sizes = []
    raced = select(u, y, dt=1.0, kind="generic", progress=False)
    raced_sizes = list(CountingMean.sizes)
    exhaustive = select(u, y, dt=1.0, kind="generic", progress=False, race=False)
    assert raced.name == exhaustive.name == "oracle"
    stages = {}
    for r in raced.table:
        stages.setdefault(r["name"], []).append(r["stage"])
    assert all(s[0] == "race" for s in stages.values())  # every candidate raced first
    dropped = [n for n, s in stages.items() if s == ["race"]]
    # ceil(6 / 3) = 2 go on (the oracle and the best mean, its family's best)
    assert len(dropped) == 4 and "oracle" not in dropped
    assert all("not promoted" in r["note"] for r in raced.table if r["name"] in dropped)
    # a dropped candidate was fitted on the subsample only: 3 folds x 1,000 of 1,500 samples
    race_fits, full_fits = raced_sizes[: 5 * 3], raced_sizes[5 * 3 :]
    assert max(race_fits) <= fold_fits.RACE_SAMPLES
    assert len(full_fits) == 3 and min(full_fits) > fold_fits.RACE_SAMPLES  # one mean, 3 folds
    assert not any(r["stage"] == "race" for r in exhaustive.table)
    assert raced.rule.startswith("the lowest excess error") and "decided by" in str(raced)


class AtOnceMean(Mean):
    """A poor model screened on every fold at once (as the consistent family is)."""

    calls: list = []

    def screen(self, us, ys, holdouts, smoothed=None, **_):
        AtOnceMean.calls.append(sum(len(a) for a in us))
        return [Mean() for _ in holdouts]


def test_a_candidate_screened_at_once_skips_the_race_and_is_screened_first(monkeypatch):
    u = steps(np.random.default_rng(3), 6000)
    y = np.concatenate([[0.0], u[:-1]])
    at_once = Candidate("at once", "generic", lambda *a: AtOnceMean(), screen_folds=True)
    pool = [fake("oracle", Oracle)] + [fake(f"mean {i}", CountingMean) for i in range(4)]
    use(monkeypatch, *pool, at_once)
    AtOnceMean.calls = []
    chosen = select(u, y, dt=1.0, kind="generic", progress=False)
    stages = [(r["name"], r["stage"]) for r in chosen.table]
    assert stages[0] == ("at once", "screen")  # before the race
    assert [s for n, s in stages if n == "at once"] == ["screen"]
    assert AtOnceMean.calls == [len(u)]  # once, on the full records
    assert chosen.name == "oracle"


def test_a_screen_that_scores_as_a_taken_one_is_not_refined_again():
    from agents.data.ranking import to_refine

    def screened(name, folds):
        return {"name": name, "excess": float(np.mean(folds)), "nrmse": float(np.mean(folds)),
                "folds": list(folds), "n_options": name.count(",") + (" " in name)}  # fmt: skip

    rows = [
        screened("CONS sparsity 0.01", [0.01, 0.02, 0.03]),
        screened("CONS Coulomb, sparsity 0.01", [0.01, 0.02, 0.03]),  # Coulomb fitted to 0
        screened("CONS Coulomb", [0.011, 0.02, 0.03]),
        screened("MECH", [0.01, 0.02, 0.03]),  # another family: its own model
    ]
    assert to_refine(rows, 2) == ["CONS sparsity 0.01", "CONS Coulomb", "MECH"]
    # a structural family far behind: refined while the best leaves room above the floor
    far = rows[:1] + [screened("MECH", [0.3, 0.3, 0.3])]
    assert to_refine(far, 2, floor=0.001) == ["CONS sparsity 0.01", "MECH"]
    assert to_refine(far, 2, floor=0.02) == ["CONS sparsity 0.01"]  # 0.02: within 3 floors


def test_the_table_says_when_preference_decided_among_tied_rows(monkeypatch, eq49):
    use(monkeypatch, fake("mean", Mean), fake("mean, again", Mean))
    with pytest.warns(SelectionWarning):  # the mean is far above the noise floor
        chosen = select(*eq49, dt=1.0, kind="generic", progress=False)
    assert chosen.name == "mean"  # tied: the one with fewer options
    assert chosen.rule.startswith("preference among 2 rows")


def test_no_refinement_runs_when_the_best_screen_is_within_the_noise_band(eq49):
    # 1 % noise on an exactly representable plant: the static LNU sits at the noise floor
    u, y = eq49
    chosen = select(u, y, dt=1.0, kind="generic", candidates=["LNU(4,4)"], progress=False)
    assert [r["stage"] for r in chosen.table] == ["screen"]
    assert "within the noise band" in chosen.row["note"]


def test_a_refinement_worse_than_its_screen_on_the_first_fold_stops_there(monkeypatch):
    # the "refinement" of a mean shifts it by one: its first fold scores far worse
    u = steps(np.random.default_rng(3), 2000)
    y = np.concatenate([[0.0], u[:-1]])
    refits = []

    class Refined(Mean):
        shift = 0.0

        def fit(self, u, y, **options):
            refits.append(options.get("mode"))
            self.shift += options.get("mode") == "dynamic"

        def simulate(self, u, y_head):
            return super().simulate(u, y_head) + self.shift

    mean = Candidate(
        "mean", "generic", lambda *a: Refined(), screen={"mode": "static"},
        refine={"mode": "dynamic"},
    )  # fmt: skip
    use(monkeypatch, mean)
    with pytest.warns(SelectionWarning, match="noise floor"):  # a mean is far above it
        chosen = select(u, y, dt=1.0, kind="generic", progress=False, refit=False)
    refined = next(r for r in chosen.table if r["stage"] == "refined")
    assert refits.count("dynamic") == 1  # fold 0 only, not the 3 folds
    assert refined["note"].startswith("pruned: fold 0") and not np.isfinite(refined["nrmse"])
    assert chosen.row["stage"] == "screen" and not any("fallback" in w for w in chosen.warnings)
