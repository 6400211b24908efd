"""The tables of benchmarks/maps.py: per kind (and all maps), success, times, laps and the
independent check; the stages; the maps one by one; the scale case.  Rows hold raw SI values."""

from __future__ import annotations

import math
import statistics

from _results import Run, col, ratio

WHO = ("gcopter", "rigid", "morphing")
FRONT = {"ours": ("index", "grid", "route", "corridor"), "gcopter": ("voxel", "dilate", "route", "corridor")}
"""The front half's stages (points to corridor) of ours and of GCOPTER."""


def _ok(row: dict, who: str) -> bool:
    return who in row and bool(row[who]["ok"])


def _median(values) -> float | None:
    v = [x for x in values if x is not None and math.isfinite(x)]
    return statistics.median(v) if v else None


def _div(a: float | None, b: float | None) -> float | None:
    return a / b if a is not None and b else None


def front_s(row: dict, who: str) -> float | None:
    """The front half's time of one planner on one map, s (None when it built no corridor)."""
    x = row.get(who)
    if x is None:
        return None
    ours = who != "gcopter"
    built = x["ok"] if ours else x["failed"] in ("", "optimise", "optimise_setup")
    keys = FRONT["ours" if ours else "gcopter"]
    if not built or not all(k in x["stages_s"] for k in keys):
        return None
    return sum(x["stages_s"][k] for k in keys)


def kind_summary(rows: list[dict], kind: str, mode: str = "plan") -> dict:
    """One kind's (or ``"all"`` maps') figures; ``mode`` ``"front"``: ours ran its front half only."""
    rs = [r for r in rows if kind == "all" or r["kind"] == kind]
    out: dict = {"kind": kind, "maps": len(rs)}
    fronts = [(front_s(r, "rigid"), front_s(r, "gcopter")) for r in rs]
    fronts = [f for f in fronts if f[0] is not None and f[1] is not None]
    out["front_maps"] = len(fronts)
    out["rigid_front_s"] = _median(f[0] for f in fronts)
    out["gcopter_front_s"] = _median(f[1] for f in fronts)
    out["front_ratio"] = _div(out["rigid_front_s"], out["gcopter_front_s"])
    out["morphing_front_s"] = _median(front_s(r, "morphing") for r in rs)
    for who in WHO:
        out[f"{who}_ok"] = sum(_ok(r, who) for r in rs)
    both = [r for r in rs if _ok(r, "gcopter") and _ok(r, "rigid")]
    out["both_ok"] = len(both)
    plan = mode == "plan"  # else ours has no trajectory: no whole-pipeline time, lap or check
    out["rigid_s"] = _median(r["rigid"]["total_s"] for r in both) if plan else None
    out["gcopter_s"] = _median(r["gcopter"]["total_s"] for r in both)
    out["time_ratio"] = _div(out["rigid_s"], out["gcopter_s"]) if mode == "plan" else None
    out["rigid_lap_s"] = _median(r["rigid"]["lap_s"] for r in both)
    out["gcopter_lap_s"] = _median(r["gcopter"]["lap_s"] for r in both)
    out["lap_ratio"] = _div(out["rigid_lap_s"], out["gcopter_lap_s"])
    # ours rigid no slower than GCOPTER: a map only one of them plans counts for that one
    decided = [r for r in rs if _ok(r, "gcopter") or _ok(r, "rigid")]
    wins = [
        r
        for r in decided
        if _ok(r, "rigid") and (not _ok(r, "gcopter") or r["rigid"]["lap_s"] <= r["gcopter"]["lap_s"])
    ]
    out["lap_le_share"] = len(wins) / len(decided) if plan and decided and "rigid" in rs[0] else None
    pair = [r for r in rs if _ok(r, "rigid") and _ok(r, "morphing")]
    out["morph_rigid_lap"] = _median(r["morphing"]["lap_s"] / r["rigid"]["lap_s"] for r in pair)
    out["morph_only"] = sum(_ok(r, "morphing") and not _ok(r, "rigid") for r in rs)

    def smallest(who: str, key: str) -> float | None:
        v = [r[who][key] for r in rs if _ok(r, who) and key in r[who]]
        return min(v) if v else None

    def count(who: str, key: str, below) -> int:
        return sum(1 for r in rs if _ok(r, who) and key in r[who] and r[who][key] < below(r))

    out["rigid_min_m"] = smallest("rigid", "disc_m")
    out["morphing_min_m"] = smallest("morphing", "disc_m")
    out["gcopter_ball_min_m"] = smallest("gcopter", "ball_m")
    out["gcopter_disc_min_m"] = smallest("gcopter", "disc_m")
    out["rigid_collisions"] = count("rigid", "disc_m", lambda r: 0.0)
    out["morphing_collisions"] = count("morphing", "disc_m", lambda r: 0.0)
    out["ours_in_margin"] = count("rigid", "disc_m", lambda r: r["margin_m"]) + count(
        "morphing", "disc_m", lambda r: r["margin_m"]
    )
    out["gcopter_inside_radius"] = count("gcopter", "ball_m", lambda r: 0.0)
    out["gcopter_frame_collisions"] = count("gcopter", "disc_m", lambda r: 0.0)
    over = [
        math.degrees(r["gcopter"]["max_tilt_rad"] - r["gcopter_config"]["tilt_rad"])
        for r in rs
        if _ok(r, "gcopter") and "max_tilt_rad" in r["gcopter"]
    ]
    out["gcopter_tilt_over_deg"] = max(over) if over else None
    # GCOPTER's limits are soft: its trajectory against our vehicle's hard ones (rotor range, tilt)
    outside = [r for r in rs if _ok(r, "gcopter") and r["gcopter"].get("outside_limits_s", 0.0) > 0.0]
    measured = any("outside_limits_s" in r.get("gcopter", {}) for r in rs)
    out["gcopter_outside_limits"] = len(outside) if measured else None
    out["gcopter_faster_outside_limits"] = (
        sum(1 for r in outside if _ok(r, "rigid") and r["gcopter"]["lap_s"] < r["rigid"]["lap_s"])
        if out["gcopter_outside_limits"] is not None
        else None
    )
    out["ours_collide_where_gcopter_fails_check"] = sum(
        1
        for r in rs
        if _ok(r, "gcopter")
        and r["gcopter"].get("ball_m", 1.0) < 0.0
        and any(_ok(r, w) and r[w].get("disc_m", 1.0) < 0.0 for w in ("rigid", "morphing"))
    )
    for who in ("gcopter", "rigid"):
        keys = sorted({k for r in rs if _ok(r, who) for k in r[who]["stages_s"]})
        out[f"{who}_stages_s"] = {k: _median(r[who]["stages_s"].get(k) for r in rs if _ok(r, who)) for k in keys}
    return out


def record(run: Run, rows: list[dict], scale: dict | None, *, gcopter: bool, ours: str, why: str = "") -> None:
    """Add the tables and headlines of one maps run to ``run`` (``ours``: ``"plan"``, ``"front"``
    (the front half only) or ``""`` (not run), ``why`` says why not the whole plan)."""
    kinds = list(dict.fromkeys(r["kind"] for r in rows))
    summ = [kind_summary(rows, k, ours) for k in kinds]
    summ += [kind_summary(rows, "all", ours)] if len(kinds) > 1 else []
    missing = ", ".join(w for w, on in (("GCOPTER", gcopter), ("ours", ours)) if not on)
    note = " ".join(x for x in (f"Not run: {missing}." if missing else "", why) if x)
    if summ:
        _kind_tables(run, summ, note, gcopter)
    if 0 < len(rows) <= 30:
        run.table("Every map", _map_columns(), [_flat(r, ours) for r in rows], note=note)
    if scale is not None:
        flat = _flat(scale, ours)
        flat["ours_cli_s"] = scale.get("cli", {}).get("wall_s")
        flat["ours_cli_rss_mb"] = scale.get("cli", {}).get("peak_rss_mb")
        flat["gcopter_rss_mb"] = scale.get("gcopter_peak_rss_mb")
        run.table(
            "Scale: 100 x 100 x 10 m, 10^6 points (peak memory: ours the whole CLI process, GCOPTER its driver)",
            [
                *_map_columns(),
                col("ours_cli_s", "ours CLI process (s)", ".2f"),
                col("ours_cli_rss_mb", "ours CLI peak (MiB)", ".0f"),
                col("gcopter_rss_mb", "GCOPTER peak (MiB)", ".0f"),
            ],
            [flat],
        )
    allm = summ[-1] if summ else {"front_ratio": None, "time_ratio": None}
    if allm["time_ratio"] is not None:
        run.headline(
            f"Maps, rigid whole pipeline (median, {allm['both_ok']} maps)",
            f"{1e3 * allm['rigid_s']:.0f} ms",
            peer=f"GCOPTER {1e3 * allm['gcopter_s']:.0f} ms",
            ratio=allm["time_ratio"],
        )
    run.data["maps"] = rows
    run.data["summary"] = summ
    if scale is not None:
        run.data["scale"] = scale


def _kind_tables(run: Run, summ: list[dict], note: str, gcopter: bool) -> None:
    """The per-kind tables: success, time and lap; the front half; the check; the stages."""
    run.table(
        "Success, whole-pipeline time and lap per kind (medians over the maps both rigid planners plan)",
        [
            col("kind"),
            col("maps"),
            col("gcopter_ok", "GCOPTER ok"),
            col("rigid_ok", "ours rigid ok"),
            col("morphing_ok", "ours morphing ok"),
            col("rigid_s", "ours rigid (ms)", ".0f", 1e3),
            col("gcopter_s", "GCOPTER (ms)", ".0f", 1e3),
            ratio("time_ratio", "time ours / GCOPTER", ours="rigid_s", peer="gcopter_s", fmt=".2f"),
            col("rigid_lap_s", "lap ours rigid (s)", ".2f"),
            col("gcopter_lap_s", "lap GCOPTER (s)", ".2f"),
            ratio("lap_ratio", "lap ours / GCOPTER", ours="rigid_lap_s", peer="gcopter_lap_s", fmt=".2f"),
            col("lap_le_share", "share lap ours <= GCOPTER", ".2f"),
            col("morph_rigid_lap", "lap morphing / rigid", ".2f"),
            col("morph_only", "maps only morphing plans"),
        ],
        summ,
        note=note,
    )
    run.table(
        "Front half, points to corridor (ours: index, grid, route, corridor; GCOPTER: voxel map, dilation, "
        "RRT*, FIRI cover + shortcut), medians over the maps both build a rigid corridor",
        [
            col("kind"),
            col("front_maps", "maps"),
            col("rigid_front_s", "ours rigid (ms)", ".0f", 1e3),
            col("gcopter_front_s", "GCOPTER (ms)", ".0f", 1e3),
            ratio("front_ratio", "ours / GCOPTER", ours="rigid_front_s", peer="gcopter_front_s", fmt=".2f"),
            col("morphing_front_s", "ours, shortest arm (ms)", ".0f", 1e3),
        ],
        summ,
        note="GCOPTER's RRT* runs until its time-out (and its retries): its route stage is that time.",
    )
    run.table(
        "Smallest distance to the raw points by the same independent check (k-d tree + python-fcl), and counts",
        [
            col("kind"),
            col("rigid_min_m", "ours rigid disc (mm)", ".1f", 1e3),
            col("morphing_min_m", "ours morphing disc (mm)", ".1f", 1e3),
            col("gcopter_ball_min_m", "GCOPTER ball (mm)", ".1f", 1e3),
            col("gcopter_disc_min_m", "GCOPTER as our rigid disc (mm)", ".1f", 1e3),
            col("rigid_collisions", "ours rigid collisions"),
            col("morphing_collisions", "ours morphing collisions"),
            col("ours_in_margin", "ours inside the margin"),
            col("gcopter_inside_radius", "GCOPTER closer than its radius"),
            col("gcopter_frame_collisions", "GCOPTER frame collisions"),
            col("gcopter_tilt_over_deg", "GCOPTER's worst tilt over the limit (deg)", "+.2f"),
            col("gcopter_outside_limits", "GCOPTER outside our rotor/tilt limits (maps)"),
            col("gcopter_faster_outside_limits", "of them faster than ours rigid"),
            col("ours_collide_where_gcopter_fails_check", "ours collide where GCOPTER does"),
        ],
        summ,
        note="Below 0: a collision (a point inside the body, by its depth). Samples at most 1 cm apart. "
        "GCOPTER's tilt and thrust limits are soft and collective; 'outside our limits': its trajectory needs a rotor "
        "thrust outside our rotor range (collective thrust + the torque of its body rates, at our rigid arm) or "
        "tilts beyond our bound, somewhere on the lap (ours are hard limits).",
    )
    stage_rows = [{"kind": s["kind"], "ours": s["rigid_stages_s"], "gcopter": s["gcopter_stages_s"]} for s in summ]
    ours_keys = sorted({k for s in stage_rows for k in s["ours"]})
    g_keys = ["voxel", "dilate", "route", "corridor", "optimise"] if gcopter else []
    for s in stage_rows:
        s["ours"] = {k: s["ours"].get(k) for k in ours_keys}
        s["gcopter"] = {k: s["gcopter"].get(k) for k in g_keys}
    run.table(
        "Median stage times of the rigid plans per kind (ms)",
        [col("kind")]
        + [col(f"ours.{k}", f"ours {k}", ".1f", 1e3) for k in ours_keys]
        + [col(f"gcopter.{k}", f"GCOPTER {k}", ".1f", 1e3) for k in g_keys],
        stage_rows,
    )


def _flat(r: dict, mode: str) -> dict:
    """One map's row of the per-map tables (ours' times are its front half's in ``"front"`` mode)."""
    out = {"map": r["map"], "points": r["points"]}
    for who in WHO:
        x = r.get(who, {})
        lap = x.get("lap_s")
        out[f"{who}_ok"] = x.get("ok")
        out[f"{who}_s"] = x.get("total_s")
        out[f"{who}_lap_s"] = lap if x.get("ok") and lap is not None and math.isfinite(lap) else None
        out[f"{who}_min_m"] = x.get("ball_m", x.get("disc_m")) if x.get("ok") else None
    out["time_ratio"] = _div(out["rigid_s"], out["gcopter_s"]) if mode == "plan" else None
    return out


def _map_columns():
    return [
        col("map"),
        col("points"),
        col("gcopter_ok", "GCOPTER ok"),
        col("rigid_ok", "rigid ok"),
        col("morphing_ok", "morphing ok"),
        col("rigid_s", "ours rigid (ms)", ".0f", 1e3),
        col("gcopter_s", "GCOPTER (ms)", ".0f", 1e3),
        ratio("time_ratio", "ours / GCOPTER", ours="rigid_s", peer="gcopter_s", fmt=".2f"),
        col("morphing_s", "ours morphing (ms)", ".0f", 1e3),
        col("rigid_lap_s", "lap rigid (s)", ".2f"),
        col("gcopter_lap_s", "lap GCOPTER (s)", ".2f"),
        col("morphing_lap_s", "lap morphing (s)", ".2f"),
        col("rigid_min_m", "rigid disc (mm)", ".1f", 1e3),
        col("gcopter_min_m", "GCOPTER ball (mm)", ".1f", 1e3),
        col("morphing_min_m", "morphing disc (mm)", ".1f", 1e3),
    ]
