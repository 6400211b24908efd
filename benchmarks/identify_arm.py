"""``identify arm`` on irregularly sampled logs: time and accuracy of the eq. (4) fit.

A synthetic log of the morphing preset's arm (a = -27 1/s, b = -225 1/s^2, c, d from the preset)
is simulated independently of the identifier (``scipy.integrate.solve_ivp``, RK45 with tight
tolerances, the servo angle a smooth rate-limited track), sampled at times with +-10 % jitter
around 2 ms (500 Hz) and 0.2 mm of noise, written as CSV, and identified by the command users run
(``morphquad identify arm LOG.csv --json``) in a fresh process.  Reported per size: the whole
command's wall time (median of ``--runs``), the coefficients' relative errors, R^2 and whether
the command printed any warning.

    python benchmarks/identify_arm.py [--sizes 3000,20000] [--runs 3]
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from _results import Run, col

TARGETS_M = (0.20, 0.12, 0.17, 0.11, 0.19, 0.14, 0.16, 0.13)


def synthetic_log(n: int, *, jitter: float = 0.1, dt_s: float = 0.002, noise_m: float = 2e-4, seed: int = 0):
    """``(t, servo_angle, arm_length, truth)`` of an irregularly sampled arm log (module docstring)."""
    from scipy.integrate import solve_ivp

    from morphquad.model import get_preset

    arm = get_preset("morphing").arm
    dyn = arm.dynamics
    rng = np.random.default_rng(seed)
    t = np.cumsum(dt_s * (1.0 + rng.uniform(-jitter, jitter, n)))
    t -= t[0]
    want = arm.geometry.servo_angle_rad(np.asarray(TARGETS_M))
    period = 1.0

    def servo(time_s):  # a smooth step toward each target (0.3 s rise), like a rate-limited servo
        k = np.floor(np.asarray(time_s) / period).astype(int)
        frac = np.clip((np.asarray(time_s) - k * period) / 0.3, 0.0, 1.0)
        s = frac * frac * (3 - 2 * frac)
        return want[(k - 1) % len(want)] + (want[k % len(want)] - want[(k - 1) % len(want)]) * s

    def rhs(time_s, x):
        return [x[1], float(dyn.acceleration(x[0], x[1], servo(time_s)))]

    l0 = float(dyn.static_arm_length_m(servo(0.0)))
    sol = solve_ivp(rhs, (0.0, float(t[-1])), [l0, 0.0], t_eval=t, rtol=1e-10, atol=1e-12, max_step=0.002)
    ell = sol.y[0] + rng.normal(0.0, noise_m, n)
    return t, servo(t), ell, dyn


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", default="3000,20000")
    ap.add_argument("--runs", type=int, default=3)
    args = ap.parse_args()
    run = Run("identify_arm", "identify arm on logs with +-10 % timestamp jitter", __doc__)
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for n in (int(x) for x in args.sizes.split(",")):
            t, alpha, ell, dyn = synthetic_log(n)
            f = Path(tmp) / f"arm{n}.csv"
            np.savetxt(
                f, np.column_stack([t, alpha, ell]), delimiter=",", header="t,servo_angle,arm_length", comments=""
            )
            times, out = [], None
            for _ in range(args.runs):
                t0 = time.perf_counter()
                out = subprocess.run(
                    [sys.executable, "-m", "morphquad.cli.main", "identify", "arm", str(f), "--json"],
                    capture_output=True,
                    text=True,
                    timeout=600,
                )
                times.append(time.perf_counter() - t0)
            assert out is not None
            if out.returncode != 0:
                raise SystemExit(f"identify failed on {n} samples: {out.stderr}")
            fit = json.loads(out.stdout)["fitted"]
            truth = {
                "a_per_s": dyn.a_per_s,
                "b_per_s2": dyn.b_per_s2,
                "c_m_per_rad_s2": dyn.c_m_per_rad_s2,
                "d_m_per_s2": dyn.d_m_per_s2,
            }
            err = {k: abs(fit[k] / v - 1.0) for k, v in truth.items()}
            rows.append(
                {
                    "samples": n,
                    "wall_s": statistics.median(times),
                    "worst_rel_error": max(err.values()),
                    **{f"err_{k}": e for k, e in err.items()},
                    "r_squared": json.loads(out.stdout)["r_squared"],
                    "warnings": sum("warning" in line.lower() for line in out.stderr.splitlines()),
                }
            )
    run.table(
        "identify arm LOG.csv --json, whole command (median of runs); relative errors of (a, b, c, d)",
        [
            col("samples"),
            col("wall_s", "wall (s)", ".2f"),
            col("err_a_per_s", "a err", ".2%"),
            col("err_b_per_s2", "b err", ".2%"),
            col("err_c_m_per_rad_s2", "c err", ".2%"),
            col("err_d_m_per_s2", "d err", ".2%"),
            col("r_squared", "R^2", ".5f"),
            col("warnings", "warning lines"),
        ],
        rows,
    )
    run.print()
    run.write()


if __name__ == "__main__":
    main()
