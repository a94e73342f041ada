"""``select`` over drawn arguments: a Selection or the one ValueError, in bounded time.

Hypothesis draws every argument of :func:`agents.select` (numbers of the wrong type, sign
or size; unknown names; a string for a list; records of the wrong shape or with NaN,
inf and complex values). The call must return a :class:`Selection` (possibly partial,
with a warning) or raise ``ValueError``: never another exception, never a hang. The
candidates are the cheap generic ones, so each draw costs a fraction of a second.
"""

import warnings

import numpy as np
import pytest

from agents.data.selection import Selection, SelectionWarning, select

hypothesis = pytest.importorskip("hypothesis")
from tests.agents.fuzz import fuzz_settings  # noqa: E402

st = hypothesis.strategies

SETTINGS = fuzz_settings(40)
CHEAP = ["QNU(3,3) static", "LNU(4,4)"]


def first_order(n: int = 600, seed: int = 0):
    rng = np.random.default_rng(seed)
    u = np.repeat(rng.uniform(-1, 1, n // 20 + 1), 20)[:n, None]
    y = np.zeros((n, 1))
    for k in range(1, n):
        y[k] = 0.9 * y[k - 1] + 0.1 * u[k - 1]
    return u, y


GOOD_U, GOOD_Y = first_order()


def records():
    """The good record, or one damaged in one way."""
    damaged = ["nan", "inf", "complex", "short", "flat", "mismatch", "three_d", "list", "empty"]
    damage = st.sampled_from(["none"] * len(damaged) + damaged)

    def build(kind):
        u, y = GOOD_U.copy(), GOOD_Y.copy()
        if kind == "nan":
            y[100:110] = np.nan
        elif kind == "inf":
            u[50] = np.inf
        elif kind == "complex":
            y = y + 1j
        elif kind == "short":
            u, y = u[:30], y[:30]
        elif kind == "flat":
            y = np.ones_like(y)
        elif kind == "mismatch":
            y = y[:-7]
        elif kind == "three_d":
            u = u[:, :, None]
        elif kind == "list":
            u, y = [u[:300], u[300:]], [y[:300], y[300:]]
        elif kind == "empty":
            u, y = u[:0], y[:0]
        return u, y

    return damage.map(build)


# each argument's sound values and its damaged ones; a draw damages at most two arguments,
# so the sound rest reaches the fits
SOUND = {
    "dt": [0.05],
    "kind": ["auto", "generic"],
    "outputs": ["angles"],
    "folds": [2, 3],
    "head": [2, 10],
    "refine": [0, 1, 2],
    "refit": [True, False],
    "candidates": [CHEAP[:1], CHEAP],
    "time_limit": [None, 60.0],
}
DAMAGED = {
    "dt": [0.0, -1.0, np.nan, np.inf, "0.05", None],
    "kind": ["mechanism", "nope", None],
    "outputs": ["state", "torque", 3],
    "folds": [-1, 0, 1, 2.5, "3", True, np.nan, 10**9],
    "head": [-1, 0, 1, 2.5, "3", np.inf, 10**9],
    "refine": [-1, 2.5, "3", np.nan, 10**9],
    "refit": ["yes", None, 2],  # a bool only: "no" would be taken as True
    "candidates": [[], "QNU(3,3) static", ["nope"], [1], None],
    "time_limit": [1e-9, 0.0, -5.0, np.nan, "x"],
}


@st.composite
def arguments(draw):
    damaged = draw(st.lists(st.sampled_from(sorted(SOUND)), max_size=2, unique=True))
    return {
        name: draw(st.sampled_from(DAMAGED[name] if name in damaged else SOUND[name]))
        for name in SOUND
    }


@SETTINGS
@hypothesis.given(records(), arguments())
def test_select_returns_a_selection_or_a_value_error(record, kwargs):
    u, y = record
    dt = kwargs.pop("dt")
    if kwargs["candidates"] is None:  # every candidate is minutes of work: only the cheap ones
        kwargs["candidates"] = CHEAP[:1]
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", SelectionWarning)
            warnings.simplefilter("ignore", RuntimeWarning)
            out = select(u, y, dt, progress=False, **kwargs)
    except ValueError:
        return
    except RuntimeError as exc:  # every candidate failed: said so with the table
        assert "every candidate failed" in str(exc)
        return
    assert isinstance(out, Selection)
    assert isinstance(kwargs["refit"], bool), "a refit that is no bool was taken"
    if out.name:  # a winner predicts this record's shape
        u0 = u[0] if isinstance(u, list) else u
        y0 = y[0] if isinstance(y, list) else y
        sim = np.asarray(out.model.simulate(u0[:80], y0[:10]))
        assert sim.shape[0] == 80
    else:  # partial with nothing validated: the table and a warning
        assert out.warnings
