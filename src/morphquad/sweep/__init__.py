"""Studies over many cases on Dask distributed, results in Parquet (``morphquad sweep``)."""

from morphquad._lazy import attach

__getattr__, __dir__, __all__ = attach(
    __name__,
    {
        "Case": "morphquad.sweep.spec",
        "SweepSpec": "morphquad.sweep.spec",
        "SweepRun": "morphquad.sweep.runner",
        "load_sweep": "morphquad.sweep.loading",
        "builtin_sweeps": "morphquad.sweep.loading",
        "read_results": "morphquad.sweep.results",
        "run_case": "morphquad.sweep.cases",
        "run_sweep": "morphquad.sweep.runner",
    },
)
