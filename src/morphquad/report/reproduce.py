"""``morphquad reproduce``: the paper's experiments side by side with ours, as a report.

Sections: Fig. 2 (single-stage morphing vs rigid), Fig. 3 (seven-stage plan, with the paper's
limits and with the controller's), Figs. 4-5 (tracking in our simulator and in RotorPy, paper
controller vs improved), peers (Split-S with the ``cpc`` vehicle vs TOGT and CPC), and every
limit and assumption the numbers rest on.  The point-mass bound and RotorPy rows appear when the
optional extras are installed (otherwise the report says so).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from morphquad.control import ControllerOptions
from morphquad.flight import FlightOptions, fly_plan, plan_for_tracking
from morphquad.io_utils import atomic_write_text
from morphquad.model.presets import get_preset
from morphquad.planning import Planner, PlannerOptions
from morphquad.planning.reference import BoundOptions, point_mass_bound, reference_available
from morphquad.report.document import Document
from morphquad.report.figures import new_figure, save_figure, styled
from morphquad.report.flight_report import plot_flight
from morphquad.report.plan_report import plot_plan
from morphquad.scenarios import load_scenario
from morphquad.sim.rotorpy_plant import rotorpy_available

PAPER_FIG2 = {"paper-fig2-a": (14.39, 19.77), "paper-fig2-b": (5.08, 2.23), "paper-fig2-c": (0.2, 0.08)}
PAPER_FIG3 = {"length_m": 92.2068, "time_s": 10.0168, "arm_min_m": 0.11, "arm_max_m": 0.20}
PEERS = {
    "TOGT one-shot": (22.0, "97 ms, C++"),
    "TOGT two-stage": (17.92, "6-7 s, C++"),
    "CPC": (17.56, "minutes, CasADi/IPOPT (reported)"),
    "GCOPTER-style MINCO": (20.5, "34-41 ms, C++"),
}


@dataclass(frozen=True, kw_only=True)
class ReproduceOptions:
    """Options of :func:`reproduce`.

    Parameters
    ----------
    two_stage : bool
        Refined plans (default True); False: one-shot plans.  The one-shot columns and rows
        (Fig. 2's reductions, the peers' "one-shot" row) are one-shot plans either way, and the
        peers' "two-stage" row a refined plan.
    rotorpy : bool or None
        Fly in RotorPy too (None: when installed).
    bound : bool or None
        Compute point-mass bounds (None: when CasADi is installed).
    seed : int
        Disturbance seed of the flights (default 0).
    """

    two_stage: bool = True
    rotorpy: bool | None = None
    bound: bool | None = None
    seed: int = 0


def _pct(a: float, b: float) -> float:
    return 100.0 * (a - b) / a


def _fmt(x, nd=3):
    return "-" if x is None else f"{x:.{nd}f}"


@dataclass(frozen=True)
class _Run:
    """What every section of one report shares."""

    options: ReproduceOptions
    out: Path
    use_bound: bool
    use_rotorpy: bool
    tick: Callable[[str], None]

    def plan(self, scenario, vehicle, *, rigid: bool = False, refined: bool | None = None):
        """A plan with the report's stages (``refined=None``), or refined / one-shot as asked."""
        two = self.options.two_stage if refined is None else refined
        return Planner(PlannerOptions(rigid=rigid, two_stage=two)).plan(scenario, vehicle)

    def bound(self, scenario, vehicle, limits=None, rigid: bool = False) -> float | None:
        """The point-mass lower bound (None: not computed or not solved)."""
        if not self.use_bound:
            return None
        b = point_mass_bound(scenario, vehicle, limits, BoundOptions(rigid=rigid))
        return b.lap_time_s if b.success else None


@styled
def reproduce(out_dir: str | Path, options: ReproduceOptions | None = None, on_progress=None) -> Path:
    """Run everything and write ``report.md``, ``report.html`` and the figures into ``out_dir``.

    Sections (module docstring): Fig. 2, Fig. 3, Figs. 4-5, peers, limits and assumptions.
    ``on_progress(message, fraction)`` is called after each step.
    """
    opts = options or ReproduceOptions()
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    use_bound = reference_available() if opts.bound is None else opts.bound
    use_rotorpy = rotorpy_available() if opts.rotorpy is None else opts.rotorpy
    steps = 9 + (2 if use_rotorpy else 0)
    done = [0]

    def tick(msg: str) -> None:
        done[0] += 1
        if on_progress is not None:
            on_progress(msg, min(done[0] / steps, 1.0))

    run = _Run(opts, out, use_bound, use_rotorpy, tick)
    morph, cpc = get_preset("morphing"), get_preset("cpc")
    doc = Document("morphquad: the paper's experiments reproduced")
    _introduction(doc, run)
    _fig2_section(doc, run, morph)
    p_ctrl = _fig3_section(doc, run, morph)
    _flights_section(doc, run, p_ctrl)
    _peers_section(doc, run, cpc)
    _assumptions_section(doc, (morph, cpc))
    md = out / "report.md"
    atomic_write_text(md, doc.markdown(out))
    atomic_write_text(out / "report.html", doc.html())
    return md


def _introduction(doc: Document, run: _Run) -> None:
    doc.para(
        "Every number below was computed by this run. The paper's values are quoted beside ours; "
        "plans are "
        + (
            "two-stage (coarse, then one piece per 0.5 rad of thrust-axis turn, 3-8 per segment)"
            if run.options.two_stage
            else "one-shot"
        )
        + " unless marked; MINCO s = 4. Point-mass bounds: "
        + (
            "CasADi + IPOPT collocation (a lower bound for any planner with the same limits)."
            if run.use_bound
            else "not computed (install the 'reference' extra)."
        )
    )


def _fig2_section(doc: Document, run: _Run, morph) -> None:
    """Fig. 2: the three single-stage hops, morphing against rigid, with their top views."""
    doc.heading("Fig. 2: single-stage radius transition, morphing vs rigid (TOGT-style)")
    rows = []
    fig, ax = new_figure(1, 3, width_in=13, height_in=4.5)
    for col, name in enumerate(("paper-fig2-a", "paper-fig2-b", "paper-fig2-c")):
        sc = load_scenario(name)
        m, r = run.plan(sc, morph), run.plan(sc, morph, rigid=True)
        m1, r1 = run.plan(sc, morph, refined=False), run.plan(sc, morph, rigid=True, refined=False)
        pl, pt = PAPER_FIG2[name]
        rows.append(
            [
                name,
                f"{m.lap_time_s:.3f}",
                f"{r.lap_time_s:.3f}",
                f"{_pct(r.lap_time_s, m.lap_time_s):.2f}",
                f"{pt:.2f}",
                f"{m.path_length_m:.3f}",
                f"{r.path_length_m:.3f}",
                f"{_pct(r.path_length_m, m.path_length_m):.2f}",
                f"{pl:.2f}",
                f"{_pct(r1.lap_time_s, m1.lap_time_s):.2f} / {_pct(r1.path_length_m, m1.path_length_m):.2f}",
                _fmt(run.bound(sc, morph)),
                str(m.feasible and r.feasible),
            ]
        )
        _top_view(ax[0, col], sc, name, m, r)
        run.tick(name)
    f2 = save_figure(fig, run.out / "fig2_top_views.png")
    doc.table(
        [
            "scenario",
            "lap morph (s)",
            "lap rigid (s)",
            "time red. (%)",
            "paper (%)",
            "length morph (m)",
            "length rigid (m)",
            "length red. (%)",
            "paper (%)",
            "one-shot red. time/length (%)",
            "point-mass bound morph (s)",
            "feasible",
        ],
        rows,
    )
    doc.image(f2, "Fig. 2: top views, morphing (blue) vs rigid (green), hole of radius 0.3 m (orange)")
    doc.para(
        "The gain shrinks from (a) to (c) as in the paper. These hops are short (0.4-1.5 m) and the "
        "rotor floor (3093 rpm = 0.86 x hover thrust per rotor) makes them rotation-limited, so the "
        "point-mass bound is far below any flyable plan."
    )


def _top_view(a, sc, name: str, morphing_plan, rigid_plan) -> None:
    for res, style, lab in ((morphing_plan, "b-", "morphing (ours)"), (rigid_plan, "g--", "rigid l = 0.2 m")):
        p = res.trajectory.position_at(np.linspace(0, res.lap_time_s, 400))
        a.plot(p[:, 0], p[:, 1], style, label=lab)
    w = sc.waypoints[0]
    th = np.linspace(0, 2 * np.pi, 80)
    a.plot(w.center_m[0] + w.radius_m * np.cos(th), w.center_m[1] + w.radius_m * np.sin(th), color="tab:orange")
    a.set_title(name), a.axis("equal"), a.set_xlabel("x [m]"), a.set_ylabel("y [m]"), a.legend(fontsize=7)


def _fig3_row(label: str, limits: str, plan, bound: float | None) -> list[str]:
    return [
        label,
        limits,
        f"{plan.lap_time_s:.3f}",
        f"{plan.path_length_m:.2f}",
        f"{plan.arm_length_min_m:.3f}-{plan.arm_length_max_m:.3f}",
        _fmt(bound),
        _fmt(None if bound is None else 100 * (plan.lap_time_s / bound - 1), 1),
        str(plan.feasible),
        f"{1e3 * plan.wall_time_s:.0f}",
    ]


def _fig3_section(doc: Document, run: _Run, morph):
    """Fig. 3: the seven-stage corridor with the vehicle's limits and with the controller's;
    returns the trackable plan (flown in the next section)."""
    doc.heading("Fig. 3: seven-stage radius transition")
    sc7 = load_scenario("paper-fig3-seven-stage")
    p_paper = run.plan(sc7, morph)
    run.tick("seven-stage, paper limits")
    p_ctrl = plan_for_tracking(sc7, morph, ControllerOptions())
    run.tick("seven-stage, controller limits")
    paper = ["paper", "vehicle (rotor range via J(l) and allocation, servo)"]
    paper += [f"{PAPER_FIG3['time_s']:.4f}", f"{PAPER_FIG3['length_m']:.4f}", "0.11-0.20", "-", "-", "-", "-"]
    doc.table(
        ["plan", "limits", "lap (s)", "length (m)", "arm range (m)", "point-mass bound (s)", "gap (%)"]
        + ["feasible", "wall (ms)"],
        [
            paper,
            _fig3_row("ours", p_paper.limits.describe(), p_paper, run.bound(sc7, morph)),
            _fig3_row(
                "ours, trackable",
                p_ctrl.limits.describe() + ", 5 % rotor margin",
                p_ctrl,
                run.bound(sc7, morph, p_ctrl.limits),
            ),
        ],
    )
    for pth in plot_plan(p_paper, run.out, prefix="fig3_"):
        doc.image(pth, f"Fig. 3 ({pth.stem[5:]}): seven-stage plan with the vehicle's limits")
    doc.table(
        ["gate", "hole (m)", "arm at gate (m)", "clearance (mm)", "ball radius used (%)"],
        [
            [
                w.index + 1,
                f"{w.radius_m:.2f}",
                f"{w.arm_length_m:.4f}",
                f"{1e3 * w.clearance_m:.2f}",
                f"{100 * w.radius_used_fraction:.0f}",
            ]
            for w in p_paper.waypoints
        ],
    )
    doc.para(
        "The paper's 10.0168 s needs tilts far beyond the +-pi/5 its MPC allows (SPEC-NOTES): with the "
        "controller's limits the corridor takes longer, and that is the plan we fly."
    )
    return p_ctrl


FLIGHT_COLUMNS = [
    "plant",
    "controller",
    "pos RMSE (cm)",
    "max err (cm)",
    "att RMSE (rad)",
    "arm RMSE (mm)",
    "rotor sat. (%)",
    "QP fallbacks",
    "gates passed",
    "min flown clearance (mm)",
    "outer+inner step median/p99 (us)",
    "x real time",
]


def _flight_row(plant: str, kind: str, res) -> list[str]:
    m = res.metrics
    return [
        plant,
        kind,
        f"{100 * m.position_rmse_m:.2f}",
        f"{100 * m.position_max_error_m:.2f}",
        f"{m.attitude_rmse_rad:.4f}",
        f"{1e3 * m.arm_length_rmse_m:.3f}",
        f"{100 * m.rotor_saturation_fraction:.1f}",
        str(m.qp_fallbacks),
        f"{sum(g.clearance_m > 0 for g in m.gates)}/{len(m.gates)}",
        f"{1e3 * min(g.clearance_m for g in m.gates):.2f}",
        f"{m.controller_step_us['median']:.0f} / {m.controller_step_us['p99']:.0f}",
        f"{m.flight_time_s / m.sim_wall_time_s:.1f}",
    ]


def _flights_section(doc: Document, run: _Run, p_ctrl) -> None:
    """Figs. 4-5: the trackable plan flown by both controllers (and in RotorPy when installed)."""
    doc.heading("Figs. 4-5: dual-loop MPC tracking the trackable seven-stage plan")
    seed = run.options.seed
    flights = []
    for kind in ("paper", "improved"):
        flights.append(
            ("morphquad", kind, fly_plan(p_ctrl, FlightOptions(controller=ControllerOptions(kind=kind), seed=seed)))
        )
        run.tick(f"flight {kind}")
    if run.use_rotorpy:
        for plant in ("rotorpy", "rotorpy-aero"):
            flights.append((plant, "improved", fly_plan(p_ctrl, FlightOptions(plant=plant, seed=seed))))
            run.tick(f"flight {plant}")
    doc.table(FLIGHT_COLUMNS, [_flight_row(plant, kind, res) for plant, kind, res in flights])
    if not run.use_rotorpy:
        doc.para("RotorPy rows: not run (install the 'rotorpy' extra).")
    doc.para(
        "Paper controller: small-angle outer model with the constant reference r(k) over the horizon and "
        "a median filter, as published. Improved: outer MPC on the acceleration deviation from the plan "
        "(feed-forward) with exact thrust-vector inversion, attitude preview, and the motor lag in the "
        "inner model. Initial deviation (5, -5, 5) cm; disturbance uniform on [0, 0.01] m/s^2 per axis."
    )
    best = flights[1][2]
    for pth in plot_flight(best, run.out, prefix="fig45_"):
        doc.image(pth, f"Figs. 4-5 ({pth.stem[6:]}): improved controller, our simulator")
    from morphquad.report.interactive import write_interactive_html

    write_interactive_html(run.out / "interactive_3d.html", best.plan, best)
    doc.link(
        "Interactive 3-D view of this flight (gates, plan coloured by arm length, flown path, the frame along "
        "the flight; self-contained, works offline):",
        "interactive_3d.html",
        "interactive_3d.html",
    )
    run.tick("flight figures")


def _peer_row(label: str, plan) -> list[str]:
    return [
        label,
        f"{plan.lap_time_s:.3f}",
        f"{1e3 * plan.wall_time_s:.0f} ms, Python",
        str(plan.feasible),
        f"{max(c.relative_excess for c in plan.checks):+.4f}",
    ]


def _peers_section(doc: Document, run: _Run, cpc) -> None:
    """Peers: the CPC Split-S track, rigid ``cpc`` vehicle, one-shot and refined, beside the peers'
    reported laps."""
    doc.heading("Peers: CPC Split-S track, rigid cpc vehicle")
    ss = load_scenario("split-s")
    one = run.plan(ss, cpc, rigid=True, refined=False)
    two = run.plan(ss, cpc, rigid=True, refined=True)
    b_ss = run.bound(ss, cpc, rigid=True)
    run.tick("split-s")
    prow = [_peer_row("morphquad one-shot", one), _peer_row("morphquad two-stage", two)]
    prow += [[k, f"{v[0]:.2f}", v[1], "soft limits" if k.startswith("TOGT") else "-", "-"] for k, v in PEERS.items()]
    if b_ss is not None:
        prow.append(["point-mass bound (ours)", f"{b_ss:.3f}", "IPOPT", "-", "-"])
    doc.table(["planner", "lap (s)", "time", "feasible", "worst relative excess"], prow)
    doc.para(
        "TOGT treats limits softly: on Split-S its refined plan reaches 6.98 N against a 6.879 N rotor "
        "limit and 16.6 rad/s against 15 (SPEC-NOTES). Ours re-checks every plan densely (>= 64 samples "
        "per piece) and calls it feasible only within 0.5 % of every limit."
    )


def _assumptions_section(doc: Document, vehicles) -> None:
    """Every limit and assumption the numbers rest on."""
    doc.heading("Limits and assumptions")
    for v in vehicles:
        doc.para(f"Vehicle '{v.name}': " + "; ".join(v.assumptions))
    doc.para(
        "Planner: minimum time T subject to the dynamic constraints at the trapezoidal quadrature samples "
        "of eq. (15), enforced by a PHR augmented Lagrangian (eq. 15's smoothed L1 is penalty='smoothed-l1'), "
        "0.3 % constraint margin while optimising; waypoint balls of "
        "radius hole - arm(t_i) with a 1 mm clearance margin and r_floor 0.01 m, rotor limits through the "
        "arm-dependent allocation and J(l), servo angle/rate, arm range; yaw held at 0 for the morphing "
        "vehicle, planned for cpc (its 3 rad/s yaw-rate limit)."
    )
    doc.para(
        "Simulator: RK4 at 1 kHz with J(l), J'w, rotor gyroscopic term, 20 ms motor lag, rate-limited "
        "servo. RotorPy: its own rigid body/motor model (solve_ivp) with our morphing wrapper; aero "
        "coefficients are RotorPy's Hummingbird values (assumed)."
    )
