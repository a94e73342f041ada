import numpy as np
import pytest

from honu_gym import aprbs, chirp, multisine, random_steps


def test_random_steps_respect_range_and_hold_times():
    u = random_steps(np.random.default_rng(0), 1000, -2.0, 3.0, 5, 12)
    assert u.shape == (1000,) and u.min() >= -2.0 and u.max() <= 3.0
    change = np.flatnonzero(np.diff(u)) + 1
    holds = np.diff(np.r_[0, change])
    assert holds.min() >= 5 and holds.max() <= 12


def test_aprbs_levels_and_real_steps():
    u = aprbs(np.random.default_rng(1), 500, 0.0, 1.0, 3, 6, levels=3)
    assert set(np.unique(u)) <= {0.0, 0.5, 1.0}
    values = u[np.r_[0, np.flatnonzero(np.diff(u)) + 1]]
    assert np.all(np.diff(values) != 0)


def test_multisine_spectrum_is_flat_on_its_band():
    n, dt = 1024, 0.01
    u = multisine(np.random.default_rng(2), n, dt, f_max=10.0, amplitude=2.0)
    assert np.sqrt(np.mean(u**2)) == pytest.approx(2.0)
    spectrum = np.abs(np.fft.rfft(u))
    band = np.arange(1, int(10.0 * n * dt) + 1)
    np.testing.assert_allclose(spectrum[band], spectrum[band][0], rtol=1e-9)
    assert np.max(spectrum[band[-1] + 1 :]) < 1e-9 * spectrum[1]


def test_chirp_instantaneous_frequency():
    u = chirp(10000, 0.001, 1.0, 5.0)
    crossings = np.flatnonzero(np.diff(np.signbit(u)))
    assert len(crossings) == pytest.approx(2 * 3.0 * 10, abs=2)  # mean 3 Hz over 10 s


def test_seeded_signals_are_reproducible():
    a = random_steps(np.random.default_rng(5), 100, 0, 1, 2, 4)
    b = random_steps(np.random.default_rng(5), 100, 0, 1, 2, 4)
    np.testing.assert_array_equal(a, b)


def test_bad_arguments_are_named():
    rng = np.random.default_rng(0)
    with pytest.raises(ValueError, match="n must be a positive integer"):
        random_steps(rng, 0, 0, 1, 1, 2)
    with pytest.raises(ValueError, match="hold_min <= hold_max"):
        random_steps(rng, 10, 0, 1, 3, 2)
    with pytest.raises(ValueError, match="low <= high"):
        aprbs(rng, 10, 1, 0, 1, 2)
    with pytest.raises(ValueError, match="levels must be >= 2"):
        aprbs(rng, 10, 0, 1, 1, 2, levels=1)
    with pytest.raises(ValueError, match="no DFT line"):
        multisine(rng, 10, 0.1, f_max=0.5)


@pytest.mark.parametrize(
    "excitation, message",
    [
        (np.array(["1", "2"]), "must be real numbers"),  # numpy would parse these
        (np.array([1 + 1j, 2.0]), "must be real numbers"),  # and drop this imaginary part
        (np.zeros(0), "excitation is empty"),
        ([0.5, float("nan")], "must be finite"),
    ],
)
def test_record_refuses_what_a_plant_refuses(excitation, message):
    from honu_gym import record

    with pytest.raises(ValueError, match=message):
        record("honu_gym/TorsionalPendulum-v0", excitation)
