"""The planner's compiled cost (numba, ``cache=True``), pure functions of arrays.

``sampling`` (the pieces at the quadrature nodes and back), ``penalty`` (eq. 15's terms),
``maps`` (time map, eq. 11's ball map, the polygon map), ``minco`` (the banded MINCO solve and its
adjoint), ``fused`` (the per-piece cost and gradient over the threads), ``assembly`` (decision
vector -> cost and gradient in one call) and ``threads`` (the thread count of that call).
Nothing here imports ``problem/`` or ``solve/``.
"""
