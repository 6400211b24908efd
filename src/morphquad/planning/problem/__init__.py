"""What the planner's optimiser solves, set up in Python: the crossings (``gates``), the
constraints (``constraints``), the cost of one piece structure (``trajectory_problem``), the
starting points (``guess``), the checks before solving (``validate``) and the dense verdict after
it (``check``).  Imports ``kernels/``, never ``solve/``.
"""
