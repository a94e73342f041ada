"""The consistent structure's constraints: ``P`` positive definite and ``k, d, f >= 0``.

The fit solves the weak form's homogeneous equations with one input gain fixed (the
largest, at +-1: the model's torque unit, :func:`fixed_gain`) by bounded least squares on
the identifiable part of ``vech(P)`` (:func:`solve`), then projects the inertia onto the
positive definite matrices with the same mass matrix where there are any
(:func:`project`), so every fitted model is consistent. The refinement moves the
identifiable parameters (:func:`reduce`, :func:`full`) and accepts a trial only where a
positive definite certificate exists (:func:`certified`).
"""

from __future__ import annotations

import numpy as np
from scipy.optimize import lsq_linear

GAP = 1e-3  # the largest change of the mass matrix a certificate may make (relative)

EIGEN_FLOOR = 1e-6  # P's smallest eigenvalue, relative to its largest


def _floored(p: np.ndarray, floor: float = 0.0) -> np.ndarray:
    """``p`` with its eigenvalues floored at ``EIGEN_FLOOR`` times the largest (or ``floor``)."""
    values, vectors = np.linalg.eigh(p)
    top = max(float(values[-1]), 1e-300)
    return (vectors * np.maximum(values, max(EIGEN_FLOOR * top, floor))) @ vectors.T


def mass_floor(terms, theta: np.ndarray) -> float:
    """The smallest inertia eigenvalue the sampling period carries: ``c (dt / pi)^2``.

    ``c`` bounds the stiffness of the potential (``sum_k |k|^2 (|a_k| + |b_k|)`` over its
    waves, plus the largest spring): with inertias above this floor every mode of the
    unforced model is slower than the Nyquist rate, which a record sampled at ``dt`` can
    neither show nor identify (a fit on a 7-joint robot at 10 Hz put three inertias at
    1e-6 of the largest: modes of 1e3 rad/s). Zero where the terms know no ``dt``.
    """
    dt = getattr(terms, "dt", None)
    if not dt:
        return 0.0
    a = np.abs(theta[terms.slices["potential"]])
    curvature = float(np.sum((a[0::2] + a[1::2]) * np.sum(terms.waves**2, axis=1)))
    if terms.size("spring"):
        curvature += float(np.max(theta[terms.slices["spring"]]))
    return curvature * (dt / np.pi) ** 2


def project(terms, theta: np.ndarray, sweeps: int = 200) -> np.ndarray:
    """Consistent parameters of the same mass matrix where there are: ``P > 0``, ``k, d, f >= 0``.

    Many P give one mass matrix (:meth:`.consistent.ConsistentTerms.inertia_bases`): alternating
    projections between the positive semidefinite matrices and the P of theta's mass
    matrix (its null-space moves) look for a positive one among them; where the mass
    matrix itself is not positive at some angle, they end near it. The eigenvalues are
    then floored.
    """
    out = theta.copy()
    nonneg = terms.nonnegative()
    out[nonneg] = np.maximum(out[nonneg], 0.0)
    block = terms.slices["inertia"]
    floor = mass_floor(terms, out)
    if terms.k == 1 and theta[block.start] > floor:  # one constant inertia: consistent
        return out
    p = terms.inertia(theta)
    values = np.linalg.eigvalsh(p)
    if values[0] >= max(EIGEN_FLOOR * max(float(values[-1]), 1e-300), floor):
        return out  # consistent already (the online learners' usual step)
    _, null = terms.inertia_bases()
    target = theta[block]
    if values[0] < 0 and null.shape[1]:
        v = target.copy()
        for _ in range(sweeps):
            values, vectors = np.linalg.eigh(terms.inertia(_with(terms, out, v)))
            if values[0] >= 0:
                break
            psd = terms.vech((vectors * np.maximum(values, 0.0)) @ vectors.T)
            v = target + null @ (null.T @ (psd - target))  # back onto the same mass matrix
        p = terms.inertia(_with(terms, out, v))
    out[block] = terms.vech(_floored(p, floor))
    return out


def _with(terms, theta: np.ndarray, inertia: np.ndarray) -> np.ndarray:
    out = theta.copy()
    out[terms.slices["inertia"]] = inertia
    return out


def mass_gap(terms, a: np.ndarray, b: np.ndarray) -> float:
    """How far apart two parameter vectors' mass matrices are (relative, identifiable part)."""
    basis, _ = terms.inertia_bases()
    block = terms.slices["inertia"]
    za, zb = basis.T @ a[block], basis.T @ b[block]
    return float(np.linalg.norm(za - zb) / max(float(np.linalg.norm(zb)), 1e-300))


def reduce(terms, theta: np.ndarray) -> np.ndarray:
    """Theta on :func:`identifiable`'s columns (the inverse of :func:`full`)."""
    basis, _ = terms.inertia_bases()
    block = terms.slices["inertia"]
    return np.concatenate([theta[: block.start], basis.T @ theta[block], theta[block.stop :]])


def reduced_index(terms, index: int) -> int:
    """Where a full-layout index lands in the reduced layout (not inside the inertia block)."""
    block = terms.slices["inertia"]
    shift = terms.size("inertia") - terms.inertia_bases()[0].shape[1]
    return index - shift if index >= block.stop else index


def is_consistent(terms, theta: np.ndarray) -> bool:
    """Whether ``P`` is positive definite and ``k, d, f >= 0``."""
    values = np.linalg.eigvalsh(terms.inertia(theta))
    return bool(values[0] > 0 and np.all(theta[terms.nonnegative()] >= 0))


def solve(
    terms,
    rows: np.ndarray,
    fixed: int,
    sign: float = 1.0,
    sparsity: float = 0.0,
) -> tuple[np.ndarray, float]:
    """``theta`` minimizing ``|rows theta|`` with ``theta[fixed] = sign`` and ``k, d, f >= 0``.

    The inertia columns are taken on vech(P)'s identifiable basis (:func:`identifiable`),
    the columns scaled to unit RMS (bounded least squares, scipy's ``lsq_linear``); with
    ``sparsity > 0`` the terms whose contribution ``|theta_j| rms(column_j)`` falls below
    ``sparsity`` times the fixed column's are dropped and the rest solved again, until
    the support settles (sequential thresholding; inertia terms are never dropped).
    Returns theta (vech(P) of least norm for that mass matrix) and the residual's RMS
    relative to the fixed column's.
    """
    reduced = identifiable(terms, rows)
    block = terms.slices["inertia"]
    shift = terms.size("inertia") - terms.inertia_bases()[0].shape[1]

    def at(index: int) -> int:
        return reduced_index(terms, index)

    p = reduced.shape[1]
    col = at(fixed)
    target = -sign * reduced[:, col]
    free = np.ones(p, dtype=bool)
    free[col] = False
    scale = np.sqrt(np.mean(reduced**2, axis=0))
    free &= scale > 0
    ref = max(float(np.sqrt(np.mean(target**2))), 1e-300)
    nonneg = np.zeros(p, dtype=bool)
    nonneg[[at(i) for i in np.flatnonzero(terms.nonnegative())]] = True
    keep_always = np.zeros(p, dtype=bool)
    keep_always[block.start : block.stop - shift] = True
    theta = np.zeros(p)
    for _ in range(p):
        cols = np.flatnonzero(free)
        a = reduced[:, cols] / scale[cols]
        lower = np.where(nonneg[cols], 0.0, -np.inf)
        if np.isfinite(lower).any():
            z = lsq_linear(a, target, bounds=(lower, np.inf), method="bvls").x
        else:
            z = np.linalg.lstsq(a, target, rcond=None)[0]
        theta = np.zeros(p)
        theta[cols] = z / scale[cols]
        theta[col] = sign
        if sparsity <= 0:
            break
        small = free & ~keep_always & (np.abs(theta) * scale < sparsity * ref)
        if not small.any():
            break
        free &= ~small
    resid = reduced @ theta
    return full(terms, theta), float(np.sqrt(np.mean(resid**2)) / ref)


def identifiable(terms, rows: np.ndarray) -> np.ndarray:
    """``rows`` with the inertia columns on vech(P)'s identifiable basis (no null space)."""
    basis, _ = terms.inertia_bases()
    block = terms.slices["inertia"]
    return np.hstack([rows[:, : block.start], rows[:, block] @ basis, rows[:, block.stop :]])


def full(terms, reduced: np.ndarray) -> np.ndarray:
    """Theta from parameters on :func:`identifiable`'s columns (vech(P) of least norm)."""
    basis, _ = terms.inertia_bases()
    block = terms.slices["inertia"]
    r = basis.shape[1]
    return np.concatenate(
        [
            reduced[: block.start],
            basis @ reduced[block.start : block.start + r],
            reduced[block.start + r :],
        ]
    )


def fixed_gain(terms, rows: np.ndarray) -> tuple[int, float]:
    """The gain entry to fix and its sign, from the homogeneous least squares.

    ``min |rows theta|`` over theta with unit gain norm ``|B| = 1``: the other
    parameters are eliminated by least squares, ``theta_rest = -Y_r^+ Y_B b``, which
    leaves ``|(I - Y_r Y_r^+) Y_B b|``, least at the smallest right singular vector of
    ``(I - Y_r Y_r^+) Y_B``. Its largest entry is fixed (a joint the input does not
    drive gets a gain near 0, never the scale), with the sign that makes M positive.
    """
    reduced = identifiable(terms, rows)
    start = reduced_index(terms, terms.slices["gain"].start)
    n_gain = terms.size("gain")
    gains = np.arange(start, start + n_gain)
    rest = np.setdiff1d(np.arange(reduced.shape[1]), gains)
    y_r, y_b = reduced[:, rest], reduced[:, gains]
    scale = np.sqrt(np.mean(y_r**2, axis=0))
    y_r = y_r[:, scale > 0] / scale[scale > 0]
    basis, sv, _ = np.linalg.svd(y_r, full_matrices=False)
    basis = basis[:, sv > 1e-12 * sv[0]]
    outside = y_b - basis @ (basis.T @ y_b)
    b = np.linalg.svd(outside, full_matrices=False)[2][-1]
    c = int(np.argmax(np.abs(b)))
    fixed = terms.slices["gain"].start + c
    theta = np.zeros(reduced.shape[1])
    theta[gains] = b / b[c]
    z = np.linalg.lstsq(reduced[:, rest], -reduced[:, gains] @ theta[gains], rcond=None)[0]
    theta[rest] = z
    sign = 1.0 if mass_trace(terms, full(terms, theta)) >= 0 else -1.0
    return fixed, sign


def mass_trace(terms, theta: np.ndarray) -> float:
    """The mean trace of ``M(q)`` over a few angles (positive for a positive mass matrix)."""
    q = np.random.default_rng(0).uniform(-np.pi, np.pi, size=(16, terms.n))
    return float(np.mean(np.trace(terms.mass(theta, q), axis1=1, axis2=2)))


def certified(terms, theta: np.ndarray) -> bool:
    """Whether a positive definite P gives theta's mass matrix (within :data:`GAP`)."""
    return mass_gap(terms, project(terms, theta), theta) < GAP
