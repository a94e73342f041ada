"""The online learners' real single-stream updates, compiled (no BLAS, no threads).

Specializations of the rules in :mod:`agents.learners.online` (the tests hold each against
the rule's stacked numpy form). Compiled loops run on the calling thread, so no update
needs a BLAS thread guard, and one call replaces the 4-8 small array operations whose
dispatch dominated an update of a few hundred weights.

**GD and NGD** (:func:`descent_step`): the new weights, the a-posteriori error and the
weights' sum in one pass.

**RLS**: ``R = scale S`` with S kept symmetric in *both* triangles, so ``S c`` is a row-contiguous
matrix-vector product and the downdate a row-contiguous rank-one update. Compiled loops
run on the calling thread: an RLS update needs no BLAS thread guard (two BLAS threads on
a few hundred weights wait on each other on shared cores, and pinning them cost about
11 us an update). The downdate multiplies ``(r_i r_j) a`` in that order, so S stays
exactly symmetric (IEEE products commute).
"""

from __future__ import annotations

import numpy as np

from agents.core.jit import njit


@njit(fastmath={"contract", "reassoc"})  # reassociation vectorizes the row sums
def rls_gain(S: np.ndarray, c: np.ndarray, rc: np.ndarray) -> float:  # noqa: N803
    """``rc = S c`` (in place) and return ``c^T S c``."""
    n = c.size
    total = 0.0
    for i in range(n):
        acc = 0.0
        for j in range(n):
            acc += S[i, j] * c[j]
        rc[i] = acc
        total += acc * c[i]
    return total


@njit
def rls_downdate(S: np.ndarray, rc: np.ndarray, a: float) -> float:  # noqa: N803
    """``S -= a (S c)(S c)^T`` (in place, exactly symmetric); return ``trace(S)``."""
    n = rc.size
    trace = 0.0
    for i in range(n):
        ri = rc[i]
        for j in range(n):
            S[i, j] -= (ri * rc[j]) * a
        trace += S[i, i]
    return trace


@njit(fastmath={"contract", "reassoc"})
def descent_step(W: np.ndarray, c: np.ndarray, e: float, mu: float, normalized: bool):  # noqa: N803
    """GD (``g = mu e``) or NGD (``g = mu e / (1 + ||c||^2)``) on one real output.

    Returns ``(W + g c, e - g ||c||^2, sum(W + g c))``: the new weights (a new array),
    the a-posteriori error and the sum the guard tests.
    """
    n = c.size
    norm2 = 0.0
    for j in range(n):
        norm2 += c[j] * c[j]
    g = mu * e / (1.0 + norm2) if normalized else mu * e
    out = np.empty_like(W)
    total = 0.0
    for j in range(n):
        v = W[0, j] + g * c[j]
        out[0, j] = v
        total += v
    return out, e - g * norm2, total
