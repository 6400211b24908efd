"""State and disturbance estimation from the simulated sensors (between ``sim`` and ``control``)."""

from morphquad._lazy import attach

__getattr__, __dir__, __all__ = attach(
    __name__,
    {
        "EstimatorOptions": "morphquad.estimation.estimator",
        "StateEstimate": "morphquad.estimation.estimator",
        "StateEstimator": "morphquad.estimation.estimator",
        "TruthEstimator": "morphquad.estimation.estimator",
    },
)
