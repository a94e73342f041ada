"""A subspace (N4SID-style) identification of linear state-space models: the peer of a robot.

The identification community's linear baseline for multi-joint robots is a subspace
model (N4SID, MOESP). None of the peer libraries here has one, so this is the textbook
method (Van Overschee and De Moor 1996; Verhaegen's MOESP), in numpy:

- block Hankel matrices of ``i`` past and future inputs and outputs, ``U_p, U_f, Y_p, Y_f``;
- the oblique projection of ``Y_f`` along ``U_f`` onto ``W_p = [U_p; Y_p]``: the part of
  the future outputs the past explains, ``O = Gamma X``;
- its SVD gives the extended observability matrix ``Gamma`` (first ``order`` singular
  directions) and the state sequence ``X = Gamma^+ O``;
- ``[x_(k+1); y_k] = [[A, B], [C, D]] [x_k; u_k]`` by least squares.

``simulate`` runs ``x+ = A x + B u``, ``y = C x + D u`` from the state that fits a head of
measured outputs (least squares).
"""

from __future__ import annotations

import numpy as np


def n4sid(u: np.ndarray, y: np.ndarray, order: int, block_rows: int = 20):
    """``(A, B, C, D)``: a model of ``order`` states from ``u`` (N, m) and ``y`` (N, p)."""
    u, y = np.asarray(u, float).reshape(len(u), -1), np.asarray(y, float).reshape(len(y), -1)
    i = block_rows
    j = u.shape[0] - 2 * i + 1
    if j < 2 * (order + u.shape[1]):
        raise ValueError(f"{u.shape[0]} samples are too few for {i} block rows and order {order}")

    def hankel(x: np.ndarray, start: int) -> np.ndarray:
        return np.vstack([x[start + r : start + r + j].T for r in range(i)])

    u_p, u_f, y_p, y_f = hankel(u, 0), hankel(u, i), hankel(y, 0), hankel(y, i)
    w_p = np.vstack([u_p, y_p])
    # oblique projection: Y_f = L_u U_f + L_w W_p + residual, keep L_w W_p
    coeffs = y_f @ np.linalg.pinv(np.vstack([u_f, w_p]))
    projected = coeffs[:, u_f.shape[0] :] @ w_p
    left, sv, _ = np.linalg.svd(projected, full_matrices=False)
    gamma = left[:, :order] * np.sqrt(sv[:order])
    states = np.linalg.pinv(gamma) @ projected  # (order, j)
    now, ahead = states[:, :-1], states[:, 1:]
    u_k, y_k = u[i : i + j - 1].T, y[i : i + j - 1].T
    theta = np.vstack([ahead, y_k]) @ np.linalg.pinv(np.vstack([now, u_k]))
    return (
        theta[:order, :order],
        theta[:order, order:],
        theta[order:, :order],
        theta[order:, order:],
    )


def simulate(model, u: np.ndarray, y_head: np.ndarray) -> np.ndarray:
    """The free run over ``u`` from the initial state fitted to ``y_head`` (h, p)."""
    a, b, c, d = model
    u = np.asarray(u, float).reshape(len(u), -1)
    y_head = np.asarray(y_head, float).reshape(len(y_head), -1)
    n = a.shape[0]
    rows, rhs = [], []
    forced, power = np.zeros(n), np.eye(n)
    for k in range(y_head.shape[0]):  # y_k = C A^k x0 + (the input's response)
        rows.append(c @ power)
        rhs.append(y_head[k] - c @ forced - d @ u[k])
        forced, power = a @ forced + b @ u[k], a @ power
    x = np.linalg.lstsq(np.vstack(rows), np.concatenate(rhs), rcond=None)[0]
    out = np.empty((u.shape[0], c.shape[0]))
    for k in range(u.shape[0]):
        out[k] = c @ x + d @ u[k]
        x = a @ x + b @ u[k]
    return out


def is_stable(model) -> bool:
    """Whether every eigenvalue of A lies inside the unit circle."""
    return bool(np.max(np.abs(np.linalg.eigvals(model[0]))) < 1.0)


def best_model(u, y, orders=(2, 4, 6, 8, 12), head: int = 20, validation: float = 0.25):
    """``(order, model)``: :func:`best_order`'s order refitted on all of the record.

    If the refit is unstable, the stable model fitted without the validation part is kept.
    """
    order = best_order(u, y, orders, head, validation)
    model = n4sid(u, y, order)
    if not is_stable(model):
        cut = int(len(u) * (1 - validation))
        model = n4sid(u[:cut], y[:cut], order)
    return order, model


def best_order(u, y, orders=(2, 4, 6, 8, 12), head: int = 20, validation: float = 0.25):
    """The order whose model, fitted on the first part, runs best on the last ``validation``.

    Only stable models (every eigenvalue of A inside the unit circle) compete: an
    unstable one may pass a short validation and diverge on the test.
    """
    cut = int(len(u) * (1 - validation))
    best = None
    for order in orders:
        model = n4sid(u[:cut], y[:cut], order)
        if not is_stable(model):
            continue
        run = simulate(model, u[cut:], y[cut : cut + head])
        if not np.all(np.isfinite(run)):
            continue
        err = float(
            np.sqrt(np.mean((run[head:] - np.reshape(y[cut + head :], run[head:].shape)) ** 2))
        )
        if best is None or err < best[0]:
            best = (err, order)
    return orders[0] if best is None else best[1]
