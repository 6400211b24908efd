"""The optimiser (``lbfgs``) and the planner that runs the stages on the problems of
``problem/`` (``planner``)."""
