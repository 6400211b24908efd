"""QP backend (explicit, qpsolvers-style): DAQP with a reused workspace.

Problem: ``min 1/2 z^T M z + f^T z`` s.t. ``lo_b <= z <= hi_b`` (simple bounds) and
``lo <= A z <= hi``.
"""

from __future__ import annotations

from dataclasses import dataclass

import daqp
import numpy as np

from morphquad.errors import SolveError


@dataclass(frozen=True)
class QpSolution:
    """Result of one QP solve.

    Attributes
    ----------
    z : ndarray (n,)
    status : int        DAQP exit flag (>= 1 solved; < 0 failed, e.g. -1 infeasible)
    iterations : int
    """

    z: np.ndarray
    status: int
    iterations: int

    @property
    def ok(self) -> bool:
        """True when DAQP reported a solution."""
        return self.status >= 1


class DaqpBackend:
    """DAQP workspace set up once, updated each step (no re-allocation).

    Parameters
    ----------
    hessian : (n, n)
    constraint_matrix : (m, n)
    """

    def __init__(self, hessian: np.ndarray, constraint_matrix: np.ndarray):
        self.n = hessian.shape[0]
        self.m = constraint_matrix.shape[0]
        self._model = daqp.Model()
        big = np.full(self.n + self.m, 1e9)
        flag = self._model.setup(
            np.ascontiguousarray(hessian, dtype=float),
            np.zeros(self.n),
            np.ascontiguousarray(constraint_matrix, dtype=float),
            big,
            -big,
        )
        flag = flag[0] if isinstance(flag, tuple) else flag
        if flag < 0:
            raise SolveError(f"DAQP setup failed (exit flag {flag}); is the Hessian positive definite?")

    def solve(
        self, gradient: np.ndarray, upper: np.ndarray, lower: np.ndarray, hessian: np.ndarray | None = None
    ) -> QpSolution:
        """Solve with new linear term and bounds (and optionally a new Hessian).

        ``upper``/``lower`` hold the n simple bounds first, then the m constraint bounds.
        """
        if hessian is not None:
            self._model.update(H=np.ascontiguousarray(hessian), f=gradient, bupper=upper, blower=lower)
        else:
            self._model.update(f=gradient, bupper=upper, blower=lower)
        z, _, flag, info = self._model.solve()
        return QpSolution(np.array(z, dtype=float), int(flag), int(info.get("iterations", 0)))
