"""The catalogue of :mod:`bad_input`: every kind of bad input and fault of issue 22, several
variants each (``python benchmarks/bad_input.py --list`` prints them)."""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
from collections.abc import Callable
from pathlib import Path

import numpy as np
from bad_input import Case

SCENARIO = """name = "{name}"
vehicle = "{vehicle}"
[start]
position = [0.0, 0.0, 1.0]
[end]
position = [2.0, 0.0, 1.0]
[[waypoints]]
center = [1.0, 0.0, 1.0]
radius = {radius}
"""
TOGT = """initState: {pos: [0.0, 0.0, 1.0]}
endState: {pos: [4.0, 0.0, 1.0]}
orders: [g1]
g1: {type: SingleBall, position: [2.0, 0.0, 1.0], radius: 0.5}
"""
SWEEP = """name = "s"
task = "plan"
[base]
scenario = "paper-fig2-a"
"planner.two_stage" = false
"""


def _scenario(name: str = "t", vehicle: str = "morphing", radius: str = "0.5") -> str:
    return SCENARIO.format(name=name, vehicle=vehicle, radius=radius)


def _deep(depth: int) -> str:
    return "[" * depth + "1" + "]" * depth


def _no_file(name: str) -> Callable[[Path, subprocess.CompletedProcess], str | None]:
    def check(work: Path, res: subprocess.CompletedProcess) -> str | None:
        return f"{name} was written" if (work / name).exists() else None

    return check


def _rigid_plant_arm(work: Path, res: subprocess.CompletedProcess) -> str | None:
    if "is rigid" not in res.stderr:
        return "no warning that the rigid plant ignores the plan's arm"
    data = np.genfromtxt(work / "f" / "flight.csv", delimiter=",", names=True, dtype=float)
    if not np.allclose(data["arm_length"], 0.15):
        return (
            f"flight.csv records arm {data['arm_length'].min():.3f}..{data['arm_length'].max():.3f} m, not cpc's 0.15 m"
        )
    return None


def _copy_fixture(src: Path, dst_name: str) -> Callable[[Path], None]:
    def setup(work: Path) -> None:
        shutil.copytree(src, work / dst_name, symlinks=True)

    return setup


def _arm_csv(t, alpha, ell) -> str:
    return "t,servo_angle,arm_length\n" + "".join(
        f"{a:.17g},{b:.17g},{c:.17g}\n" for a, b, c in zip(t, alpha, ell, strict=True)
    )


def _drag_csv(q_zero: bool = False) -> str:
    n = 400
    t = np.arange(n) * 0.01
    rows = np.column_stack(
        [t, np.linspace(0, 5, n), np.zeros((n, 2)), np.zeros((n, 4)) if q_zero else np.tile([1, 0, 0, 0], (n, 1))]
    )
    rows = np.column_stack([rows, np.full((n, 4), 2.0846)])
    head = "t,v_x,v_y,v_z,q_w,q_x,q_y,q_z,u_1,u_2,u_3,u_4\n"
    return head + "".join(",".join(f"{x:.10g}" for x in r) + "\n" for r in rows)


def _jittered(n: int, seed: int = 0):
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    from identify_arm import synthetic_log

    return synthetic_log(n, seed=seed)


def _fits_truth(tol: float, truth) -> Callable[[Path, subprocess.CompletedProcess], str | None]:
    def check(work: Path, res: subprocess.CompletedProcess) -> str | None:
        if res.returncode != 0:
            return None
        got = json.loads(res.stdout)["fitted"]
        for k in ("a_per_s", "b_per_s2", "c_m_per_rad_s2", "d_m_per_s2"):
            if abs(got[k] / getattr(truth, k) - 1) > tol:
                return f"{k} = {got[k]:.5g}, truth {getattr(truth, k):.5g}"
        return None

    return check


def catalogue(fixtures: dict[str, Path]) -> list[Case]:
    """Every case (module docstring), grouped by kind."""
    plan_dir, npz = fixtures["plan"], fixtures["plan"] / "plan.npz"
    cases: list[Case] = []
    add = cases.append

    # --- data loss: the output rule
    k = "data-loss"
    add(
        Case(
            k,
            "re-plan into a plan folder with the user's notes and scenario",
            ["plan", "p/my.toml", "--fast", "--json", "--out", "p"],
            "ok",
            files={"p/NOTES.txt": "mine"},
            setup=lambda w: (
                (
                    shutil.copytree(plan_dir, w / "p", dirs_exist_ok=True),
                    (w / "p" / "my.toml").write_text(_scenario()),
                )
                and None
            ),
            protect=("p/NOTES.txt", "p/my.toml"),
        )
    )
    add(
        Case(
            k,
            "re-plan over a plan.json the user edited",
            ["plan", "paper-fig2-a", "--fast", "--out", "p"],
            "2",
            setup=lambda w: (shutil.copytree(plan_dir, w / "p"), (w / "p" / "plan.json").write_text("{}")) and None,
            protect=("p/plan.json",),
        )
    )
    add(
        Case(
            k,
            "track PLAN_DIR --out PLAN_DIR adds the flight",
            ["track", "p", "--sensors", "ideal", "--json", "--out", "p"],
            "ok|3",
            files={"p/NOTES.txt": "mine"},
            setup=lambda w: shutil.copytree(plan_dir, w / "p", dirs_exist_ok=True) and None,
            protect=("p/NOTES.txt", "p/plan.npz", "p/plan.json", "p/trajectory.csv", "p/plan.mcap"),
            check=lambda w, r: None if (w / "p" / "flight.json").is_file() else "no flight.json added",
            timeout=400,
        )
    )
    for what, files in (
        ("a user's summary.md", {"o/summary.md": "my summary"}),
        ("another sweep's folder", {"o/sweep.toml": 'name = "other"\n[base]\nscenario = "slot"\n'}),
        ("a user's parts folder", {"o/parts/x.parquet": "not ours"}),
        (
            "a folder without a manifest holding a copy of the sweep and the user's results",
            {"o/sweep.toml": SWEEP, "o/summary.md": "mine", "o/results.parquet": "x", "o/summary.json": "{}"},
        ),
    ):
        add(
            Case(
                k,
                f"sweep --out into {what}",
                ["sweep", "s.toml", "--out", "o"],
                files={"s.toml": SWEEP, **files},
                protect=tuple(files),
            )
        )
    for cmd in (["demo"], ["reproduce"], ["plan", "slot", "--fast"], ["track", "paper-fig2-a"]):
        add(
            Case(
                k,
                f"{cmd[0]} --out a folder of the user's",
                [*cmd, "--out", "mine"],
                files={"mine/thesis.tex": "years of work"},
                protect=("mine/thesis.tex",),
            )
        )
        add(
            Case(
                k,
                f"{cmd[0]} --out an existing file",
                [*cmd, "--out", "mine.txt"],
                files={"mine.txt": "a file"},
                protect=("mine.txt",),
            )
        )
    for cmd, arg in (
        (["identify", "drag", "log.csv"], "-o"),
        (["import-togt", "race.yaml"], "-o"),
    ):
        add(
            Case(
                k,
                f"{cmd[0]} -o onto a file of the user's",
                [*cmd, arg, "vehicle.toml"],
                files={"vehicle.toml": "# my vehicle\n", "log.csv": _drag_csv(), "race.yaml": TOGT},
                protect=("vehicle.toml",),
            )
        )

    def link_to(target_files: dict[str, str]) -> Callable[[Path], None]:
        def setup(w: Path) -> None:
            (w / "real").mkdir()
            for n, t in target_files.items():
                (w / "real" / n).write_text(t)
            (w / "link").symlink_to(w / "real")

        return setup

    add(
        Case(
            k,
            "--out a symbolic link to an empty folder",
            ["plan", "paper-fig2-a", "--fast", "--json", "--out", "link"],
            "ok",
            setup=link_to({}),
            check=lambda w, r: None if (w / "link").is_symlink() and (w / "real" / "plan.npz").is_file() else "link",
        )
    )
    add(
        Case(
            k,
            "--out a symbolic link to a user's folder",
            ["plan", "paper-fig2-a", "--fast", "--out", "link"],
            setup=link_to({"mine.txt": "x"}),
            protect=("real/mine.txt",),
        )
    )
    add(
        Case(
            k,
            "--out a dangling symbolic link",
            ["plan", "paper-fig2-a", "--fast", "--out", "link"],
            setup=lambda w: (w / "link").symlink_to(w / "nowhere"),
            check=lambda w, r: None if (w / "link").is_symlink() else "the link was replaced",
        )
    )
    add(Case(k, "a legal 250-character --out", ["plan", "paper-fig2-a", "--fast", "--json", "--out", "x" * 250], "ok"))
    add(Case(k, "a 300-character --out, refused before planning", ["plan", "paper-fig2-a", "--out", "y" * 300]))
    for sig, what in ((signal.SIGTERM, "new folder"), (signal.SIGHUP, "new folder"), (signal.SIGTERM, "plan folder")):
        existing = what == "plan folder"
        add(
            Case(
                k,
                f"{signal.Signals(sig).name} while writing into a {what}",
                ["plan", "paper-fig2-a", "--fast", "--out", "p"],
                str(128 + sig),
                files={"p/NOTES.txt": "mine"} if existing else {},
                setup=(lambda w: shutil.copytree(plan_dir, w / "p", dirs_exist_ok=True) and None) if existing else None,
                protect=("p/NOTES.txt", "p/plan.json", "p/plan.npz") if existing else (),
                signal_when="p/.morphquad-staging-*/*",
                signum=sig,
                check=lambda w, r, existing=existing: (
                    "staging left behind"
                    if list(w.glob("p/.morphquad-staging-*"))
                    else (None if existing or not (w / "p").exists() else "a partial folder was left")
                ),
            )
        )
    for what, setup in (("a new folder", None), ("a plan folder", _copy_fixture(plan_dir, "p"))):
        add(
            Case(
                k,
                f"a full disk (file size limit) while writing {what}",
                ["plan", "paper-fig2-a", "--fast", "--out", "p"],
                setup=setup,
                protect=("p/plan.npz", "p/plan.json") if setup else (),
                fsize=300_000,
            )
        )
    for cmd, setup in (
        (["plan", "paper-fig2-a", "--fast", "--rate", "20"], None),
        (["track", "p", "--sensors", "ideal"], _copy_fixture(plan_dir, "p")),
    ):
        add(
            Case(
                k,
                f"a full disk inside the MCAP writer ({cmd[0]})",
                [*cmd, "--out", "fm"],
                setup=setup,
                protect=("p/plan.npz",) if setup else (),
                check=_no_file("fm"),
                fsize=30 * 1024,
                timeout=400,
            )
        )
    add(
        Case(
            k,
            "a read-only HOME: numba's cache never goes into the package",
            ["identify", "arm", "arm.csv", "--json"],
            "ok",
            files={"blocker": ""},
            env={"HOME": "{work}/blocker/home", "NUMBA_CACHE_DIR": None, "XDG_CACHE_HOME": None, "TMPDIR": "{work}"},
            setup=lambda w: (w / "arm.csv").write_text(_arm_csv(*_jittered(1500)[:3])),
            timeout=400,
        )
    )

    add(
        Case(
            k,
            "a damaged manifest",
            ["plan", "paper-fig2-a", "--fast", "--out", "p"],
            setup=lambda w: (
                (
                    shutil.copytree(plan_dir, w / "p"),
                    (w / "p" / ".morphquad-manifest.json").write_text(
                        '{"morphquad_manifest": 1, "files": {"../x": {}}}'
                    ),
                )
                and None
            ),
            protect=("p/plan.npz", "p/plan.json"),
        )
    )
    add(
        Case(
            k,
            "plan.npz replaced by a link to a file of the user's",
            ["plan", "paper-fig2-a", "--fast", "--out", "p"],
            files={"mine.bin": "precious"},
            setup=lambda w: (
                (
                    shutil.copytree(plan_dir, w / "p"),
                    (w / "p" / "plan.npz").unlink(),
                    (w / "p" / "plan.npz").symlink_to(w / "mine.bin"),
                )
                and None
            ),
            protect=("mine.bin",),
            check=lambda w, r: None if (w / "p" / "plan.npz").is_symlink() else "the link was replaced",
        )
    )
    add(
        Case(
            k,
            "identify -o onto its own earlier output",
            ["identify", "drag", "log.csv", "-o", "fitted.toml"],
            "ok",
            files={"log.csv": _drag_csv().replace(",2.0846", ",2.4")},
            setup=lambda w: (
                subprocess.run(
                    [sys.executable, "-m", "morphquad.cli.main", "identify", "drag", "log.csv", "-o", "fitted.toml"],
                    cwd=w,
                    capture_output=True,
                    check=False,
                )
                and None
            ),
        )
    )
    add(
        Case(
            k,
            "a sweep resumes into its own folder, keeping the user's notes",
            ["sweep", "s.toml", "--out", "o", "--workers", "1", "--json"],
            "ok",
            files={"s.toml": SWEEP + '[[axes]]\nfield = "vehicle.arm_length_min_m"\nvalues = [0.11, 0.15]\n'},
            setup=lambda w: (
                (
                    subprocess.run(
                        [
                            sys.executable,
                            "-m",
                            "morphquad.cli.main",
                            "-q",
                            "sweep",
                            "s.toml",
                            "--out",
                            "o",
                            "--workers",
                            "1",
                        ],
                        cwd=w,
                        capture_output=True,
                        check=False,
                    ),
                    (w / "o" / "notes.txt").write_text("mine"),
                )
                and None
            ),
            protect=("o/notes.txt", "o/sweep.toml"),
            check=lambda w, r: None if r.returncode or json.loads(r.stdout)["ran"] == 0 else "cases ran again",
            timeout=400,
        )
    )

    # --- nesting
    k = "nesting"
    for depth in (33, 500, 5000, 100_000):
        add(
            Case(
                k,
                f"vehicle TOML nested {depth}",
                ["vehicle", "show", "v.toml"],
                files={"v.toml": f"mass_kg = {_deep(depth)}\n"},
            )
        )
        add(
            Case(
                k,
                f"vehicle JSON nested {depth}",
                ["vehicle", "show", "v.json"],
                files={"v.json": '{"mass_kg": ' + _deep(depth) + "}"},
            )
        )
        add(
            Case(
                k,
                f"TOGT YAML nested {depth}",
                ["import-togt", "r.yaml"],
                files={"r.yaml": TOGT.replace("[0.0, 0.0, 1.0]", _deep(depth), 1)},
            )
        )
    for depth in (100, 5000):
        add(
            Case(
                k,
                f"scenario TOML nested {depth}",
                ["plan", "s.toml"],
                files={"s.toml": _scenario() + f"[limits]\nmax_speed_mps = {_deep(depth)}\n"},
            )
        )
        add(
            Case(
                k,
                f"sweep TOML nested {depth}",
                ["sweep", "w.toml", "--dry-run"],
                files={"w.toml": SWEEP + f'[[axes]]\nfield = "seed"\nvalues = {_deep(depth)}\n'},
            )
        )
        add(
            Case(
                k,
                f"plan.npz limits nested {depth}",
                ["track", "plan.npz"],
                setup=_npz(npz, limits=np.array(_deep(depth))),
            )
        )

    add(
        Case(
            k,
            "TOGT YAML mappings nested 1000",
            ["import-togt", "r.yaml"],
            files={"r.yaml": TOGT + "x: " + "{a: " * 1000 + "1" + "}" * 1000 + "\n"},
        )
    )
    add(Case(k, "a 30 MB vehicle file", ["vehicle", "show", "v.toml"], files={"v.toml": "#" * 30_000_000 + "\n"}))
    add(Case(k, "a 10000-character scenario name", ["plan", "s.toml"], files={"s.toml": _scenario(name="n" * 10_000)}))

    # --- YAML
    k = "yaml"
    bomb = 'a: &a ["x", "x", "x", "x", "x", "x", "x", "x", "x"]\n'
    for c in "bcdefghi":
        p = chr(ord(c) - 1)
        bomb += f"{c}: &{c} [*{p}, *{p}, *{p}, *{p}, *{p}, *{p}, *{p}, *{p}, *{p}]\n"
    race_bomb = TOGT.replace("orders", bomb + "orders")
    add(
        Case(
            k,
            "alias bomb in a gate name",
            ["import-togt", "r.yaml"],
            files={"r.yaml": race_bomb.replace("radius: 0.5}", "radius: 0.5, name: *i}")},
        )
    )
    add(
        Case(
            k,
            "alias bomb in a position",
            ["plan", "r.yaml"],
            files={"r.yaml": race_bomb.replace("position: [2.0, 0.0, 1.0]", "position: *i")},
        )
    )
    add(
        Case(
            k,
            "a plain alias",
            ["import-togt", "r.yaml"],
            files={
                "r.yaml": TOGT.replace(
                    "initState: {pos: [0.0, 0.0, 1.0]}", "initState: &s {pos: [0.0, 0.0, 1.0]}\nx: *s"
                )
            },
        )
    )
    add(
        Case(
            k,
            "duplicate gate",
            ["import-togt", "r.yaml"],
            files={"r.yaml": TOGT + "g1: {type: SingleBall, position: [3.0, 0.0, 1.0], radius: 0.2}\n"},
        )
    )
    add(
        Case(
            k,
            "duplicate key in a gate",
            ["import-togt", "r.yaml"],
            files={"r.yaml": TOGT.replace("radius: 0.5}", "radius: 0.5, radius: 0.1}")},
        )
    )
    tunnel = (
        "g1: {type: RectanglePrisma, position: [2.0, 0.0, 1.0], rpy: [0, 0, 0], width: 1, height: 1, "
        "length: 1.0, midpoints: %s}"
    )
    for mid in ("2.7", "true", "-1", "1e9", '"2"'):
        add(
            Case(
                k,
                f"midpoints: {mid}",
                ["import-togt", "r.yaml"],
                files={"r.yaml": TOGT.replace(TOGT.splitlines()[3], tunnel % mid)},
            )
        )
    add(
        Case(
            k,
            "a python tag",
            ["import-togt", "r.yaml"],
            files={"r.yaml": TOGT + "x: !!python/object/apply:os.system ['true']\n"},
        )
    )
    add(Case(k, "not a mapping", ["import-togt", "r.yaml"], files={"r.yaml": "- 1\n- 2\n"}))
    add(Case(k, "a valid race imports", ["import-togt", "r.yaml"], "ok", files={"r.yaml": TOGT}))

    # --- names with markup (rich) and odd text
    k = "names"
    for name in ("[/]", "[bold]x", "[link=file:///etc/passwd]y[/link]", "a]b[c", "\\[/]", ":smile:"):
        toml_name = name.replace("\\", "\\\\")
        add(
            Case(
                k,
                f"vehicle named {name!r}",
                ["vehicle", "show", "v.toml"],
                "ok",
                files={"v.toml": f'base = "morphing"\nname = "{toml_name}"\n'},
            )
        )
        add(
            Case(
                k,
                f"scenario named {name!r}",
                ["plan", "s.toml", "--fast"],
                "ok|3",
                files={"s.toml": _scenario(name=toml_name)},
            )
        )
    add(
        Case(
            k,
            "a control character in a scenario name",
            ["plan", "s.toml"],
            files={"s.toml": _scenario(name="a\\u001b[31mb")},
        )
    )
    add(Case(k, "an empty scenario name", ["plan", "s.toml"], files={"s.toml": _scenario(name="")}))

    # --- paths
    k = "paths"
    long = "n" * 300
    for cmd in (
        ["plan", f"{long}/s.toml"],
        ["vehicle", "show", f"{long}.toml"],
        ["sweep", f"{long}.toml"],
        ["track", long],
        ["identify", "arm", f"{long}.csv"],
        ["import-togt", f"{long}.yaml"],
        ["plan", "slot", "--vehicle", f"{long}.toml"],
    ):
        add(Case(k, f"{cmd[0]}: a 300-character name", cmd))
    add(
        Case(k, "a FIFO as the scenario", ["plan", "fifo.toml"], setup=lambda w: os.mkfifo(w / "fifo.toml"), timeout=60)
    )
    add(Case(k, "a folder as the scenario", ["plan", "d.toml"], setup=lambda w: (w / "d.toml").mkdir()))
    add(Case(k, "/dev/zero as a vehicle", ["vehicle", "show", "/dev/zero"], timeout=60))
    add(Case(k, "a missing plan folder", ["track", "nowhere/"]))
    add(Case(k, "an empty plan folder", ["track", "empty"], setup=lambda w: (w / "empty").mkdir()))

    # --- sweeps
    k = "sweeps"

    def grid(*sizes: int) -> str:
        out = SWEEP.replace('"planner.two_stage" = false\n', "")
        for i, n in enumerate(sizes):
            fld = ("seed", "vehicle.mass_kg", "disturbance_mps2")[i]
            vals = ", ".join(str(j) if i == 0 else f"{0.8 + 1e-5 * j:.6f}" for j in range(n))
            out += f'[[axes]]\nfield = "{fld}"\nvalues = [{vals}]\n'
        return out

    add(Case(k, "160000 cases", ["sweep", "w.toml", "--dry-run"], files={"w.toml": grid(400, 400)}))
    add(
        Case(
            k,
            "10^9 cases, counted not built",
            ["sweep", "w.toml", "--dry-run"],
            files={"w.toml": grid(1000, 1000, 1000)},
            timeout=60,
        )
    )
    rnd = '[random]\nsamples = 100000\nseed = 0\n[[random.axes]]\nfield = "vehicle.mass_kg"\nlow = 0.8\nhigh = 0.9\n'
    add(
        Case(
            k,
            "100000 random samples, dry run",
            ["sweep", "w.toml", "--dry-run"],
            "ok",
            files={"w.toml": SWEEP + rnd},
            timeout=240,
        )
    )
    for value in ('"false"', '"no"', "0", "1.0"):
        add(
            Case(
                k,
                f'"planner.two_stage" = {value}',
                ["sweep", "w.toml", "--dry-run"],
                files={"w.toml": SWEEP.replace("= false", f"= {value}")},
            )
        )
    for line in (
        '"planner.refine_pieces" = 2.5',
        'seed = "0"',
        "sensors = 1",
        '"vehicle.mass_kg" = "0.9"',
        '"vehicle.mass_kg" = true',
        '"planner.rigid" = "true"',
    ):
        add(Case(k, f"base {line}", ["sweep", "w.toml", "--dry-run"], files={"w.toml": SWEEP + line + "\n"}))
    for addr in (
        "file:///etc/passwd",
        "http://127.0.0.1:8786",
        "tcp://127.0.0.1",
        "tcp://127.0.0.1:0",
        "tcp://127.0.0.1:99999",
        "tcp://:8786",
        "127.0.0.1:8786",
    ):
        add(
            Case(
                k,
                f"--scheduler {addr}",
                ["sweep", "w.toml", "--out", "o", "--scheduler", addr],
                files={"w.toml": SWEEP},
            )
        )
    add(
        Case(
            k,
            "--scheduler with nothing listening",
            ["sweep", "w.toml", "--out", "o", "--scheduler", "tcp://127.0.0.1:9"],
            files={"w.toml": SWEEP},
            timeout=90,
        )
    )
    add(
        Case(
            k,
            "--scheduler a listener that never answers",
            ["sweep", "w.toml", "--out", "o", "--scheduler", "tcp://127.0.0.1:{port}"],
            files={"w.toml": SWEEP},
            timeout=90,
        )
    )
    for bad in ("low = 1.0\nhigh = 0.5", "choices = []", 'low = 0.0\nhigh = "1"'):
        add(
            Case(
                k,
                f"random axis {bad!r}",
                ["sweep", "w.toml", "--dry-run"],
                files={
                    "w.toml": SWEEP + '[random]\nsamples = 3\n[[random.axes]]\nfield = "vehicle.mass_kg"\n' + bad + "\n"
                },
            )
        )
    add(Case(k, "an unknown field", ["sweep", "w.toml", "--dry-run"], files={"w.toml": SWEEP + '"planner.warp" = 9\n'}))
    add(
        Case(
            k,
            "a negative seed",
            ["sweep", "w.toml", "--dry-run"],
            files={"w.toml": SWEEP.replace('task = "plan"', 'task = "plan"\nseeds = [-1]')},
        )
    )
    add(Case(k, "a valid sweep dry run", ["sweep", "w.toml", "--dry-run"], "ok", files={"w.toml": SWEEP}))

    # --- logs for identify
    k = "logs"
    arm_text = _arm_csv(*_jittered(600)[:3])
    for enc, raw in (
        ("UTF-16", arm_text.encode("utf-16")),
        ("UTF-32", arm_text.encode("utf-32")),
        ("Latin-1", ("# caf\u00e9\n" + arm_text).encode("latin-1")),
        ("binary", bytes(range(256)) * 40),
        ("empty", b""),
    ):
        for what in ("arm", "drag"):
            add(Case(k, f"identify {what} on a {enc} file", ["identify", what, "log.csv"], files={"log.csv": raw}))
    t = np.arange(400) * 0.01
    rng = np.random.default_rng(0)
    for what, (alpha, ell, code) in {
        "a constant log": (np.full(400, 0.5), np.full(400, 0.15), "2"),
        "a still servo": (np.full(400, 0.5), 0.15 + 1e-3 * rng.standard_normal(400), "2"),
        "pure noise": (rng.uniform(0, 3, 400), 0.15 + 0.01 * rng.standard_normal(400), "3"),
        "10 samples": (np.linspace(0, 1, 10), np.linspace(0.2, 0.1, 10), "2"),
    }.items():
        add(
            Case(
                k,
                f"identify arm on {what} (-o writes nothing)",
                ["identify", "arm", "log.csv", "-o", "out.toml"],
                code,
                files={"log.csv": _arm_csv(t[: alpha.size], alpha, ell)},
                check=_no_file("out.toml"),
            )
        )
    add(
        Case(
            k,
            "time going backwards",
            ["identify", "arm", "log.csv"],
            files={"log.csv": _arm_csv(t[::-1], np.sin(t), np.cos(t))},
        )
    )
    add(
        Case(
            k,
            "a NaN cell",
            ["identify", "arm", "log.csv"],
            files={"log.csv": arm_text.replace("\n", "\nnan,0,0.1\n", 1)},
        )
    )
    add(
        Case(
            k,
            "a column twice",
            ["identify", "arm", "log.csv"],
            files={"log.csv": arm_text.replace("arm_length\n", "arm_length,t\n", 1)},
        )
    )
    add(Case(k, "a missing column", ["identify", "arm", "log.csv"], files={"log.csv": "t,servo_angle\n0,1\n"}))
    add(
        Case(
            k, "a text cell", ["identify", "drag", "log.csv"], files={"log.csv": _drag_csv().replace("\n0,", "\nx,", 1)}
        )
    )
    add(
        Case(
            k,
            "zero quaternions in a drag log",
            ["identify", "drag", "log.csv"],
            files={"log.csv": _drag_csv(q_zero=True)},
        )
    )
    add(
        Case(
            k,
            "a UTF-8 BOM log is read",
            ["identify", "arm", "log.csv"],
            "ok",
            files={"log.csv": b"\xef\xbb\xbf" + arm_text.encode()},
        )
    )

    # --- identify on jittered logs (the fit must be right)
    k = "identify-jitter"
    for n in (3000, 20000):
        tt, aa, ll, truth = _jittered(n, seed=n)
        add(
            Case(
                k,
                f"{n} samples, +-10 % jitter",
                ["identify", "arm", "log.csv", "--json"],
                "ok",
                files={"log.csv": _arm_csv(tt, aa, ll)},
                check=_fits_truth(0.01, truth),
                timeout=120,
            )
        )

    # --- tampered plan files
    k = "plan-file"
    durations = np.load(npz)["durations_s"]
    for what, arrays in {
        "an unknown status": {"status": np.array("maybe")},
        "a numeric status": {"status": np.array(1)},
        "an unknown mode": {"mode": np.array("warp")},
        "wrong-length waypoint times": {"waypoint_times_s": np.zeros(9)},
        "durations x 1e6": {"durations_s": durations * 1e6},
        "negative durations": {"durations_s": -durations},
        "NaN coefficients": {"coefficients": np.full_like(np.load(npz)["coefficients"], np.nan)},
        "integer coefficients": {"coefficients": np.zeros((2, 8, 4), dtype=np.int64)},
        "an object array": {"objects": np.array([1, "a"], dtype=object)},
        "a broken stored vehicle": {"vehicle_json": np.array('{"mass_kg": "heavy"}')},
        "limits as text": {"limits": np.array('{"max_speed_mps": "fast"}')},
        "point_gates an array": {"point_gates": np.array([True, False])},
        "crossing count beyond the waypoints": {"crossing_nvert": np.array([10**6])},
    }.items():
        add(Case(k, what, ["track", "plan.npz", "--sensors", "ideal"], setup=_npz(npz, **arrays)))
    add(Case(k, "a header declaring 8 TB", ["track", "plan.npz"], setup=_npz_huge(npz)))
    add(
        Case(
            k, "100 extra arrays", ["track", "plan.npz"], setup=_npz(npz, **{f"x{i}": np.zeros(1) for i in range(100)})
        )
    )
    add(Case(k, "a compressed member of 300 MB (a zip bomb)", ["track", "plan.npz"], setup=_zip_bomb(npz)))
    add(
        Case(
            k,
            "a truncated file",
            ["track", "plan.npz"],
            setup=lambda w: (w / "plan.npz").write_bytes(npz.read_bytes()[:5000]),
        )
    )
    add(Case(k, "not a zip", ["track", "plan.npz"], files={"plan.npz": "PK not really"}))
    add(
        Case(
            k,
            "a morphing plan flown with a rigid vehicle",
            ["track", "p", "--vehicle", "cpc", "--sensors", "ideal"],
            setup=_copy_fixture(plan_dir, "p"),
        )
    )
    add(
        Case(
            k,
            "a morphing plan flown on a rigid simulated vehicle (--plant-vehicle): warned, the plant's arm recorded",
            ["track", "p", "--plant-vehicle", "cpc", "--sensors", "ideal", "--out", "f"],
            "ok|3",
            setup=_copy_fixture(plan_dir, "p"),
            check=_rigid_plant_arm,
            timeout=400,
        )
    )

    # --- outputs and the environment
    k = "environment"
    for value in ("0", "-1", "100000", "two", "1.5"):
        add(
            Case(
                k,
                f"NUMBA_NUM_THREADS={value}",
                ["plan", "paper-fig2-a", "--fast", "--json"],
                env={"NUMBA_NUM_THREADS": value},
            )
        )
    add(
        Case(
            k,
            "a read-only HOME and TMPDIR a file",
            ["plan", "paper-fig2-a", "--fast", "--json"],
            "ok",
            files={"blocker": ""},
            env={
                "HOME": "{work}/blocker/h",
                "TMPDIR": "{work}/blocker/t",
                "NUMBA_CACHE_DIR": None,
                "XDG_CACHE_HOME": None,
            },
            timeout=600,
        )
    )
    add(Case(k, "sweep --workers 100000", ["sweep", "arm-range", "--out", "o", "--workers", "100000"]))
    add(
        Case(
            k, "NUMBA_NUM_THREADS=1", ["plan", "paper-fig2-a", "--fast", "--json"], "ok", env={"NUMBA_NUM_THREADS": "1"}
        )
    )
    for cmd in (
        ["--version"],
        ["--help"],
        ["scenarios"],
        ["vehicle", "show", "morphing", "--json"],
        ["plan", "paper-fig2-a", "--fast", "--json"],
    ):
        add(Case(k, f"{' '.join(cmd)} > /dev/full", cmd, stdout_to="/dev/full"))

    # --- strict types at file boundaries (silent wrong answers before)
    k = "types"
    for field_line in ('radius = "0.5"', "radius = true", "radius = 1e400", "radius = nan", "radius = -0.5"):
        add(
            Case(
                k,
                f"scenario {field_line}",
                ["plan", "s.toml"],
                files={"s.toml": _scenario().replace("radius = 0.5", field_line)},
            )
        )
    for field_line in (
        'mass_kg = "0.9"',
        "mass_kg = true",
        "mass_kg = nan",
        "mass_kg = inf",
        'base = "nope"',
        "warp_drive = 1",
    ):
        add(
            Case(
                k,
                f"vehicle {field_line}",
                ["vehicle", "show", "v.toml"],
                files={"v.toml": f'base = "morphing"\n{field_line}\n'},
            )
        )
    add(Case(k, "vehicle base = an unknown preset", ["vehicle", "show", "v.toml"], files={"v.toml": 'base = "nope"\n'}))
    add(
        Case(
            k,
            "a vehicle JSON with a duplicate key",
            ["vehicle", "show", "v.json"],
            files={"v.json": '{"base": "morphing", "mass_kg": 0.8, "mass_kg": 0.9}'},
        )
    )
    add(
        Case(
            k,
            "a scenario TOML with a duplicate key",
            ["plan", "s.toml"],
            files={"s.toml": _scenario().replace('name = "t"', 'name = "t"\nname = "u"')},
        )
    )

    # --- vehicle parameters that overflow or degenerate
    k = "vehicle"
    for line in (
        "thrust_coeff_n_per_radps2 = 1e300",
        "inertia_base_kgm2 = [1e-300, 1e-300, 1e-300]",
        "mass_kg = 1e300",
        "rotor_speed_max_radps = 1e300",
        "moment_coeff_nm_per_radps2 = 1e200",
        "arm_length_max_m = 1e9",
        "mass_kg = 5.0",
    ):
        add(
            Case(
                k,
                line,
                ["plan", "paper-fig2-a", "--fast", "--vehicle", "v.toml"],
                files={"v.toml": f'base = "morphing"\n{line}\n'},
            )
        )

    # --- BOMs and flags
    k = "bom-and-flags"
    add(
        Case(
            k,
            "a scenario with a UTF-8 BOM",
            ["plan", "s.toml", "--fast", "--json"],
            "ok",
            files={"s.toml": b"\xef\xbb\xbf" + _scenario().encode()},
        )
    )
    add(
        Case(
            k,
            "a vehicle with a UTF-8 BOM",
            ["vehicle", "show", "v.toml"],
            "ok",
            files={"v.toml": b'\xef\xbb\xbfbase = "morphing"\n'},
        )
    )
    add(
        Case(
            k,
            "a sweep with a UTF-8 BOM",
            ["sweep", "w.toml", "--dry-run"],
            "ok",
            files={"w.toml": b"\xef\xbb\xbf" + SWEEP.encode()},
        )
    )
    for flags in (
        ["--rate", "0"],
        ["--rate", "1e9"],
        ["--refine-pieces", "100"],
        ["--clearance-margin", "nan"],
        ["--max-tilt", "30"],
    ):
        add(Case(k, f"plan {' '.join(flags)}", ["plan", "paper-fig2-a", *flags]))
    for flags in (["--seed", "-1"], ["--disturbance", "nan"], ["--max-tilt", "1000"], ["--disturbance", "1e9"]):
        add(Case(k, f"track {' '.join(flags)}", ["track", "paper-fig2-a", *flags]))
    add(Case(k, "sweep --workers 0", ["sweep", "arm-range", "--out", "o", "--workers", "0"]))
    from bad_input_more import more_cases

    return cases + more_cases(fixtures)


def _npz(src: Path, **arrays) -> Callable[[Path], None]:
    def setup(w: Path) -> None:
        data = dict(np.load(src, allow_pickle=False))
        data.update(arrays)
        np.savez(w / "plan.npz", **data)

    return setup


def _zip_bomb(src: Path) -> Callable[[Path], None]:
    def setup(w: Path) -> None:
        import io
        import zipfile

        shutil.copy(src, w / "plan.npz")
        buf = io.BytesIO()
        np.save(buf, np.zeros(300_000_000 // 8))
        with zipfile.ZipFile(w / "plan.npz", "a", compression=zipfile.ZIP_DEFLATED) as z:
            z.writestr("bomb.npy", buf.getvalue())

    return setup


def _npz_huge(src: Path) -> Callable[[Path], None]:
    def setup(w: Path) -> None:
        import io
        import zipfile

        shutil.copy(src, w / "plan.npz")
        buf = io.BytesIO()
        np.lib.format.write_array_header_1_0(buf, {"descr": "<f8", "fortran_order": False, "shape": (10**12,)})
        with zipfile.ZipFile(w / "plan.npz", "a") as z:
            z.writestr("huge.npy", buf.getvalue() + b"\0" * 64)

    return setup
