"""Crafted inputs to every model class's protocol calls: a result or the one ValueError.

Hypothesis draws the inputs of ``simulate``, ``predict``, ``start``, ``step`` and
``observe`` (any small shape; float, integer, complex, boolean or string values; NaN,
inf, huge and empty arrays). Each call must return or raise ``ValueError``: never another
exception. A refused ``step`` or ``observe`` keeps the state: the next good step predicts
what it would have predicted without the refused call.
"""

import os

import numpy as np
import pytest

from tests.agents.plants_for_tests import one_model_of_every_class

hypothesis = pytest.importorskip("hypothesis")
st = hypothesis.strategies

# CI runs a fixed draw (derandomized); HONU_FUZZ_RANDOM=1 and HONU_FUZZ_EXAMPLES=400 hunt
EXAMPLES = int(os.environ.get("HONU_FUZZ_EXAMPLES", 40))
RANDOM = bool(os.environ.get("HONU_FUZZ_RANDOM"))
ARRAYS = st.tuples(
    st.lists(st.integers(0, 5), max_size=3),
    st.sampled_from(["float64", "int64", "complex128", "bool", "str"]),
    st.sampled_from([0.0, 0.5, -1.0, 1e300, np.nan, np.inf, -np.inf]),
)


def crafted(spec) -> np.ndarray:
    shape, dtype, fill = spec
    with np.errstate(all="ignore"):
        return np.full(shape, fill).astype(dtype)


@pytest.fixture(scope="module")
def models():
    return one_model_of_every_class()


def _calls(model, u, y, call, first, second):
    """One protocol call with crafted arguments (``first``, ``second``)."""
    head = y[: max(model.max_lag, 2)]
    if call == "simulate":
        return model.simulate(first, second)
    if call == "simulate_u":  # a crafted input from a good head
        return model.simulate(first, head)
    if call == "predict":
        return model.predict(first, second)
    if call == "start":
        return model.start(first, second)
    state = model.start(head, u[: head.shape[0] - 1])
    if call == "step":
        return model.step(state, first)
    return model.observe(state, first)


@pytest.mark.parametrize("kind", ["cnu", "mechanism", "consistent", "tanks"])
def test_crafted_call_inputs_give_a_result_or_a_value_error(models, kind):
    model, u, y = models[kind]

    @hypothesis.settings(max_examples=EXAMPLES, deadline=None, derandomize=not RANDOM)
    @hypothesis.given(
        st.sampled_from(["simulate", "simulate_u", "predict", "start", "step", "observe"]),
        ARRAYS,
        ARRAYS,
    )
    def check(call, first, second):
        try:
            with np.errstate(all="ignore"):
                _calls(model, u, y, call, crafted(first), crafted(second))
        except ValueError:
            pass

    check()


@pytest.mark.parametrize("kind", ["cnu", "mechanism", "consistent", "tanks"])
@pytest.mark.parametrize("bad", [[np.nan], [np.inf], ["a"], [1.0, 2.0], [1 + 2j]])
def test_a_refused_step_keeps_the_state(models, kind, bad):
    model, u, y = models[kind]
    head = y[: max(model.max_lag, 2)]
    h = head.shape[0]
    clean = model.start(head, u[: h - 1])
    probed = model.start(head, u[: h - 1])
    with pytest.raises(ValueError):
        model.step(probed, np.array(bad))
    np.testing.assert_array_equal(model.step(probed, u[h - 1]), model.step(clean, u[h - 1]))
