"""A small least-recently-used dict for cached CasADi functions and solvers.

functools.lru_cache does not fit: the keys are built inside the functions that fill the cache
(from a model's arrays), and callers look up and insert explicitly.
"""

from __future__ import annotations

from collections import OrderedDict


class BoundedCache(OrderedDict):
    """A dict that keeps at most ``size`` entries, dropping the least recently used one."""

    def __init__(self, size: int):
        super().__init__()
        self.size = size

    def __getitem__(self, key):
        value = super().__getitem__(key)
        self.move_to_end(key)
        return value

    def __setitem__(self, key, value):
        super().__setitem__(key, value)
        self.move_to_end(key)
        self.trim()

    def trim(self):
        """Drop the oldest entries beyond ``size``."""
        while len(self) > self.size:
            self.popitem(last=False)
