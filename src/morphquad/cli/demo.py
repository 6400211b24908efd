"""``morphquad demo``: the main job on built-in defaults."""

from __future__ import annotations

import dataclasses
import time
from pathlib import Path

import typer
from rich.table import Table

from morphquad.cli.common import stdout, user_errors
from morphquad.flatness import FigureEight, flat_state
from morphquad.io_utils import atomic_write_text, to_json
from morphquad.model.presets import get_preset
from morphquad.report.feedforward import plot_feedforward, summarize_feedforward
from morphquad.sim import FeedForwardController, Simulator


def demo(out: Path = typer.Option(Path("morphquad-demo"), "--out", help="output folder")) -> None:
    """Fly a 2 s morphing figure-eight open loop on the flatness feed-forward and report."""
    with user_errors():
        vehicle = get_preset("morphing")
        traj = FigureEight()
        t0 = time.perf_counter()
        st = flat_state(vehicle, traj.sample([0.0]))
        log = Simulator(vehicle).run(FeedForwardController(vehicle, traj), traj.duration_s, st.plant_state(0))
        wall = time.perf_counter() - t0
        ref = traj.sample(log.time_s)
        summary = summarize_feedforward(log, ref)
        out.mkdir(parents=True, exist_ok=True)
        fig = plot_feedforward(log, ref, vehicle, out / "feedforward.png")
        log.save_npz(out / "flight.npz")
        data = {"vehicle": vehicle.name, "trajectory": dataclasses.asdict(traj),
                "summary": dataclasses.asdict(summary), "wall_time_s": wall}
        atomic_write_text(out / "summary.json", to_json(data) + "\n")
    t = Table(title="open-loop feed-forward figure-eight (flatness -> rotor speeds + servo -> simulator)")
    t.add_column("quantity"), t.add_column("value", justify="right")
    t.add_row("duration", f"{summary.duration_s:.2f} s")
    t.add_row("peak speed", f"{summary.peak_speed_mps:.2f} m/s")
    t.add_row("max position error, first 1 s", f"{summary.position_max_error_1s_m * 1e3:.3f} mm")
    t.add_row("max position error, whole flight", f"{summary.position_max_error_m * 1e3:.3f} mm")
    t.add_row("max arm-length error", f"{summary.arm_length_max_error_m * 1e3:.4f} mm")
    t.add_row("rotor commands", f"{summary.rotor_speed_min_radps:.0f} .. {summary.rotor_speed_max_radps:.0f} rad/s")
    t.add_row("simulation wall time", f"{wall:.2f} s")
    stdout.print(t)
    stdout.print(f"figure: {fig}\nsummary: {out / 'summary.json'}\nlog: {out / 'flight.npz'}", highlight=False)
