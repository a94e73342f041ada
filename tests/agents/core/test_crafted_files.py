"""Crafted model files of every class: load gives a sound model or the one ValueError.

Hypothesis rewrites one setting of a saved file's metadata (any JSON value) or one of
its arrays (any small shape, dtype and values, NaN and inf included) and writes a
well-formed archive; ``load_model`` must then raise ``ValueError`` naming the path or
return a model whose short free run raises nothing but ``ValueError``.
"""

import os

import numpy as np
import pytest

from agents.core.archive import load_archive, save_archive
from agents.data.saved import load_model
from tests.agents.plants_for_tests import one_model_of_every_class

hypothesis = pytest.importorskip("hypothesis")
st = hypothesis.strategies


@pytest.fixture(scope="module")
def saved(tmp_path_factory):
    directory = tmp_path_factory.mktemp("crafted")
    models = one_model_of_every_class()
    out = {}
    for key, (model, u, y) in models.items():
        path = model.save(directory / f"{key}.honu")
        out[key] = load_archive(path), u[:40], y[:6]
    return directory, out


# CI runs a fixed draw (derandomized); HONU_FUZZ_RANDOM=1 and HONU_FUZZ_EXAMPLES=400 hunt
EXAMPLES = int(os.environ.get("HONU_FUZZ_EXAMPLES", 60))
RANDOM = bool(os.environ.get("HONU_FUZZ_RANDOM"))
JSON = st.recursive(
    st.none()
    | st.booleans()
    | st.integers(-(10**12), 10**12)
    | st.floats(allow_nan=True, allow_infinity=True)
    | st.text(max_size=5),
    lambda inner: st.lists(inner, max_size=3),
    max_leaves=4,
)
ARRAYS = st.tuples(
    st.lists(st.integers(0, 4), max_size=3),
    st.sampled_from(["float64", "int64", "complex128", "bool"]),
    st.sampled_from([0.0, 1.0, -1.0, 1e300, np.nan, np.inf]),
)


def _check(directory, meta, arrays, u, y_head):
    path = directory / "crafted.honu"
    meta = {k: v for k, v in meta.items() if k not in ("format", "format_version")}
    save_archive(path, meta, arrays)
    try:
        model = load_model(path)
    except ValueError as exc:
        assert str(path) in str(exc)
        return
    try:
        with np.errstate(all="ignore"):
            model.simulate(u, y_head)
    except ValueError:
        pass


@pytest.mark.parametrize("kind", ["cnu", "mechanism", "consistent", "tanks"])
def test_a_crafted_setting_or_array_never_escapes_as_another_error(saved, kind):
    directory, files = saved
    (meta, arrays), u, y_head = files[kind]
    settings = sorted(k for k in meta if k not in ("class", "format", "format_version"))
    names = sorted(arrays)

    @hypothesis.settings(max_examples=EXAMPLES, deadline=None, derandomize=not RANDOM)
    @hypothesis.given(
        st.sampled_from(settings), JSON, st.sampled_from(names), ARRAYS, st.booleans()
    )
    def check(key, value, name, spec, on_meta):
        if on_meta:
            _check(directory, {**meta, key: value}, arrays, u, y_head)
        else:
            shape, dtype, fill = spec
            with np.errstate(all="ignore"):
                array = np.full(shape, fill).astype(dtype)
            _check(directory, meta, {**arrays, name: array}, u, y_head)

    check()


def test_a_real_units_complex_scaling_is_a_damaged_file(tmp_path):
    # it loaded, and the real unit's free run came out complex
    from agents import HONU

    rng = np.random.default_rng(0)
    u = rng.normal(size=(300, 1))
    y = 0.1 * np.cumsum(u)[:, None]
    unit = HONU(2, 2, 2, normalize=True)
    unit.fit(u, y)
    meta, arrays = load_archive(unit.save(tmp_path / "unit.honu"))
    meta = {k: v for k, v in meta.items() if k not in ("format", "format_version")}
    arrays["scaling_u_std"] = arrays["scaling_u_std"] + 1j
    save_archive(tmp_path / "complex.honu", meta, arrays)
    with pytest.raises(ValueError, match="scaling u_std must be real numbers"):
        load_model(tmp_path / "complex.honu")
    assert np.isrealobj(load_model(tmp_path / "unit.honu").simulate(u[:50], y[:2]))


SIZES = (
    "n_joints",
    "n_inputs",
    "mass_degree",
    "mass_joints",
    "gravity_degree",
    "velocity_degree",
    "velocity_trig_degree",
    "substeps",
    "stencil",
    "stencil_order",
)


def test_a_consistent_file_of_any_declared_size_loads_in_bounded_time_and_memory(saved):
    # round 4: a 1.4 kB file declaring 12 joints hung load_model, 100 joints raised
    # MemoryError. Any size a file declares: a model or the ValueError, within 30 s and 256 MB
    import signal
    import tracemalloc

    directory, files = saved
    (meta, arrays), u, y_head = files["consistent"]

    def ring(signum, frame):
        raise TimeoutError("load_model ran over 30 s")

    @hypothesis.settings(max_examples=EXAMPLES, deadline=None, derandomize=not RANDOM)
    @hypothesis.given(
        st.dictionaries(st.sampled_from(SIZES), st.integers(0, 10**6) | st.none(), max_size=3)
    )
    def check(sizes):
        previous = signal.signal(signal.SIGALRM, ring)
        signal.alarm(30)
        tracemalloc.start()
        try:
            _check(directory, {**meta, **sizes}, arrays, u, y_head)
            peak = tracemalloc.get_traced_memory()[1]
        finally:
            tracemalloc.stop()
            signal.alarm(0)
            signal.signal(signal.SIGALRM, previous)
        assert peak < 256 * 2**20, f"{sizes}: {peak / 2**20:.0f} MB"

    check()
