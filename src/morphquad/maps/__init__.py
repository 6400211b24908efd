"""Maps to plan through: point clouds from files, obstacle primitives, seeded generated maps, the
occupancy grid, the front-end route, the convex free-space corridor and the frame's distance to
the raw points."""

from morphquad._lazy import attach

__getattr__, __dir__, __all__ = attach(
    __name__,
    {
        "MapSpec": "morphquad.maps.spec",
        "builtin_kinds": "morphquad.maps.kinds",
        "generate": "morphquad.maps.builtin",
        "read_cloud": "morphquad.maps.cloud",
        "write_cloud": "morphquad.maps.cloud",
    },
)
