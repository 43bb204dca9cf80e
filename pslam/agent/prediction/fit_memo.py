"""A two-generation memo of the line fits of :func:`~pslam.agent.prediction.features.extract_lines`.

Successive predictor calls see maps that differ in a small part, so most walls gather the same
occupied cells as in the previous call and their total-least-squares fits are the same. The fits
are pure functions of their input cells (continuous cell coordinates, ``x = col``, ``y = row``), so
a fit looked up by the exact bytes of those cells is bit for bit the one that would be computed:
the memo changes the time, never the result.

:class:`FitMemo` keeps the entries used during the current extraction and the previous one
(:meth:`FitMemo.new_generation` at the start of each extraction drops the older ones), so its size
is bounded by two extractions' fits (tens to hundreds of small entries).
"""
from __future__ import annotations


class FitMemo:
    """Exact memo ``key -> value`` over two generations (see module docstring); ``hits`` / ``misses``
    count the lookups."""

    def __init__(self):
        self._current: dict = {}
        self._previous: dict = {}
        self.params = None
        self.hits = 0
        self.misses = 0

    def new_generation(self, params=None) -> None:
        """Start an extraction with ``params`` (the feature parameters: other parameters clear the
        memo): entries not used since the previous call are dropped."""
        if params != self.params:
            self._previous, self._current, self.params = {}, {}, params
        self._previous, self._current = self._current, {}

    def get(self, key):
        """The stored value, or None (then the caller computes it and :meth:`put` s it)."""
        v = self._current.get(key)
        if v is None:
            v = self._previous.get(key)
            if v is not None:
                self._current[key] = v
        if v is None:
            self.misses += 1
        else:
            self.hits += 1
        return v

    def put(self, key, value) -> None:
        self._current[key] = value

    def __len__(self) -> int:
        return len(self._current.keys() | self._previous.keys())


def cached(memo: FitMemo | None, tag: str, arrays, compute, *args):
    """``compute(*args)``, through ``memo`` when given, keyed by ``tag`` and the exact bytes of
    ``arrays`` (the inputs the result depends on)."""
    if memo is None:
        return compute(*args)
    key = (tag, *(a.tobytes() for a in arrays))
    v = memo.get(key)
    if v is None:
        v = compute(*args)
        memo.put(key, v)
    return v
