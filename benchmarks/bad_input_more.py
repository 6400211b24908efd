"""More cases of :mod:`bad_input` (the catalogue's second half): a plant's arm beyond its range,
a real-time flight's start, TOGT fields dropped silently, vehicle fields without a physical
bound, doubled byte-order marks, a sweep's parts and its manifest."""

from __future__ import annotations

import subprocess
from collections.abc import Callable
from pathlib import Path

import numpy as np
from bad_input import Case
from bad_input_cases import SWEEP, TOGT, _copy_fixture, _rigid_plant_arm, _scenario

BOM = b"\xef\xbb\xbf"
BALL = "g1: {type: SingleBall, position: [2.0, 0.0, 1.0], radius: 0.5}"
RECT = "g1: {type: RectanglePrisma, position: [2.0, 0.0, 1.0], rpy: [0, 0, 0], width: 1, height: 1"


def _says(*words: str) -> Callable[[Path, subprocess.CompletedProcess], str | None]:
    """The refusal must name these (the field, the value, the file): else it is unhelpful."""

    def check(work: Path, res: subprocess.CompletedProcess) -> str | None:
        text = " ".join(res.stderr.split())
        missing = [w for w in words if w not in text]
        return f"the message does not name {', '.join(missing)}: {text[-160:]}" if missing else None

    return check


def _short_plant_arm(work: Path, res: subprocess.CompletedProcess) -> str | None:
    if "held its arm at the end of its range" not in res.stderr:
        return "no report that the plant's servo saturated at its arm range"
    data = np.genfromtxt(work / "f" / "flight.csv", delimiter=",", names=True, dtype=float)
    if data["arm_length"].max() > 0.16 + 1e-3:
        return f"flight.csv records arm {data['arm_length'].max():.4f} m, beyond the plant's 0.16 m"
    return None


def _sweep_folder_with_a_users_part(case_id: str | None) -> Callable[[Path], None]:
    """This sweep's own folder, stopped before its first case, and a file of the user's in its
    ``parts/`` (at the case's part with ``case_id``, else the case files' ``mine.parquet``)."""

    def setup(work: Path) -> None:
        from morphquad.outputs import record_files

        out = work / "o"
        (out / "parts").mkdir(parents=True, exist_ok=True)
        (out / "sweep.toml").write_text(SWEEP)
        record_files(out, [out / "sweep.toml"])
        if case_id is not None:
            (out / "parts" / f"{case_id}.parquet").write_bytes(b"the user's own results")

    return setup


def more_cases(fixtures: dict[str, Path]) -> list[Case]:
    """The second half of the catalogue (module docstring)."""
    from morphquad.sweep.spec import parse_sweep

    plan_dir = fixtures["plan"]
    cases: list[Case] = []
    add = cases.append

    k = "plan-file"
    add(
        Case(
            k,
            "a morphing plan flown on a morphing plant whose arm ends at 0.16 m: its servo saturates, reported",
            ["track", "p", "--plant-vehicle", "short.toml", "--sensors", "ideal", "--out", "f"],
            "ok|3",
            files={"short.toml": 'base = "morphing"\nname = "short"\narm_length_max_m = 0.16\n'},
            setup=_copy_fixture(plan_dir, "p"),
            check=_short_plant_arm,
            timeout=400,
        )
    )
    add(
        Case(
            k,
            "fly (lock-step) a morphing plan on a rigid simulated vehicle: it starts and flies with the plant's arm",
            ["fly", "p", "--sim-vehicle", "--lockstep", "--plant-vehicle", "cpc", "--out", "f"],
            "ok|3",
            setup=_copy_fixture(plan_dir, "p"),
            check=_rigid_plant_arm,
            timeout=600,
        )
    )
    add(Case(k, "fly --plant-vehicle without --sim-vehicle", ["fly", "p", "--plant-vehicle", "cpc"]))

    k = "yaml"
    for name, gate, words in (
        ("midpoints: 2.7 on a gate without length", RECT + ", midpoints: 2.7}", ("midpoints", "2.7")),
        ("midpoints: 2 on a gate without length", RECT + ", midpoints: 2}", ("midpoints = 2", "length")),
        ("a SingleBall with a length", BALL[:-1] + ", length: 2.0}", ("length is not a SingleBall field",)),
        ("a negative margin", BALL[:-1] + ", margin: -0.4}", ("margin = -0.4",)),
        ("a margin wider than the gate", RECT + ", marginW: 1.5}", ("width - marginW = -0.5 m",)),
        ("a gate name of 200 characters", BALL[:-1] + ", name: " + "n" * 200 + "}", ("at most 60 characters",)),
    ):
        add(
            Case(
                k,
                f"TOGT {name}",
                ["import-togt", "r.yaml", "-o", "r.toml"],
                files={"r.yaml": TOGT.replace(BALL, gate)},
                check=_says(*words, "r.yaml"),
            )
        )

    k = "vehicle"
    for line, limit in (
        ("drag_coeff_per_s = 1e300", "10"),
        ("translational_lift_n_per_mps2 = 1e300", "8.338"),
        ("drag_quadratic_per_m = 1e300", "10"),
        ("rotor_inertia_kgm2 = 1e300", "1"),
        ("motor_time_constant_s = 1e300", "0.5"),
        ("frame_margin_m = 1e300", "10"),
        ("[arm]\nservo_rate_max_radps = 1e300", "1000"),
        ("[arm.dynamics]\nb_per_s2 = -1e300", "-1000000"),
    ):
        field = line.split()[-3]
        add(
            Case(
                k,
                f"plan with {line.replace(chr(10), ' ')}",
                ["plan", "paper-fig2-a", "--vehicle", "v.toml", "--fast", "--json"],
                files={"v.toml": f'base = "morphing"\n{line}\n'},
                check=_says(field, "e+300", limit, "v.toml"),
            )
        )

    k = "bom-and-flags"
    vehicle = b'base = "morphing"\n'
    for name, raw, words in (
        ("a vehicle with two UTF-8 BOMs", BOM + BOM + vehicle, ("two UTF-8 byte-order marks",)),
        ("a vehicle with a BOM inside (two files joined)", BOM + vehicle + BOM + b"mass_kg = 0.9\n", ("line 2",)),
    ):
        add(Case(k, name, ["vehicle", "show", "v.toml"], files={"v.toml": raw}, check=_says(*words, "v.toml")))
    add(
        Case(
            k,
            "a scenario with two UTF-8 BOMs",
            ["plan", "s.toml", "--fast"],
            files={"s.toml": BOM + BOM + _scenario().encode()},
            check=_says("two UTF-8 byte-order marks", "s.toml"),
        )
    )
    add(
        Case(
            k,
            "a TOGT race with two UTF-8 BOMs",
            ["import-togt", "r.yaml", "-o", "r.toml"],
            files={"r.yaml": BOM + BOM + TOGT.encode()},
            check=_says("two UTF-8 byte-order marks", "r.yaml"),
        )
    )

    k = "sweeps"
    case_id = parse_sweep(SWEEP, "w.toml").cases()[0].case_id
    add(
        Case(
            k,
            "a sweep's own folder with a user's file at a case's part: refused, kept",
            ["sweep", "w.toml", "--out", "o", "--workers", "1"],
            files={"w.toml": SWEEP},
            setup=_sweep_folder_with_a_users_part(case_id),
            protect=(f"o/parts/{case_id}.parquet",),
            check=_says(f"parts/{case_id}.parquet", "did not write"),
        )
    )
    add(
        Case(
            k,
            "a sweep resumed beside a user's Parquet file in parts/: neither read nor touched",
            ["sweep", "w.toml", "--out", "o", "--workers", "1", "--json"],
            "ok",
            files={"w.toml": SWEEP, "o/parts/mine.parquet": b"PAR1 mine"},
            setup=_sweep_folder_with_a_users_part(None),
            protect=("o/parts/mine.parquet",),
            check=_resumed_without_mine,
            timeout=400,
        )
    )
    return cases


def _resumed_without_mine(work: Path, res: subprocess.CompletedProcess) -> str | None:
    import json

    from morphquad.outputs import read_manifest

    try:
        ran = json.loads(res.stdout)["ran"]
    except (ValueError, KeyError):
        return f"no JSON answer: {res.stdout[-120:]}"
    manifest = read_manifest(work / "o") or {}
    if ran != 1:
        return f"ran {ran} cases, not the sweep's 1 (the user's file taken for a finished case?)"
    if "parts/mine.parquet" in manifest or not any(rel.startswith("parts/") for rel in manifest):
        return "the manifest does not hold exactly the sweep's own parts"
    return None
