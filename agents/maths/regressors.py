"""Regressor vectors of lagged outputs and inputs (thesis eq 13-15), and signal checks.

``x_k = [1, y_k^T, ..., y_{k-ny+1}^T, u_k^T, ..., u_{k-nu+1}^T]`` predicts ``y_{k+1}``.
In SysIdentPy's naming, which shifts the time index by one, the target is ``y(k)`` and
the entries are ``y(k-1) ... y(k-ny)``, ``u1(k-1) ... u1(k-nu)``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Sequence

import numpy as np

from agents.core.checks import check_int


def is_recording_list(u: Any) -> bool:
    """Whether ``u`` is a list of recordings (a list of numpy arrays) rather than one signal.

    A nested Python list (``[[1.0, 2.0], ...]``) is one recording, as numpy reads it.
    """
    return (
        isinstance(u, (list, tuple))
        and len(u) > 0
        and isinstance(u[0], np.ndarray)
        and u[0].ndim >= 1
    )


def as_2d(name: str, a: Any, dtype: type) -> np.ndarray:
    """``a`` as a finite (N, channels) array of ``dtype``; a 1-D signal becomes one column.

    Strings, objects and (for a real ``dtype``) complex values are refused with a
    ValueError, as the plants and every model's ``simulate`` refuse them.
    """
    try:
        kind = np.asarray(a).dtype.kind
    except (TypeError, ValueError) as exc:  # ragged
        raise ValueError(f"{name} must be a numeric array, got {type(a).__name__}") from exc
    if kind not in "biufc":  # strings and objects are not data, even when they parse
        raise ValueError(f"{name} must be a numeric array, got {np.asarray(a).dtype} entries")
    if kind == "c" and not np.issubdtype(dtype, np.complexfloating):
        raise ValueError(f"{name} is complex: complex data belongs to CVHONU or ECVHONU")
    arr = np.asarray(a, dtype=dtype)
    if arr.ndim == 1:
        arr = arr[:, None]
    if arr.ndim != 2:
        raise ValueError(f"{name} must have shape (N,) or (N, channels), got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be finite; it holds NaN or inf")
    return arr


def step_sample(name: str, value: Any, size: int, dtype: type) -> np.ndarray:
    """One sample of a step call as ``size`` numbers of ``dtype`` (a ValueError names why).

    Strings and objects are refused, complex values unless ``dtype`` is complex, and a
    sample of another size; finiteness is the caller's (a step refuses it, an
    observation skips it).
    """
    a = np.asarray(value)
    kinds = "biufc" if np.issubdtype(dtype, np.complexfloating) else "biuf"
    if a.dtype.kind not in kinds:
        what = "complex" if a.dtype.kind == "c" else a.dtype.name
        raise ValueError(f"{name} must hold {size} number(s) of the unit's kind, got {what}")
    if a.size != size:
        raise ValueError(f"{name} must hold {size} number(s), got shape {a.shape}")
    return a.astype(dtype).reshape(size)


def as_head(
    y_head: Any, u_head: Any, n_in: int, n_out: int, dtype: type = np.float64
) -> tuple[np.ndarray, np.ndarray]:
    """A step API head: ``y_head`` (h, n_out) and the h - 1 inputs during it (None: zeros)."""
    y2 = as_2d("y_head", y_head, dtype)
    h = y2.shape[0]
    if h == 0:
        raise ValueError("y_head is empty: a state starts from at least one measured output")
    u2 = np.zeros((h - 1, n_in), dtype) if u_head is None else as_2d("u_head", u_head, dtype)
    if y2.shape[1] != n_out or u2.shape[0] < h - 1 or u2.shape[1] != n_in:
        raise ValueError(
            f"a head of {h} samples of {n_out} output(s) needs {h - 1} inputs of {n_in} "
            f"channel(s), got y_head {y2.shape} and u_head {u2.shape}"
        )
    return y2, u2[: h - 1]


def as_recordings(u: Any, y: Any, dtype: type = np.float64) -> list[tuple[np.ndarray, np.ndarray]]:
    """Validate one recording or a list of recordings into (u (N, m), y (N, p)) pairs.

    A list of arrays means separate recordings; regressors never span their boundaries.
    """
    many = is_recording_list(u)
    if many != is_recording_list(y):
        lists, one = ("u", "y") if many else ("y", "u")
        raise ValueError(
            f"{lists} is a list of recordings (arrays) but {one} is one signal: pass both "
            "as lists of arrays, one per recording, or both as single arrays"
        )
    us = list(u) if many else [u]
    ys = list(y) if many else [y]
    if len(us) != len(ys):
        raise ValueError(f"got {len(us)} input recordings but {len(ys)} output recordings")
    if not us:
        raise ValueError("no recording given")
    out = []
    for i, (ui, yi) in enumerate(zip(us, ys, strict=True)):
        ua = as_2d(f"u[{i}]" if many else "u", ui, dtype)
        ya = as_2d(f"y[{i}]" if many else "y", yi, dtype)
        if ua.shape[0] != ya.shape[0]:
            raise ValueError(f"recording {i}: u has {ua.shape[0]} samples but y has {ya.shape[0]}")
        if out and (ua.shape[1] != out[0][0].shape[1] or ya.shape[1] != out[0][1].shape[1]):
            raise ValueError(f"recording {i} has other channel counts than recording 0")
        out.append((ua, ya))
    return out


@dataclass(frozen=True)
class Lags:
    """Layout of the regressor: ``ny`` output lags of ``n_out`` outputs, ``nu`` of ``n_in``."""

    ny: int
    nu: int
    n_out: int = 1
    n_in: int = 1

    def __post_init__(self) -> None:
        for name in ("ny", "nu"):
            check_int(name, getattr(self, name), 0)
        for name in ("n_out", "n_in"):
            check_int(name, getattr(self, name), 1)
        if self.ny + self.nu == 0:
            raise ValueError("ny + nu must be >= 1: the unit needs at least one regressor")
        # fixed slices, read in every step of a free run
        object.__setattr__(self, "_y_slice", slice(1, 1 + self.ny * self.n_out))
        object.__setattr__(self, "_n", 1 + self.ny * self.n_out + self.nu * self.n_in)

    @property
    def max_lag(self) -> int:
        """Samples needed before the first prediction: ``max(ny, nu, 1)``."""
        return max(self.ny, self.nu, 1)

    @property
    def n(self) -> int:
        """Length of x, the constant included."""
        return self._n

    @property
    def y_slice(self) -> slice:
        """Where the output lags sit in x."""
        return self._y_slice

    def names(self) -> list[str]:
        """Regressor names, SysIdentPy style: ``["1", "y(k-1)", ..., "u1(k-1)", ...]``."""
        ys = ["y"] if self.n_out == 1 else [f"y{o + 1}" for o in range(self.n_out)]
        us = [f"u{i + 1}" for i in range(self.n_in)]
        out = ["1"]
        out += [f"{name}(k-{j + 1})" for j in range(self.ny) for name in ys]
        out += [f"{name}(k-{j + 1})" for j in range(self.nu) for name in us]
        return out

    def fill(self, x: np.ndarray, y_recent: np.ndarray, u_recent: np.ndarray) -> np.ndarray:
        """Write ``x_k = [1, y_k, .., y_{k-ny+1}, u_k, .., u_{k-nu+1}]`` into ``x``: one builder.

        ``y_recent`` (..., >= ny, n_out) and ``u_recent`` (..., >= nu, n_in) hold the newest
        sample first; ``x`` (..., n) may carry leading batch axes. Lag-major, as
        :meth:`names`. Returns ``x``.
        """
        lead = x.shape[:-1]
        x[..., 0] = 1.0
        if self.ny:
            x[..., self._y_slice] = y_recent[..., : self.ny, :].reshape(*lead, -1)
        if self.nu:
            x[..., self._y_slice.stop :] = u_recent[..., : self.nu, :].reshape(*lead, -1)
        return x

    def matrix(self, u: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Regressors of one recording and their targets.

        Parameters
        ----------
        u : ndarray, shape (N, n_in)
        y : ndarray, shape (N, n_out)

        Returns
        -------
        X : ndarray, shape (N - max_lag, n)
            Row i is ``x_k`` for ``k = max_lag - 1 + i``.
        Y : ndarray, shape (N - max_lag, n_out)
            ``y_{k+1}``.
        """
        m, n_rows = self.max_lag, y.shape[0] - self.max_lag
        if n_rows < 1:
            raise ValueError(f"a recording needs more than {m} samples, got {y.shape[0]}")
        k = np.arange(m - 1, m - 1 + n_rows)
        y_recent = y[k[:, None] - np.arange(self.ny)] if self.ny else None
        u_recent = u[k[:, None] - np.arange(self.nu)] if self.nu else None
        x = np.empty((n_rows, self.n), dtype=np.result_type(u, y))
        return self.fill(x, y_recent, u_recent), y[m:]

    def stacked(self, recordings: Sequence[tuple[np.ndarray, np.ndarray]]):
        """:meth:`matrix` of every recording, stacked (no row spans two recordings)."""
        parts = [self.matrix(u, y) for u, y in recordings]
        return np.vstack([p[0] for p in parts]), np.vstack([p[1] for p in parts])


class StepState:
    """History of one free run, newest first: ``y_buf[0] = y_k``, ``u_buf[0] = u_k``.

    The buffers are views into the regressor ``x`` (:meth:`Lags.fill`'s layout), so a
    push updates ``x`` in place and a step reads it with no copy (a buffer of an absent
    lag, ny or nu = 0, is a row of its own).
    """

    __slots__ = ("x", "y_buf", "u_buf", "n_y", "n_u", "pending", "provisional")

    def __init__(self, lags: Lags, dtype: type) -> None:
        self.x = np.zeros(lags.n, dtype=dtype)
        self.x[0] = 1.0
        y_end = lags.y_slice.stop
        if lags.ny:
            self.y_buf = self.x[1:y_end].reshape(lags.ny, lags.n_out)
        else:
            self.y_buf = np.zeros((1, lags.n_out), dtype=dtype)
        if lags.nu:
            self.u_buf = self.x[y_end:].reshape(lags.nu, lags.n_in)
        else:
            self.u_buf = np.zeros((1, lags.n_in), dtype=dtype)
        self.n_y = self.n_u = 0
        self.pending: tuple | None = None  # the last step's regressor, weights, output, dy/dW
        self.provisional = False  # whether y_buf[0] is a prediction awaiting its measurement

    def push_y(self, y: np.ndarray) -> None:
        """``y`` becomes the newest output."""
        self.y_buf[1:] = self.y_buf[:-1]
        self.y_buf[0] = y
        self.n_y += 1

    def push_u(self, u: np.ndarray) -> None:
        """``u`` becomes the newest input."""
        self.u_buf[1:] = self.u_buf[:-1]
        self.u_buf[0] = u
        self.n_u += 1
