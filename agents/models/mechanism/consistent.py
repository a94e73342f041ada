"""The consistent structure's terms: features, names and parameter layout.

A mechanism of ``n`` joints with angles ``q`` is written as a Lagrangian system::

    T = 1/2 w^T P w,  w_(j,t) = psi_t(q) q'_j        (kinetic energy, P positive definite)
    V = g . chi(q) + 1/2 sum_j k_j q_j^2               (potential: gravity, springs k >= 0)
    d/dt dT/dq' - dT/dq + dV/dq + d q' + f tanh(q'/s) = B x + tau0

with ``psi = col^rm([1, sin q_m, cos q_m])`` over the joints ``m`` the mass depends on,
``chi = [cos(k . q), sin(k . q)]`` over the integer waves ``k`` with ``1 <= |k|_1 <= r_g``
(the span of ``col^rg([1, sin q, cos q])`` without its redundant products, so that
``cos(q1 + q2)`` is one term), viscous ``d >= 0`` and Coulomb
``f >= 0`` friction per joint, the input (or actuator) ``x`` and an offset torque ``tau0``.
The mass matrix is ``M(q) = Phi(q)^T P Phi(q)`` with ``Phi_(j,t),i = delta_ij psi_t``: a
sum of squares of velocity features, as a rigid body's kinetic energy is a sum of squared
linear and angular velocities. Because ``psi_0 = 1``, ``Phi^T Phi >= I`` and
``M(q) >= lambda_min(P) I`` at every q. The Coriolis and centrifugal terms are those of the
Euler-Lagrange equation (the Christoffel symbols of M), so ``dM/dt - 2C`` is skew and, with
zero input, ``dE/dt = -d q'^2 - f q' tanh(q'/s) <= 0`` for ``E = T + V``.

The equation is linear in ``theta = [vech(P), g, k, d, f, vec(B), tau0]``: row ``i`` of
:func:`agents.models.mechanism.weak.equation_rows` times theta is joint i's residual. The momentum
``p = dT/dq' = Phi^T P w`` is linear in theta too, so the weak form integrates
``d/dt p`` by parts without an acceleration (:mod:`agents.models.mechanism.weak`).
"""

from __future__ import annotations

import itertools

import numpy as np

import agents.models.mechanism.constraints as constraints
from agents.maths.polynomial import term_names
from agents.models.mechanism.free import rows_of
from agents.models.mechanism.kernel import CONSISTENT, model_tuple

BLOCKS = ("inertia", "potential", "spring", "viscous", "coulomb", "gain", "offset")
NONNEGATIVE = ("spring", "viscous", "coulomb")


def _products(z: np.ndarray, dz: np.ndarray, rows: np.ndarray):
    """Terms ``prod_p z[rows[p, t]]`` (N, l), their derivatives (N, l, n) from ``dz`` (N, m, n)."""
    factors = z[:, rows]  # (N, r, l)
    values = np.prod(factors, axis=1)
    deriv = np.zeros((z.shape[0], rows.shape[1], dz.shape[2]))
    for p in range(rows.shape[0]):
        others = np.prod(np.delete(factors, p, axis=1), axis=1)  # (N, l)
        deriv += others[:, :, None] * dz[:, rows[p]]
    return values, deriv


def potential_waves(n: int, degree: int) -> np.ndarray:
    """The integer vectors ``k`` (W, n) with ``1 <= |k|_1 <= degree``, first nonzero entry > 0.

    ``k`` and ``-k`` give the same features (up to sign), so one of each pair is kept.
    """
    if degree == 0:
        return np.zeros((0, n), dtype=np.int64)

    def ball(j: int, left: int):  # the vectors of entries j.. with |k|_1 <= left
        if j == n:
            yield ()
            return
        for c in range(-left, left + 1):
            for rest in ball(j + 1, left - abs(c)):
                yield (c, *rest)

    out = [k for k in ball(0, degree) if next((c for c in k if c != 0), 0) > 0]
    out.sort(key=lambda k: (sum(abs(c) for c in k), [-abs(c) for c in k], [-c for c in k]))
    return np.array(out, dtype=np.int64).reshape(-1, n)


def phase_name(wave, joints) -> str:
    """``k . q`` written out: ``q1+q2``, ``2q1``, ``q1-q2`` (``joints``: each entry's joint)."""
    used = [(j, c) for j, c in zip(joints, wave, strict=True) if c != 0]
    return "".join(
        ("+" if c > 0 and i > 0 else "-" if c < 0 else "")
        + ("" if abs(c) == 1 else str(abs(c)))
        + f"q{j + 1}"
        for i, (j, c) in enumerate(used)
    )


def trig_base(q: np.ndarray, joints: np.ndarray):
    """``[1, sin q_j, cos q_j]`` over ``joints`` (N, 1 + 2J) and its derivative in q (N, ., n)."""
    n_s, n = q.shape
    sq, cq = np.sin(q[:, joints]), np.cos(q[:, joints])
    z = np.concatenate([np.ones((n_s, 1)), sq, cq], axis=1)
    dz = np.zeros((n_s, z.shape[1], n))
    for c, j in enumerate(joints):
        dz[:, 1 + c, j] = cq[:, c]
        dz[:, 1 + len(joints) + c, j] = -sq[:, c]
    return z, dz


class ConsistentTerms:
    """The stateless description of a consistent mechanism (see the module docstring).

    Parameters
    ----------
    n_joints, n_inputs : int
        Joints (angles) and inputs.
    mass_joints : sequence of int
        The joints whose angles the mass matrix depends on (a serial chain's never
        depends on the first joint's angle).
    mass_degree : int
        Degree r_m of ``psi``; 0: a constant mass matrix.
    gravity_degree : int
        Degree r_g of ``chi`` (2 covers ``cos(q1 + q2)``); 0: no potential.
    spring, coulomb, offset : bool
        Include the springs ``k``, the Coulomb friction ``f`` and the offset ``tau0``.
    reference : bool
        The inputs are reference angles of proportional controllers, one per joint: the
        torques are ``B (u - q)`` (a P loop closed on the angle; its spring is ``B``
        itself, not a second parameter that noise could split from gravity).

    Examples
    --------
    >>> terms = ConsistentTerms(2, 1, mass_joints=(1,), mass_degree=1, gravity_degree=2)
    >>> terms.l, terms.size("inertia"), terms.size("potential"), terms.n_parameters
    (3, 21, 12, 37)
    >>> terms.feature_names()[1][:6]
    ['cos(q1)', 'sin(q1)', 'cos(q2)', 'sin(q2)', 'cos(2q1)', 'sin(2q1)']
    """

    def __init__(
        self,
        n_joints: int,
        n_inputs: int,
        mass_joints=(),
        mass_degree: int = 1,
        gravity_degree: int = 1,
        spring: bool = False,
        coulomb: bool = False,
        offset: bool = False,
        reference: bool = False,
    ) -> None:
        self.n, self.m = int(n_joints), int(n_inputs)
        self.mass_joints = np.array(sorted(set(int(j) for j in mass_joints)), dtype=np.int64)
        if np.any((self.mass_joints < 0) | (self.mass_joints >= self.n)):
            raise ValueError(
                f"mass_joints must be joint indices below {self.n}, got {list(mass_joints)}"
            )
        self.mass_degree = int(mass_degree) if self.mass_joints.size else 0
        self.gravity_degree = int(gravity_degree)
        self.spring, self.coulomb, self.offset = bool(spring), bool(coulomb), bool(offset)
        self.reference = bool(reference)
        if self.reference and self.m != self.n:
            raise ValueError(
                f"reference inputs are one angle per joint: {self.n} joints, {self.m} inputs"
            )
        self.mass_rows = rows_of(1 + 2 * self.mass_joints.size, self.mass_degree)
        self.l = self.mass_rows.shape[1]
        self.k = self.n * self.l
        self.pair_a, self.pair_b = (a.astype(np.int64) for a in np.triu_indices(self.k))
        self.waves = potential_waves(self.n, self.gravity_degree)
        self.joint_of = np.arange(self.k) // self.l  # the joint j of w_(j,t) ...
        self.feature_of = np.arange(self.k) % self.l  # ... and its feature t
        n = self.n
        sizes = {
            "inertia": self.pair_a.size,
            "potential": 2 * self.waves.shape[0],
            "spring": n if self.spring else 0,
            "viscous": n,
            "coulomb": n if self.coulomb else 0,
            "gain": n * self.m,
            "offset": n if self.offset else 0,
        }
        self.slices, pos = {}, 0
        for name in BLOCKS:
            self.slices[name] = slice(pos, pos + sizes[name])
            pos += sizes[name]
        self.n_parameters = pos
        offsets = [self.slices[b].start for b in BLOCKS] + [pos]  # the compiled balance's
        self.offsets = np.array(offsets, dtype=np.int64)

    def size(self, block: str) -> int:
        """Parameters in ``block`` (one of :data:`BLOCKS`)."""
        s = self.slices[block]
        return s.stop - s.start

    def nonnegative(self) -> np.ndarray:
        """Mask (p,) of the parameters that must be >= 0 (springs and friction); read-only."""
        if getattr(self, "_nonnegative", None) is None:
            mask = np.zeros(self.n_parameters, dtype=bool)
            for name in NONNEGATIVE:
                mask[self.slices[name]] = True
            mask.setflags(write=False)
            self._nonnegative = mask
        return self._nonnegative

    # -- features -------------------------------------------------------------------
    def mass_features(self, q: np.ndarray):
        """``psi(q)`` (N, l) and ``dpsi/dq`` (N, l, n)."""
        z, dz = trig_base(q, self.mass_joints)
        return _products(z, dz, self.mass_rows)

    def potential_gradient(self, q: np.ndarray) -> np.ndarray:
        """``d chi_f / d q_i`` (N, n, 2W): ``[-sin(k.q) k_i, cos(k.q) k_i]`` per wave."""
        phase = q @ self.waves.T  # (N, W)
        out = np.empty((q.shape[0], self.n, 2 * self.waves.shape[0]))
        out[:, :, 0::2] = -np.sin(phase)[:, None, :] * self.waves.T[None]
        out[:, :, 1::2] = np.cos(phase)[:, None, :] * self.waves.T[None]
        return out

    def potential_features(self, q: np.ndarray) -> np.ndarray:
        """``chi(q)`` (N, 2W): ``[cos(k.q), sin(k.q)]`` per wave."""
        phase = q @ self.waves.T
        out = np.empty((q.shape[0], 2 * self.waves.shape[0]))
        out[:, 0::2], out[:, 1::2] = np.cos(phase), np.sin(phase)
        return out

    def _kinematics(self, q: np.ndarray, v: np.ndarray):
        """``psi, dpsi, psi'`` and the velocity features ``w`` (N, K)."""
        psi, dpsi = self.mass_features(q)
        psi_dot = np.einsum("ntk,nk->nt", dpsi, v)
        w = psi[:, self.feature_of] * v[:, self.joint_of]
        return psi, dpsi, psi_dot, w

    def _selector(self, values: np.ndarray) -> np.ndarray:
        """``A[:, i, a] = delta(i, j_a) values[:, t_a]`` (N, n, K)."""
        out = np.zeros((values.shape[0], self.n, self.k))
        a = np.arange(self.k)
        out[:, self.joint_of, a] = values[:, self.feature_of]
        return out

    def _pairs(self, left: np.ndarray, right: np.ndarray) -> np.ndarray:
        """``left_i^a right_b + left_i^b right_a`` over the pairs a <= b (once where a = b)."""
        a, b = self.pair_a, self.pair_b
        out = left[:, :, a] * right[:, None, b]
        off = a != b
        out[:, :, off] += left[:, :, b[off]] * right[:, None, a[off]]
        return out

    def momentum(self, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        """``d p_i / d P_ab`` (N, n, pairs): the momentum ``p = dT/dq'`` is this times vech(P)."""
        psi, _, _, w = self._kinematics(q, v)
        return self._pairs(self._selector(psi), w)

    def kinetic_gradient(self, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        """``d (dT/dq_i) / d P_ab`` (N, n, pairs)."""
        _, dpsi, _, w = self._kinematics(q, v)
        g = np.zeros((q.shape[0], self.n, self.k))
        for i in range(self.n):  # G[:, i, a] = dpsi_(t_a)/dq_i v_(j_a)
            g[:, i] = dpsi[:, self.feature_of, i] * v[:, self.joint_of]
        return self._pairs(g, w)

    def momentum_rate(self, q: np.ndarray, v: np.ndarray, a: np.ndarray) -> np.ndarray:
        """``d (dp_i/dt) / d P_ab`` (N, n, pairs) at accelerations ``a``."""
        psi, _, psi_dot, w = self._kinematics(q, v)
        w_dot = psi_dot[:, self.feature_of] * v[:, self.joint_of]
        w_dot = w_dot + psi[:, self.feature_of] * a[:, self.joint_of]
        return self._pairs(self._selector(psi_dot), w) + self._pairs(self._selector(psi), w_dot)

    def inertia_rows(self, q: np.ndarray, v: np.ndarray, a: np.ndarray) -> np.ndarray:
        """``d/dt dT/dq' - dT/dq`` per inertia parameter (N, n, pairs), at accelerations ``a``."""
        return self.momentum_rate(q, v, a) - self.kinetic_gradient(q, v)

    def correction(self, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        """What the weak form adds to ``-int phi' p``: ``-dT/dq`` per inertia parameter."""
        return self.kinetic_gradient(q, v)

    def point_columns(self, q: np.ndarray, v: np.ndarray, scale: float = 1.0) -> np.ndarray:
        """Columns (N, n, p) of every block but the inertia and the inputs, at ``q, v``.

        Gravity ``dV/dq``, springs ``q``, viscous ``q'`` and Coulomb ``tanh(q'/s)``.
        """
        n_s, n = q.shape
        out = np.zeros((n_s, n, self.n_parameters))
        eye = np.eye(n)
        out[:, :, self.slices["potential"]] = self.potential_gradient(q)
        if self.spring:
            out[:, :, self.slices["spring"]] = q[:, :, None] * eye
        out[:, :, self.slices["viscous"]] = v[:, :, None] * eye
        if self.coulomb:
            out[:, :, self.slices["coulomb"]] = np.tanh(v / scale)[:, :, None] * eye
        return out

    def linear_columns(self) -> np.ndarray:
        """``(column, row, joint, kind)`` (4, c): columns that are an angle (0) or a velocity (1).

        The weak form integrates these exactly in the measured angles.
        """
        j = np.arange(self.n)
        parts = [np.stack([self.slices["viscous"].start + j, j, j, np.ones_like(j)])]
        if self.spring:
            parts.append(np.stack([self.slices["spring"].start + j, j, j, np.zeros_like(j)]))
        return np.concatenate(parts, axis=1)

    def constant_inertia(self) -> np.ndarray:
        """Inertia parameters whose momentum has constant coefficients (both features 1)."""
        return (self.feature_of[self.pair_a] == 0) & (self.feature_of[self.pair_b] == 0)

    # -- the structure's protocol (what the shared fit, observer and refinement call) ---
    inertia_block = "inertia"
    has_energy = True

    def kernel(self, theta: np.ndarray, scale, lag, reference: bool, implicit=False) -> tuple:
        """The compiled kernels' model tuple of ``theta`` (:func:`.kernel.model_tuple`)."""
        th = np.ascontiguousarray(theta, dtype=float)
        return model_tuple(
            CONSISTENT,
            self.mass_joints,
            self.mass_rows,
            th[self.slices["gain"]].reshape(self.n, self.m),
            scale,
            lag,
            reference,
            inertia=self.inertia(th),
            potential=th[self.slices["potential"]],
            waves=self.waves,
            spring=th[self.slices["spring"]],
            viscous=th[self.slices["viscous"]],
            coulomb=th[self.slices["coulomb"]],
            offset=th[self.slices["offset"]],
            implicit=implicit,
        )

    def choose_fixed(self, rows: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The one gain held at +-1 (the model's torque unit): index and sign (arrays)."""
        fixed, sign = constraints.fixed_gain(self, rows)
        return np.array([fixed]), np.array([sign])

    def solve(self, rows, fixed, values, sparsity: float = 0.0):
        """Bounded least squares of ``rows theta = 0`` (:func:`.constraints.solve`)."""
        return constraints.solve(self, rows, int(fixed[0]), float(values[0]), sparsity)

    def project(self, theta: np.ndarray) -> np.ndarray:
        """The nearest consistent parameters (:func:`.constraints.project`)."""
        return constraints.project(self, theta)

    def is_consistent(self, theta: np.ndarray) -> bool:
        """Whether ``P`` is positive definite and ``k, d, f >= 0``."""
        return constraints.is_consistent(self, theta)

    def certified(self, theta: np.ndarray) -> bool:
        """Whether a positive definite P gives theta's mass matrix (the refinement's trials)."""
        return constraints.certified(self, theta)

    def reduce(self, theta: np.ndarray) -> np.ndarray:
        """Theta on the identifiable inertia basis (the refinement's parameters)."""
        return constraints.reduce(self, theta)

    def full(self, reduced: np.ndarray) -> np.ndarray:
        """The inverse of :meth:`reduce` (vech(P) of least norm)."""
        return constraints.full(self, reduced)

    def reduced_index(self, index: int) -> int:
        """Where a full-layout index lands in the reduced layout."""
        return constraints.reduced_index(self, index)

    def inertia(self, theta: np.ndarray) -> np.ndarray:
        """The symmetric ``P`` (K, K) of ``theta``."""
        p = np.zeros((self.k, self.k))
        values = theta[self.slices["inertia"]]
        p[self.pair_a, self.pair_b] = values
        p[self.pair_b, self.pair_a] = values
        return p

    def vech(self, p: np.ndarray) -> np.ndarray:
        """The upper triangle of a symmetric ``P`` in the order of theta's inertia block."""
        return p[self.pair_a, self.pair_b]

    def block(self, theta: np.ndarray, name: str) -> np.ndarray:
        """Block ``name`` of theta (``gain`` as (n, m))."""
        values = theta[self.slices[name]]
        return values.reshape(self.n, self.m) if name == "gain" else values

    def mass(self, theta: np.ndarray, q: np.ndarray) -> np.ndarray:
        """``M(q) = Phi^T P Phi`` (N, n, n)."""
        psi, _ = self.mass_features(q)
        sel = self._selector(psi)
        return np.einsum("nia,ab,njb->nij", sel, self.inertia(theta), sel)

    def energy(self, theta: np.ndarray, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        """``T + V`` (N,) at states ``q, v`` (N, n)."""
        _, _, _, w = self._kinematics(q, v)
        kinetic = 0.5 * np.einsum("na,ab,nb->n", w, self.inertia(theta), w)
        potential = self.potential_features(q) @ theta[self.slices["potential"]]
        if self.spring:
            potential = potential + 0.5 * (q**2) @ theta[self.slices["spring"]]
        if self.reference:  # the controllers' springs 1/2 q^T B q
            potential = potential + 0.5 * np.einsum("ni,ij,nj->n", q, self.block(theta, "gain"), q)
        return kinetic + potential

    def inertia_bases(self) -> tuple[np.ndarray, np.ndarray]:
        """Orthonormal bases of vech(P)'s identifiable part (pairs, r) and its null space.

        The velocity features' products hold harmonics up to ``2 r_m`` in each mass
        joint's angle, but a rigid chain's mass matrix has at most ``r_m`` (``M11 = a +
        2 b cos q2``: the second harmonics are the noise's to fill); P is therefore kept
        in the subspace whose mass matrix has harmonics ``|k_j| <= r_m`` only (a positive
        one exists there: the matrix Fejer-Riesz theorem in one angle). Within it several
        P still give one mass matrix (``sin^2 + cos^2 = 1``): the map ``vech(P) -> M``,
        evaluated at random angles, is split by its SVD into the identifiable part and
        the null space. Cached.
        """
        if getattr(self, "_bases", None) is None:
            rng = np.random.default_rng(0)
            q = rng.uniform(-np.pi, np.pi, size=(12 * self.pair_a.size + 16, self.n))
            psi, _ = self.mass_features(q)
            sel = self._selector(psi)  # (N, n, K)
            a, b = self.pair_a, self.pair_b
            maps = sel[:, :, None, a] * sel[:, None, :, b]  # d M_ij / d P_ab (a <= b) ...
            off = a != b
            maps[..., off] += sel[:, :, None, b[off]] * sel[:, None, :, a[off]]  # ... + P_ba
            allowed = self._harmonics(q)  # (N, f): the mass entries' allowed functions
            basis_f, _ = np.linalg.qr(allowed)
            flat = maps.reshape(q.shape[0], -1, a.size)  # (N, n*n, pairs)
            outside = flat - np.einsum("nf,mf,mep->nep", basis_f, basis_f, flat)
            _, sv, vt = np.linalg.svd(outside.reshape(-1, a.size))
            size = np.linalg.norm(maps.reshape(-1, a.size), 2)
            keep = vt[np.sum(sv > 1e-9 * size) :].T  # the P whose M has allowed harmonics
            _, sv, vt = np.linalg.svd(maps.reshape(-1, a.size) @ keep, full_matrices=True)
            rank = int(np.sum(sv > 1e-9 * sv[0]))
            self._bases = (keep @ vt[:rank].T, keep @ vt[rank:].T)
        return self._bases

    def _harmonic_waves(self) -> list[tuple[int, ...]]:
        """The waves ``k`` over the mass joints with ``|k_j| <= r_m``, first entry > 0."""
        r, n_j = self.mass_degree, self.mass_joints.size
        waves = []
        for k in itertools.product(range(-r, r + 1), repeat=n_j):
            if next((c for c in k if c != 0), 0) > 0:
                waves.append(k)
        return waves

    def _harmonics(self, q: np.ndarray) -> np.ndarray:
        """``1, cos(k . q_m), sin(k . q_m)`` for ``|k_j| <= r_m`` over the mass joints (N, f)."""
        cols = [np.ones(q.shape[0])]
        for k in self._harmonic_waves():
            phase = q[:, self.mass_joints] @ np.array(k, dtype=float)
            cols += [np.cos(phase), np.sin(phase)]
        return np.column_stack(cols)

    def mass_harmonics(self, theta: np.ndarray) -> tuple[list[str], np.ndarray]:
        """Names of the mass matrix's harmonics and each entry's coefficients (n, n, f).

        ``M_ij(q) = sum_f coeffs[i, j, f] h_f(q)``: the readable form of P (least squares
        of M at random angles onto the harmonics, exact for P in the rigid subspace).
        """
        q = np.random.default_rng(1).uniform(-np.pi, np.pi, (8 * self.pair_a.size + 16, self.n))
        basis = self._harmonics(q)
        values = self.mass(theta, q).reshape(q.shape[0], -1)
        coeffs = np.linalg.lstsq(basis, values, rcond=None)[0].T.reshape(self.n, self.n, -1)
        names = ["1"]
        for k in self._harmonic_waves():
            phase = phase_name(k, self.mass_joints)
            names += [f"cos({phase})", f"sin({phase})"]
        return names, coeffs

    def describe(
        self, theta: np.ndarray, precision: int = 4, scale: float | None = None, lag=None
    ) -> str:
        """The model of ``theta`` as text: M entry by entry, V, friction, input.

        ``scale``: the Coulomb velocity scale, ``lag``: the actuator's time constant.
        """
        t, th = self, theta
        _, chi = t.feature_names()

        def fmt(c: float, name: str, first: bool) -> str:
            sign = "-" if c < 0 else ("" if first else "+")
            value = f"{abs(c):.{precision}g}"
            return f"{sign}{value}" + ("" if name == "1" else f" {name}")

        names, coeffs = t.mass_harmonics(th)
        tiny = 0.5 * 10.0**-precision * max(1.0, float(np.abs(coeffs).max()))
        lines = ["T = 1/2 q'^T M(q) q' with"]
        for i in range(t.n):
            for j in range(i, t.n):
                parts = [
                    fmt(c, name, not k)
                    for k, (c, name) in enumerate(
                        (c, name)
                        for c, name in zip(coeffs[i, j], names, strict=True)
                        if abs(c) >= tiny
                    )
                ]
                lines.append(f"  M{i + 1}{j + 1} = {' '.join(parts) or '0'}")
        pot = t.block(th, "potential")
        terms = [fmt(c, nm, i == 0) for i, (c, nm) in enumerate(zip(pot, chi, strict=True))]
        kept = [s for s, c in zip(terms, pot, strict=True) if abs(c) >= 0.5 * 10.0**-precision]
        springs = t.block(th, "spring")
        kept += [f"+{k:.{precision}g}/2 q{j + 1}^2" for j, k in enumerate(springs) if k > 0]
        lines.append("V = " + (" ".join(kept).lstrip("+") or "0"))
        friction = [f"{d:.{precision}g} q{j + 1}'" for j, d in enumerate(t.block(th, "viscous"))]
        for j, f in enumerate(t.block(th, "coulomb")):
            friction.append(f"{f:.{precision}g} tanh(q{j + 1}'/{scale:.3g})")
        lines.append("friction: " + " + ".join(friction))
        gain = t.block(th, "gain")
        drive = "(u{k} - q{k})" if self.reference else "u{k}"
        inputs = [
            f"{gain[i, k]:.{precision}g} "
            + drive.format(k=k + 1)
            + ("" if t.n == 1 else f" -> q{i + 1}")
            for i in range(t.n)
            for k in range(t.m)
            if abs(gain[i, k]) >= 0.5 * 10.0**-precision
        ]
        lag = f" (lag {lag:.3g} s)" if lag else ""
        offset = t.block(th, "offset")
        extra = [f"offset {o:+.{precision}g} -> q{j + 1}" for j, o in enumerate(offset)]
        lines.append("input: " + " + ".join(inputs + extra) + lag)
        return "\n".join(lines)

    # -- names ----------------------------------------------------------------------
    def feature_names(self) -> tuple[list[str], list[str]]:
        """Names of ``psi``'s and ``chi``'s terms."""

        def base(joints) -> list[str]:
            return [
                "1",
                *[f"sin(q{j + 1})" for j in joints],
                *[f"cos(q{j + 1})" for j in joints],
            ]

        psi = ["1"]
        if self.mass_degree:
            psi = term_names(self.mass_degree, base(self.mass_joints))
        chi = []
        for k in self.waves:
            phase = phase_name(k, range(self.n))
            chi += [f"cos({phase})", f"sin({phase})"]
        return psi, chi
