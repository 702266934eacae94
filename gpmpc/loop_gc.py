"""Python's cyclic garbage collector kept out of the controller's timed phases during a closed loop.

The collector runs when allocations cross its threshold, i.e. wherever the allocating code happens to be, and in the
closed loop that is inside prepare()/feedback() (measured with `gpmpc bench solver`, 2-core machine: every one of the
collections during the runs fell into a timed phase; young collections took 0.07-0.18 ms, a middle one 1.0-1.2 ms and
one full collection of the UR10e NMPC run 101 ms, ten control periods). :class:`DeferredCollection` switches the
automatic collector off for the loop and applies the collector's own rule for the young and middle generations at a
point the loop chooses (after the simulation step, outside the timed phases): generation 0 when its allocation count
has passed its threshold, generation 1 instead when generation 0 has been collected more often than its threshold
since the last collection of generation 1 (``gc.get_count()`` against ``gc.get_threshold()``, CPython's rule). The
full collection (generation 2, whose cost grows with the whole heap) does not run during the loop; the automatic
collector, restored at its end, takes it up.
"""

from __future__ import annotations

import gc
from types import TracebackType


class DeferredCollection:
    """Context manager: automatic collection off inside (restored on exit, also on errors); :meth:`tick` collects
    what the automatic rule would have collected by now (generations 0 and 1 only). Where the collector was already
    off on entry, nothing is changed and :meth:`tick` does nothing (the caller chose to run without it)."""

    def __init__(self) -> None:
        self._active = False

    def __enter__(self) -> DeferredCollection:
        self._active = gc.isenabled()
        if self._active:
            gc.disable()
        return self

    def tick(self) -> int:
        """Collect the generations that are due; returns the highest one collected (-1: none)."""
        if not self._active:
            return -1
        count0, count1, _ = gc.get_count()
        threshold0, threshold1, _ = gc.get_threshold()
        if threshold0 <= 0 or count0 <= threshold0:  # threshold 0: the user turned automatic collection off
            return -1
        generation = 1 if count1 > threshold1 else 0
        gc.collect(generation)
        return generation

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        if self._active:
            gc.enable()
            self._active = False
