"""The free structure's terms: inverse dynamics with every entry a HONU, linear in its weights.

``M(q) q'' + h(q, q') = B x`` with, over ``b = [1, sin q, cos q]`` of every joint,

- ``M_ij(q) = mass_ij . psi(q)``, ``psi = col^rm([1, sin q_m, cos q_m])`` over the mass
  joints, ``M_ii``'s constant fixed at 1 (the scale of joint i's equation),
- ``h_i = bias_i . [col^rg(b), col^rc(b) (x) col^rv([1, q'])_(>0), q (spring),
  tanh(q'/s) (Coulomb)]``,
- ``B``: a weight per joint and input.

Nothing ties the joints' equations together and nothing keeps ``M`` positive: exact where
the data are clean (one least-squares solve per joint, no constraint to bias it), free
to create energy where they are not. ``theta = [vec(mass), vec(bias), vec(B)]``; joint i's
equation uses its own rows of each.
"""

from __future__ import annotations

import numpy as np

from agents.learners.sparse import thresholded_least_squares
from agents.maths.polynomial import col, factor_rows, term_names
from agents.models.mechanism.kernel import FREE, model_tuple


def rows_of(length: int, degree: int) -> np.ndarray:
    """Factor indices (degree, l) of ``col^degree`` of a vector whose entry 0 is 1.

    Degree 0 is the constant alone (one factor, entry 0).
    """
    if degree == 0:
        return np.zeros((1, 1), dtype=np.int64)
    return np.ascontiguousarray(factor_rows(length, degree), dtype=np.int64)


def trig_col(base: np.ndarray, degree: int) -> np.ndarray:
    """``col^r`` of ``base = [1, ...]`` (N, len); degree 0: the constant alone."""
    if degree > 1:
        return col(base, degree)
    return base if degree == 1 else base[..., :1]


def angle_base(q: np.ndarray) -> np.ndarray:
    """``[1, sin q, cos q]`` of angles (N, n)."""
    return np.concatenate([np.ones(q.shape[:-1] + (1,)), np.sin(q), np.cos(q)], axis=-1)


class FreeTerms:
    """The stateless description of a free mechanism (see the module docstring).

    Parameters
    ----------
    n_joints, n_inputs : int
    mass_joints : sequence of int
        The joints whose angles the mass entries depend on.
    mass_degree, gravity_degree, velocity_degree, velocity_trig_degree : int
        ``r_m``, ``r_g``, ``r_v``, ``r_c`` of the module docstring.
    spring, coulomb, reference : bool
        Spring terms ``q``, Coulomb ``tanh(q'/s)``; reference inputs (a P loop's torque
        ``B (u - q)``).

    Examples
    --------
    >>> terms = FreeTerms(1, 1, (0,), mass_degree=0, gravity_degree=1, velocity_degree=1,
    ...                   velocity_trig_degree=0)
    >>> terms.n_parameters, terms.feature_names()[1]
    (6, ['1', 'sin(q1)', 'cos(q1)', "q1'"])
    """

    inertia_block = "mass"
    has_energy = False
    offset = False

    def __init__(
        self,
        n_joints: int,
        n_inputs: int,
        mass_joints=(),
        mass_degree: int = 1,
        gravity_degree: int = 2,
        velocity_degree: int = 2,
        velocity_trig_degree: int = 1,
        spring: bool = False,
        coulomb: bool = False,
        reference: bool = False,
    ) -> None:
        self.n, self.m = int(n_joints), int(n_inputs)
        self.mass_joints = np.array(sorted(set(int(j) for j in mass_joints)), dtype=np.int64)
        if np.any((self.mass_joints < 0) | (self.mass_joints >= self.n)):
            raise ValueError(
                f"mass_joints must be joint indices below {self.n}, got {list(mass_joints)}"
            )
        self.mass_degree = int(mass_degree) if self.mass_joints.size else 0
        self.gravity_degree, self.velocity_degree = int(gravity_degree), int(velocity_degree)
        self.velocity_trig_degree = int(velocity_trig_degree)
        self.spring, self.coulomb, self.reference = bool(spring), bool(coulomb), bool(reference)
        if self.reference and self.m != self.n:
            raise ValueError(
                f"reference inputs are one angle per joint: {self.n} joints, {self.m} inputs"
            )
        n = self.n
        self.mass_rows = rows_of(1 + 2 * self.mass_joints.size, self.mass_degree)
        self.grav_rows = rows_of(1 + 2 * n, self.gravity_degree)
        self.trig_rows = rows_of(1 + 2 * n, self.velocity_trig_degree)
        self.vel_rows = rows_of(1 + n, self.velocity_degree)
        self.l = self.mass_rows.shape[1]
        self.l_h = (
            self.grav_rows.shape[1]
            + self.trig_rows.shape[1] * (self.vel_rows.shape[1] - 1)
            + n * (self.spring + self.coulomb)
        )
        sizes = {"mass": n * n * self.l, "bias": n * self.l_h, "gain": n * self.m}
        self.slices, pos = {}, 0
        for name, size in sizes.items():
            self.slices[name] = slice(pos, pos + size)
            pos += size
        self.n_parameters = pos

    def size(self, block: str) -> int:
        """Parameters in ``block`` (``mass``, ``bias``, ``gain``)."""
        return self.slices[block].stop - self.slices[block].start

    def nonnegative(self) -> np.ndarray:
        """No parameter is constrained (a mask of False)."""
        return np.zeros(self.n_parameters, dtype=bool)

    def arrays(self, theta: np.ndarray):
        """``mass`` (n, n, l), ``bias`` (n, l_h) and ``B`` (n, m) of ``theta``."""
        s = self.slices
        return (
            theta[s["mass"]].reshape(self.n, self.n, self.l),
            theta[s["bias"]].reshape(self.n, self.l_h),
            theta[s["gain"]].reshape(self.n, self.m),
        )

    def index(self, block: str, *where: int) -> int:
        """The theta index of ``mass[i, j, t]``, ``bias[i, l]`` or ``gain[i, k]``."""
        shape = {"mass": (self.n, self.n, self.l), "bias": (self.n, self.l_h)}.get(
            block, (self.n, self.m)
        )
        return self.slices[block].start + int(np.ravel_multi_index(where, shape))

    # -- features ---------------------------------------------------------------------
    def _mass_base(self, q: np.ndarray, v: np.ndarray | None = None):
        """``[1, sin q_m, cos q_m]`` over the mass joints, and its rate along ``v``."""
        qm = q[:, self.mass_joints]
        one = np.ones((q.shape[0], 1))
        base = np.concatenate([one, np.sin(qm), np.cos(qm)], axis=1)
        if v is None:
            return base, None
        vm = v[:, self.mass_joints]
        return base, np.concatenate([0.0 * one, np.cos(qm) * vm, -np.sin(qm) * vm], axis=1)

    def mass_features(self, q: np.ndarray) -> np.ndarray:
        """``psi(q)`` (N, l)."""
        return trig_col(self._mass_base(q)[0], self.mass_degree)

    def bias_features(self, q: np.ndarray, v: np.ndarray, scale: float = 1.0) -> np.ndarray:
        """``h``'s features (N, l_h) at angles and velocities (N, n)."""
        base = angle_base(q)
        vel = trig_col(np.concatenate([np.ones((q.shape[0], 1)), v], axis=1), self.velocity_degree)
        trig = trig_col(base, self.velocity_trig_degree)
        prod = (trig[:, :, None] * vel[:, None, 1:]).reshape(
            q.shape[0], trig.shape[1] * (vel.shape[1] - 1)
        )
        parts = [trig_col(base, self.gravity_degree), prod]
        if self.spring:
            parts.append(q)
        if self.coulomb:
            parts.append(np.tanh(v / scale))
        return np.concatenate(parts, axis=1)

    def _own(self, values: np.ndarray) -> np.ndarray:
        """``values`` (N, n, w) of each row's own block, laid out as (N, n, n w)."""
        n_s, n, width = values.shape
        out = np.zeros((n_s, n, n * width))
        for i in range(n):
            out[:, i, i * width : (i + 1) * width] = values[:, i]
        return out

    def _inertia(self, psi: np.ndarray, v: np.ndarray) -> np.ndarray:
        """Row i's mass columns ``(i, j, t) -> psi_t v_j`` (N, n, p_mass)."""
        one = (v[:, :, None] * psi[:, None, :]).reshape(v.shape[0], -1)
        return self._own(np.repeat(one[:, None, :], self.n, axis=1))

    def momentum(self, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        """``M q'`` per mass weight (N, n, p_mass)."""
        return self._inertia(self.mass_features(q), v)

    def correction(self, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        """``(dM/dt) q'`` per mass weight (N, n, p_mass): ``M q'' = d/dt (M q') - dM/dt q'``.

        ``d psi/dt`` by a central difference along the rate of ``[1, sin q, cos q]``: exact
        to rounding for degrees up to 2 (``psi`` is a polynomial in them).
        """
        base, rate = self._mass_base(q, v)
        eps = 1e-4
        hi = trig_col(base + eps * rate, self.mass_degree)
        lo = trig_col(base - eps * rate, self.mass_degree)
        return self._inertia((hi - lo) / (2 * eps), v)

    def inertia_rows(self, q: np.ndarray, v: np.ndarray, a: np.ndarray) -> np.ndarray:
        """``M q''`` per mass weight (N, n, p_mass)."""
        return self._inertia(self.mass_features(q), a)

    def point_columns(self, q: np.ndarray, v: np.ndarray, scale: float = 1.0) -> np.ndarray:
        """Row i's ``h`` features on its bias block (N, n, p)."""
        h = self.bias_features(q, v, scale)
        out = np.zeros((q.shape[0], self.n, self.n_parameters))
        out[:, :, self.slices["bias"]] = self._own(np.repeat(h[:, None, :], self.n, axis=1))
        return out

    def linear_columns(self) -> np.ndarray:
        """``(column, row, joint, kind)`` (4, c): the columns ``q_j'`` (1) and ``q_j`` (0)."""
        names = self.feature_names()[1]
        out = []
        for i in range(self.n):
            for j in range(self.n):
                out.append((self.index("bias", i, names.index(f"q{j + 1}'")), i, j, 1))
                if self.spring:
                    out.append((self.index("bias", i, names.index(f"q{j + 1}")), i, j, 0))
        return np.array(out, dtype=np.int64).T.reshape(4, -1)

    def constant_inertia(self) -> np.ndarray:
        """Mass weights of the constant feature (their momentum is a velocity)."""
        return np.tile(np.arange(self.l) == 0, self.n * self.n)

    # -- the structure's protocol ------------------------------------------------------
    def kernel(self, theta: np.ndarray, scale, lag, reference: bool, implicit=False) -> tuple:
        """The compiled kernels' model tuple of ``theta``."""
        mass, bias, gain = self.arrays(np.ascontiguousarray(theta, dtype=float))
        return model_tuple(
            FREE,
            self.mass_joints,
            self.mass_rows,
            gain,
            scale,
            lag,
            reference,
            mass=mass,
            bias=bias,
            grav_rows=self.grav_rows,
            trig_rows=self.trig_rows,
            vel_rows=self.vel_rows,
            spring_flag=self.spring,
            coulomb_flag=self.coulomb,
            implicit=implicit,
        )

    def choose_fixed(self, rows: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Every ``M_ii``'s constant, held at 1 (each joint equation's scale)."""
        fixed = np.array([self.index("mass", i, i, 0) for i in range(self.n)])
        return fixed, np.ones(self.n)

    def solve(self, rows, fixed, values, sparsity: float = 0.0):
        """Least squares per joint (its rows, its weights), thresholded with ``sparsity``.

        ``rows`` (K n, p) hold joint ``i``'s equations at ``i::n``. Returns theta and the
        residual's RMS relative to the fixed columns'.
        """
        theta = np.zeros(self.n_parameters)
        theta[fixed] = values
        resid, ref = 0.0, 0.0
        for i in range(self.n):
            own = np.zeros(self.n_parameters, dtype=bool)
            for block in ("mass", "bias", "gain"):
                width = self.size(block) // self.n
                start = self.slices[block].start + i * width
                own[start : start + width] = True
            own[fixed] = False
            a = rows[i :: self.n]
            target = -a[:, fixed] @ values
            bound = sparsity * float(np.sqrt(np.mean(target**2)))
            cols = np.flatnonzero(own)
            theta[cols] = thresholded_least_squares(a[:, cols], target, bound, cols.size + 1)[0]
            resid += float(np.mean((a @ theta) ** 2))
            ref += float(np.mean(target**2))
        return theta, float(np.sqrt(resid / max(ref, 1e-300)))

    def project(self, theta: np.ndarray) -> np.ndarray:
        """Nothing to project: every weight vector is admissible."""
        return np.array(theta, dtype=float)

    def is_consistent(self, theta: np.ndarray) -> bool:
        """Always: the free structure has no constraint."""
        return True

    certified = is_consistent

    def reduce(self, theta: np.ndarray) -> np.ndarray:
        """The refinement's parameters: theta itself."""
        return np.array(theta, dtype=float)

    full = reduce

    def reduced_index(self, index: int) -> int:
        """The same index (no reduced layout)."""
        return index

    def mass(self, theta: np.ndarray, q: np.ndarray) -> np.ndarray:
        """``M(q)`` (N, n, n)."""
        return np.einsum("ijt,nt->nij", self.arrays(theta)[0], self.mass_features(q))

    # -- names --------------------------------------------------------------------------
    def feature_names(self) -> tuple[list[str], list[str]]:
        """Names of ``psi``'s and ``h``'s terms."""
        n = self.n

        def base(joints) -> list[str]:
            return ["1", *[f"sin(q{j + 1})" for j in joints], *[f"cos(q{j + 1})" for j in joints]]

        def names(b: list[str], degree: int) -> list[str]:
            return ["1"] if degree == 0 else term_names(degree, b)

        trig = names(base(range(n)), self.velocity_trig_degree)
        vel = names(["1", *[f"q{j + 1}'" for j in range(n)]], self.velocity_degree)[1:]
        prods = [v if t == "1" else f"{t}{v}" for t in trig for v in vel]
        extra = [f"q{j + 1}" for j in range(n)] if self.spring else []
        if self.coulomb:
            extra += [f"tanh(q{j + 1}')" for j in range(n)]
        h = names(base(range(n)), self.gravity_degree) + prods + extra
        return names(base(self.mass_joints), self.mass_degree), h

    def describe(self, theta, precision: int = 4, scale=None, lag=None) -> str:
        """The fitted inverse dynamics, one line per joint: ``sum_j M_ij q_j'' + h_i = B_i x``."""
        mass, bias, gain = self.arrays(theta)
        mass_names, h_names = self.feature_names()
        if scale is not None:
            h_names = [h.replace("')", f"'/{scale:.3g})") if "tanh" in h else h for h in h_names]

        def poly(w: np.ndarray, names: list[str]) -> str:
            terms = [
                f"{c:+.{precision}g}" + ("" if t == "1" else f" {t}")
                for c, t in zip(w, names, strict=True)
                if abs(c) >= 0.5 * 10.0**-precision
            ]
            return " ".join(terms) or "0"

        drive = "(u{k} - q{k})" if self.reference else "u{k}"
        lines = []
        for i in range(self.n):
            acc = " + ".join(f"({poly(mass[i, j], mass_names)}) q{j + 1}''" for j in range(self.n))
            inputs = " + ".join(
                f"{g:.{precision}g} " + drive.format(k=k + 1) for k, g in enumerate(gain[i])
            )
            lag_text = f" (lag {lag:.3g} s)" if lag else ""
            lines.append(f"{acc} + ({poly(bias[i], h_names)}) = {inputs}{lag_text}")
        return "\n".join(lines)
