"""Augmented incremental MPC (paper eqs. 5-6), one reusable class.

From a discrete model ``x(k+1) = A0 x(k) + B0 u(k)``, ``y = C0 x`` it builds the augmented
model of eq. (5) with state ``[dx(k); y(k)]`` and input ``du(k)``::

    A = [[A0, 0], [C0 A0, I]],   B = [[B0], [C0 B0]],   C = [0, I]

the prediction ``Y = P x(k) + H dU`` with ``P = [CA; CA^2; ...; CA^Ny]`` and the lower
block-Toeplitz ``H`` (``CA^(i-j) B`` blocks, ``Nu`` block columns), and the QP of eq. (6)::

    J = 1/2 dU^T M dU + dU^T F,   M = 2 (H^T Q H + K),   F = -2 H^T Q (R_s - P x(k))

with constraints ``D dU <= dd`` on ``u`` and ``du`` (paper; here as two-sided bounds: simple
bounds on ``dU`` and ``U_min - u(k-1) <= D1 dU <= U_max - u(k-1)``).  ``Q`` weights the
outputs (identity in the paper), ``K`` the input increments.  The incremental form removes
constant offsets (gravity, a constant disturbance): tracking is offset-free.

The reference ``R_s`` is either the paper's constant ``r(k)`` repeated over the horizon or the
planned future reference (preview): :meth:`AugmentedMpc.step` takes either shape.

``incremental=False`` (the ``improved`` controller's loops) keeps the same decision variables,
input bounds and cost but predicts from the state itself, ``[x(k); u(k-1)]`` with
``A = [[A0, B0], [0, I]]``, ``B = [[B0], [I]]``, ``C = [C0, 0]``: the state comes from an
estimator, so it is not differenced (differencing a noisy measured state and extrapolating it
over the horizon is what makes eq. (5) fragile outside a perfect world); offset-free tracking
then comes from the estimator's disturbance estimate instead of the increments.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from morphquad.control.qp import DaqpBackend
from morphquad.errors import OptionsError


@dataclass(frozen=True, kw_only=True)
class MpcSpec:
    """Definition of an augmented MPC.

    Parameters
    ----------
    a0 : (nx, nx), b0 : (nx, m), c0 : (p, nx)
        Discrete model (one controller sample).
    ny, nu : int
        Prediction and control horizons, ``nu <= ny``.
    output_weight : (p,)
        Diagonal of ``Q`` (per output, repeated over the horizon).
    rate_weight : (m,)
        Diagonal of ``K`` (per input increment, repeated over the control horizon).
    u_min, u_max, du_min, du_max : (m,)
        Input and input-increment bounds.
    incremental : bool
        True (default): the augmented incremental model of eq. (5).  False: the positional
        form of the module docstring.
    """

    a0: np.ndarray
    b0: np.ndarray
    c0: np.ndarray
    ny: int
    nu: int
    output_weight: np.ndarray
    rate_weight: np.ndarray
    u_min: np.ndarray
    u_max: np.ndarray
    du_min: np.ndarray
    du_max: np.ndarray
    incremental: bool = True

    def __post_init__(self) -> None:
        if not 1 <= self.nu <= self.ny:
            raise OptionsError(f"need 1 <= nu <= ny, got nu={self.nu}, ny={self.ny}")
        nx, m = np.shape(self.b0)
        if np.shape(self.a0) != (nx, nx) or np.shape(self.c0)[1] != nx:
            raise OptionsError("inconsistent model shapes")
        for name in ("u_min", "u_max", "du_min", "du_max", "rate_weight"):
            if np.shape(getattr(self, name)) != (m,):
                raise OptionsError(f"{name} must have shape ({m},)")


@dataclass(frozen=True)
class MpcStep:
    """One MPC step.

    Attributes
    ----------
    u : (m,)        applied input u(k)
    du : (m,)       applied increment
    fallback : bool True when the QP failed and the projected unconstrained move was applied
    qp_status : int
    iterations : int
    """

    u: np.ndarray
    du: np.ndarray
    fallback: bool
    qp_status: int
    iterations: int


def positional(a0, b0, c0):
    """The positional form: state ``[x(k); u(k-1)]``, input ``du(k)`` (module docstring)."""
    nx, m = b0.shape
    p = c0.shape[0]
    a = np.zeros((nx + m, nx + m))
    a[:nx, :nx] = a0
    a[:nx, nx:] = b0
    a[nx:, nx:] = np.eye(m)
    b = np.vstack([b0, np.eye(m)])
    c = np.hstack([c0, np.zeros((p, m))])
    return a, b, c


def augment(a0, b0, c0):
    """Eq. (5): the augmented (A, B, C)."""
    nx, m = b0.shape
    p = c0.shape[0]
    a = np.zeros((nx + p, nx + p))
    a[:nx, :nx] = a0
    a[nx:, :nx] = c0 @ a0
    a[nx:, nx:] = np.eye(p)
    b = np.vstack([b0, c0 @ b0])
    c = np.hstack([np.zeros((p, nx)), np.eye(p)])
    return a, b, c


def prediction_matrices(a, b, c, ny: int, nu: int):
    """``P`` (ny p, n) and ``H`` (ny p, nu m) of ``Y = P x + H dU``."""
    p, m = c.shape[0], b.shape[1]
    pm = np.zeros((ny * p, a.shape[0]))
    hm = np.zeros((ny * p, nu * m))
    ak = np.eye(a.shape[0])
    markov = []
    for i in range(ny):
        markov.append(c @ ak @ b)  # C A^i B
        ak = a @ ak
        pm[i * p : (i + 1) * p] = c @ ak
    for i in range(ny):
        for j in range(min(i + 1, nu)):
            hm[i * p : (i + 1) * p, j * m : (j + 1) * m] = markov[i - j]
    return pm, hm


class AugmentedMpc:
    """Reusable augmented incremental MPC solved with DAQP each step.

    Parameters
    ----------
    spec : MpcSpec

    Notes
    -----
    :meth:`set_input_gain` rescales ``B0``'s columns (e.g. ``1/J(l)`` of the inner loop)
    without rebuilding: ``H -> H S``, ``M -> 2 (S H^T Q H S + K)``.
    """

    def __init__(self, spec: MpcSpec):
        self.spec = spec
        a0, b0, c0 = (np.asarray(x, dtype=float) for x in (spec.a0, spec.b0, spec.c0))
        self.nx, self.m = b0.shape
        self.p = c0.shape[0]
        self.incremental = bool(spec.incremental)
        self.A, self.B, self.C = (augment if self.incremental else positional)(a0, b0, c0)
        self.P, self._h_unit = prediction_matrices(self.A, self.B, self.C, spec.ny, spec.nu)
        self._p_unit = self.P.copy()
        self._q = np.tile(np.asarray(spec.output_weight, dtype=float), spec.ny)
        self._q_base = self._q.copy()
        self._q_scaled = False
        self._k = np.tile(np.asarray(spec.rate_weight, dtype=float), spec.nu)
        self._ref_rep = np.tile(np.arange(self.p), spec.ny)
        self._htqh_unit = self._h_unit.T @ (self._q[:, None] * self._h_unit)
        self._htq_unit = self._h_unit.T * self._q[None, :]
        nu, m = spec.nu, self.m
        self.D1 = np.kron(np.tril(np.ones((nu, nu))), np.eye(m))
        self._rep = np.tile(np.arange(m), nu)
        self._gain = np.ones(m)
        self._apply_gain()
        self.backend = DaqpBackend(self.M, self.D1)
        self.set_bounds(*(np.asarray(b, dtype=float) for b in (spec.u_min, spec.u_max, spec.du_min, spec.du_max)))
        self.c0 = c0
        self.reset(np.zeros(self.nx), np.zeros(m))

    # ------------------------------------------------------------------ matrices
    def _apply_gain(self) -> None:
        s = np.tile(self._gain, self.spec.nu)
        if not self.incremental:  # u(k-1) in the state enters through B0 too
            self.P = self._p_unit.copy()
            self.P[:, self.nx :] *= self._gain[None, :]
        self.H = self._h_unit * s[None, :]
        self.M = 2.0 * (self._htqh_unit * np.outer(s, s) + np.diag(self._k))
        self._htq = self._htq_unit * s[:, None]
        self._new_h = True

    def set_output_weights(self, weights: np.ndarray | None) -> None:
        """Multiply the output weights per horizon step: ``weights`` (ny, p) of factors, or None
        for the spec's uniform weights.  Rebuilds ``M`` (used, e.g., to weigh the predicted
        position at a gate's pass time)."""
        if weights is None:
            if self._q_scaled:
                self._q = self._q_base.copy()
                self._q_scaled = False
                self._rebuild_q()
            return
        q = self._q_base * np.asarray(weights, dtype=float).reshape(-1)
        if self._q_scaled and np.array_equal(q, self._q):
            return
        self._q = q
        self._q_scaled = True
        self._rebuild_q()

    def _rebuild_q(self) -> None:
        self._htqh_unit = self._h_unit.T @ (self._q[:, None] * self._h_unit)
        self._htq_unit = self._h_unit.T * self._q[None, :]
        self._apply_gain()

    def set_input_gain(self, gain: np.ndarray) -> None:
        """Scale ``B0``'s columns by ``gain`` (m,) for the following steps (no-op if unchanged)."""
        gain = np.asarray(gain, dtype=float)
        if not np.array_equal(gain, self._gain):
            self._gain = gain.copy()
            self._apply_gain()

    def set_bounds(self, u_min: np.ndarray, u_max: np.ndarray, du_min: np.ndarray, du_max: np.ndarray) -> None:
        """Input and increment bounds, float arrays (m,), for the following steps."""
        self.u_min, self.u_max, self.du_min, self.du_max = u_min, u_max, du_min, du_max
        rep = self._rep
        self._du_lo, self._du_hi = self.du_min[rep], self.du_max[rep]
        steps = np.repeat(np.arange(1, self.spec.nu + 1), self.m)
        self._reach_lo, self._reach_hi = steps * self._du_lo, steps * self._du_hi

    def reset(self, x: np.ndarray, u: np.ndarray) -> None:
        """Start from state ``x`` with previous input ``u`` (so that ``dx(k) = 0``)."""
        self.x_prev = np.asarray(x, dtype=float).copy()
        self.u_prev = np.asarray(u, dtype=float).copy()

    # ------------------------------------------------------------------ solve
    def augmented_state(self, x: np.ndarray) -> np.ndarray:
        """``[x(k) - x(k-1); C0 x(k)]`` (eq. 5), or ``[x(k); u(k-1)]`` in the positional form."""
        if self.incremental:
            return np.concatenate([x - self.x_prev, self.c0 @ x])
        return np.concatenate([x, self.u_prev])

    def qp_terms(self, x: np.ndarray, reference: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(M, F)`` of eq. (6) for state ``x`` and reference ``(p,)`` or ``(ny, p)``."""
        r = np.asarray(reference, dtype=float)
        rs = r[self._ref_rep] if r.ndim == 1 else r.reshape(-1)
        xa = self.augmented_state(x)
        f = -2.0 * self._htq @ (rs - self.P @ xa)
        return self.M, f

    def step(self, x: np.ndarray, reference: np.ndarray) -> MpcStep:
        """Solve the QP, apply the first move, remember ``u(k)`` and ``x(k)``.

        Never raises on a failed QP: it applies the unconstrained optimum's first move projected
        on the increment and input bounds and flags ``fallback``.
        """
        x = np.asarray(x, dtype=float)
        m_mat, f = self.qp_terms(x, reference)
        nu, m = self.spec.nu, self.m
        rep = self._rep
        # input bounds that moved past u(k-1) faster than the increments can follow would make the
        # QP infeasible: each step's input bound is relaxed to what the increments can reach
        u_hi = np.maximum((self.u_max - self.u_prev)[rep], self._reach_lo)
        u_lo = np.minimum((self.u_min - self.u_prev)[rep], self._reach_hi)
        upper = np.concatenate([self._du_hi, u_hi])
        lower = np.concatenate([self._du_lo, u_lo])
        sol = self.backend.solve(f, upper, lower, m_mat if self._new_h else None)
        self._new_h = False
        fallback = not (sol.ok and np.all(np.isfinite(sol.z)))
        if fallback:
            try:
                z = -np.linalg.solve(m_mat, f)
            except np.linalg.LinAlgError:
                z = np.zeros(nu * m)
            if not np.all(np.isfinite(z)):
                z = np.zeros(nu * m)
            du = np.clip(z[:m], self.du_min, self.du_max)
        else:
            du = sol.z[:m]
        u = np.minimum(np.maximum(self.u_prev + du, self.u_min), self.u_max)
        du = u - self.u_prev
        self.u_prev = u
        self.x_prev = x.copy()
        return MpcStep(u, du, fallback, sol.status, sol.iterations)
