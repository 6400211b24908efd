"""Names and one-line descriptions of the generated maps (no numpy: the ``scenarios`` listing
reads these without loading anything heavy)."""

from __future__ import annotations

import re

KINDS: dict[str, str] = {
    "forest": "24 x 12 x 3 m: five rows of trunks (0.16-0.40 m thick); the gaps on the straight line are "
    "0.34-0.40 m (a contracted frame passes, the rigid 0.4 m frame not even banked 36 deg), each row's one "
    "wide gap alternates sides",
    "window-wall": "20 x 8 x 4 m: four walls; round windows r 0.17-0.19 m near the line (contracted only), "
    "a 0.44 m slot (rigid only banked) and a 0.9 m window on alternating sides",
    "rubble": "20 x 10 x 3 m: tilted slabs, lying pipes and low ceilings",
    "pipe": "14 x 6 x 4 m: two closed bulkheads joined by a bent tube of r 0.185-0.20 m (a contracted "
    "frame fits, the rigid one does not)",
    "perlin": "50 x 50 x 5 m: 3-D value noise (GCOPTER's demo-map kind), 0.2 m cells",
}
"""Generated map kinds -> description (the built-in scenarios ``map-<kind>-<seed>``)."""

_NAME = re.compile(r"map-(" + "|".join(re.escape(k) for k in KINDS) + r")-(\d{1,18})")


def builtin_kinds() -> tuple[str, ...]:
    """The generated map kinds, in a fixed order."""
    return tuple(KINDS)


def parse_map_name(name: str) -> tuple[str, int] | None:
    """``(kind, seed)`` of a ``map-<kind>-<seed>`` name, or None for any other name."""
    m = _NAME.fullmatch(name)
    return None if m is None else (m.group(1), int(m.group(2)))


def map_scenario_mapping(kind: str, seed: int) -> dict:
    """The scenario-file mapping of the built-in ``map-<kind>-<seed>`` (validated like a file).

    The generated maps carry the controller's tilt bound (36 deg, the paper's pi/5) as a limit,
    so a plan is one the controller can fly and the rigid frame cannot bank through the narrow
    passages at knife edge."""
    return {
        "name": f"map-{kind}-{seed}",
        "description": f"generated {kind} map, seed {seed}: {KINDS[kind]}",
        "vehicle": "morphing",
        "map": {"generator": kind, "seed": int(seed)},
        "limits": {"max_tilt_deg": 36.0},
    }
