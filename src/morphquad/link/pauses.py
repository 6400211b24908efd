"""Keep the garbage collector's pauses out of a real-time loop.

CPython's cyclic collector runs when enough container objects were allocated, and a full
collection walks every tracked object: with a flight's logs growing, tens to hundreds of
milliseconds at a random tick.  Flight software does not pause; :func:`no_collector_pauses`
collects once, moves everything alive into the permanent generation (``gc.freeze``, not walked
again) and keeps the collector off for the loop; reference counting still frees everything that
is not in a cycle.  On exit the collector is back as it was and the frozen objects are thawed.
"""

from __future__ import annotations

import gc
from collections.abc import Iterator
from contextlib import contextmanager


@contextmanager
def no_collector_pauses() -> Iterator[None]:
    """The body runs with the cyclic garbage collector off (module docstring)."""
    was = gc.isenabled()
    gc.collect()
    gc.freeze()
    gc.disable()
    try:
        yield
    finally:
        gc.unfreeze()
        if was:
            gc.enable()
